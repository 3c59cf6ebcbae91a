# SPDX-License-Identifier: BSD-3-Clause
"""The network database, read only, as the web map needs it.

:class:`NetworkView` opens a network GeoPackage (SQLite, ``mode=ro``) or a PostGIS
database (every statement in a read-only transaction, ``default_transaction_read_only``)
and keeps an index of every section in memory: its key (survey, lane, section length,
start station), road, date, measures, the trend rates of its place, and its centre in Web
Mercator. The index is built once and again whenever the database changes (checked at
most every ``refresh_s`` seconds), and gives:

- the overview lines of the low zooms: consecutive sections of a lane merged into pieces
  some pixels long that carry each measure's worst value (:meth:`NetworkView.overview`);
- the surveys shown "as of" a date: each road's latest survey on or before it.

Section outlines at the high zooms come from the database for each tile: the GeoPackage's
R-tree (encoded here, :mod:`roadmetry.serve.tiles`), PostGIS's ``ST_AsMVT``. Every query
takes its values as parameters.
"""

from __future__ import annotations

import functools
import math
import sqlite3
import threading
import time
from dataclasses import dataclass
from datetime import date as Date
from pathlib import Path

import numpy as np
import shapely
from pyproj import CRS, Transformer

from roadmetry.errors import CRSError, InputError
from roadmetry.network.gpkg_store import from_blob

#: Section measures a tile carries (and the map can colour by), with their units.
MEASURES = {"rut_max_mm": "mm", "mri_m_per_km": "m/km", "iri_right_m_per_km": "m/km",
            "iri_left_m_per_km": "m/km", "mci": "", "distress_level_pct": "%",
            "deformation_area_pct": "%", "cross_slope_pct": "%", "crack_ratio_pct": "%"}
#: Trend rates per year of a section's place (the ``trends`` layer), by the tile's names.
RATES = {"rut_max_mm_per_year": "mm/year", "mri_m_per_km_per_year": "m/km/year"}
#: Measures whose worst value is the smallest.
LOW_IS_WORSE = ("mci",)


def unit_of(name: str) -> str:
    """The unit of a column by its name's ending.

    >>> unit_of("rut_max_mm"), unit_of("iri_valid_m"), unit_of("points_per_m2"), unit_of("mci")
    ('mm', 'm', '1/m2', '')
    """
    if name.startswith("rank_"):
        return ""
    for end, unit in (("_mm_per_year", "mm/year"), ("_m_per_km_per_year", "m/km/year"),
                      ("_m_per_km", "m/km"), ("_mm", "mm"), ("_pct", "%"), ("_m3", "m3"),
                      ("_per_m2", "1/m2"), ("_m2", "m2"), ("_m", "m")):
        if name.endswith(end):
            return unit
    return ""


def trend_start(s_common_start_m: float, section_m: float) -> float:
    """The start of a section's place in the common stations, as the trends key it."""
    return round(s_common_start_m / section_m) * section_m


@dataclass
class SectionIndex:
    """Every section of the database (arrays in one order)."""

    fid: np.ndarray  # the GeoPackage's feature ids, ascending (PostGIS: positions)
    survey_id: np.ndarray
    lane: np.ndarray
    section_m: np.ndarray
    s_start_m: np.ndarray
    s_end_m: np.ndarray
    s_common_start_m: np.ndarray
    road: np.ndarray
    date: np.ndarray
    x: np.ndarray  # centre, EPSG:3857
    y: np.ndarray
    values: dict  # measure or rate -> array
    condition: np.ndarray
    flags: np.ndarray

    def __len__(self):
        return len(self.survey_id)

    @functools.cached_property
    def survey_boxes(self) -> dict:
        """survey -> the box of its sections' centres (3857), widened by 20 m."""
        if not len(self.survey_id):
            return {}
        order = np.argsort(self.survey_id, kind="stable")
        sid = self.survey_id[order]
        start = np.flatnonzero(np.r_[True, sid[1:] != sid[:-1]])
        x, y = self.x[order], self.y[order]
        lo_x, lo_y = np.minimum.reduceat(x, start), np.minimum.reduceat(y, start)
        hi_x, hi_y = np.maximum.reduceat(x, start), np.maximum.reduceat(y, start)
        return {int(sid[a]): (lo_x[k] - 20, lo_y[k] - 20, hi_x[k] + 20, hi_y[k] + 20)
                for k, a in enumerate(start)}

    @functools.cached_property
    def lengths(self) -> list[float]:
        """The section lengths present, m."""
        return [float(v) for v in np.unique(self.section_m)]


@dataclass
class Overview:
    """Lines of consecutive sections of a lane: line k runs through the centres of
    ``points[first[k]:first[k + 1]]`` (index positions), its sections are
    ``members[start[k]:start[k + 1]]``; ``bbox`` (n, 4) in 3857, ``worst`` per measure."""

    points: np.ndarray
    first: np.ndarray
    members: np.ndarray
    start: np.ndarray
    bbox: np.ndarray
    worst: dict
    index: SectionIndex  # the index the positions refer to


def build_overview(ix: SectionIndex, sel: np.ndarray, section_m: float, group: int,
                   *, max_points: int = 5) -> Overview:
    """The :class:`Overview` of the sections ``sel`` of the index: per survey and lane,
    ``group`` consecutive sections a line (at most ``max_points`` points, running on to
    the next line's first section where it follows on), each measure's worst value."""
    order = sel[np.lexsort((ix.s_start_m[sel], ix.lane[sel], ix.survey_id[sel]))]
    n = len(order)
    if not n:
        empty = np.zeros(0, np.int64)
        return Overview(empty, np.zeros(1, np.int64), empty, np.zeros(1, np.int64),
                        np.zeros((0, 4)), {}, ix)
    piece = np.floor(ix.s_start_m[order] / (section_m * group) + 1e-9).astype(np.int64)
    same_lane = np.r_[False, (ix.survey_id[order][1:] == ix.survey_id[order][:-1]) &
                      (ix.lane[order][1:] == ix.lane[order][:-1])]
    new = ~same_lane | np.r_[True, piece[1:] != piece[:-1]]
    start = np.flatnonzero(new)
    stop = np.r_[start[1:], n]
    follows = np.zeros(len(start), bool)
    nxt = stop < n
    follows[nxt] = same_lane[stop[nxt]] & (np.abs(ix.s_start_m[order[stop[nxt]]] -
                                                  ix.s_end_m[order[stop[nxt] - 1]]) < 1e-6)
    points, first = [], [0]
    for a, b, f in zip(start.tolist(), stop.tolist(), follows.tolist()):
        idx = order[a:b + 1] if f else order[a:b]
        if len(idx) > max_points:
            idx = idx[np.linspace(0, len(idx) - 1, max_points).round().astype(int)]
        elif len(idx) == 1:
            # a lane's last section alone in its piece: from the section before it
            idx = np.r_[order[a - 1], idx] if same_lane[a] else np.r_[idx, idx]
        points.append(idx)
        first.append(first[-1] + len(idx))
    points = np.concatenate(points)
    first = np.asarray(first)
    x, y = ix.x[points], ix.y[points]
    seg = first[:-1]
    bbox = np.column_stack([np.minimum.reduceat(x, seg), np.minimum.reduceat(y, seg),
                            np.maximum.reduceat(x, seg), np.maximum.reduceat(y, seg)])
    worst = {}
    for m, v in ix.values.items():
        vals = v[order]
        with np.errstate(invalid="ignore"):
            worst[m] = (np.fmin if m in LOW_IS_WORSE else np.fmax).reduceat(vals, start)
    return Overview(points, first, order, np.r_[start, n], bbox, worst, ix)


class NetworkView:
    """Read-only access to the network database ``db`` (see the module's text)."""

    def __init__(self, db: str, *, refresh_s: float = 2.0):
        self.db = str(db)
        self.kind = "postgis" if self.db.startswith(("postgresql://", "postgres://")) \
            else "gpkg"
        self.refresh_s = refresh_s
        self._lock = threading.RLock()
        self._checked = 0.0
        self._stamp = None
        self._overviews: dict = {}
        self._shown: dict = {}
        self._table_columns: dict = {}
        self.conn = self._connect()
        self.crs = self._crs()
        try:
            self._to_3857 = Transformer.from_crs(self.crs, 3857, always_xy=True)
            self._from_3857 = Transformer.from_crs(3857, self.crs, always_xy=True)
        except Exception:
            raise CRSError(f"{self.db}: the sections' CRS ({self.crs.name}) has no "
                           "transformation to longitude and latitude; a web map needs the "
                           "surveys in a georeferenced CRS (run with --crs)") from None
        if self.kind == "postgis":
            self.srid = self._one("SELECT ST_SRID(geom) FROM sections LIMIT 1")
            if not self.srid:
                raise CRSError(f"{self.db}: the sections have no SRID; a web map needs "
                               "them in a CRS with an EPSG code")
        self.index = self._load()

    # -- connection ------------------------------------------------------------------

    def _connect(self):
        if self.kind == "postgis":
            try:
                import psycopg
            except ImportError:
                raise InputError(f"{self.db}: install the PostGIS extra (pip install "
                                 "'roadmetry[postgis]')") from None
            try:
                conn = psycopg.connect(self.db, autocommit=True,
                                       options="-c default_transaction_read_only=on")
            except psycopg.Error as exc:
                first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
                raise InputError(f"{self.db}: cannot connect ({first}); check the server "
                                 "and the URL") from None
            if not self._has_table(conn, "sections"):
                conn.close()
                raise InputError(f"{self.db}: no sections in this database; add surveys "
                                 "with `roadmetry db add`")
            return conn
        p = Path(self.db)
        if not p.is_file():
            raise InputError(f"{p}: no such network database; give the GeoPackage "
                             "`roadmetry db add` wrote (or a postgresql:// URL)")
        try:
            conn = sqlite3.connect(p.resolve().as_uri() + "?mode=ro", uri=True,
                                   check_same_thread=False, isolation_level=None)
            have = {r[0] for r in conn.execute("SELECT name FROM sqlite_master")}
        except sqlite3.DatabaseError as exc:
            raise InputError(f"{p}: not a GeoPackage ({exc}); give the network's .gpkg"
                             ) from None
        if not {"surveys", "sections", "trends", "rtree_sections_geom"} <= have:
            conn.close()
            raise InputError(f"{p}: not a network database (no surveys, sections and "
                             "trends layers); give the GeoPackage `roadmetry db add` wrote")
        return conn

    @staticmethod
    def _has_table(conn, name):
        return conn.execute("SELECT to_regclass(%s)", (name,)).fetchone()[0] is not None

    def _rows(self, sql: str, args=()):
        """Rows of a query as dicts; ``?`` placeholders (turned into ``%s`` for PostGIS)."""
        with self._lock:
            if self.kind == "postgis":
                cur = self.conn.execute(sql.replace("?", "%s"), args)
            else:
                cur = self.conn.execute(sql, args)
            names = [d[0] for d in cur.description]
            return [dict(zip(names, r)) for r in cur.fetchall()]

    def _one(self, sql: str, args=()):
        rows = self._rows(sql, args)
        return next(iter(rows[0].values())) if rows else None

    def _columns(self, table: str) -> list[str]:
        """A table's columns, asked once per index (a tile and a click need them)."""
        if table not in self._table_columns:
            if self.kind == "postgis":
                rows = self._rows("SELECT column_name AS c FROM information_schema.columns "
                                  "WHERE table_name = ? ORDER BY ordinal_position", (table,))
                names = [r["c"] for r in rows]
            else:
                with self._lock:
                    names = [r[1] for r in
                             self.conn.execute(f'PRAGMA table_info("{table}")')]
            self._table_columns[table] = names
        return self._table_columns[table]

    def _crs(self) -> CRS:
        if self.kind == "postgis":
            wkt = self._one("SELECT crs_wkt FROM surveys WHERE crs_wkt IS NOT NULL LIMIT 1")
        else:
            wkt = self._one("SELECT s.definition FROM gpkg_spatial_ref_sys s JOIN "
                            "gpkg_geometry_columns g ON g.srs_id = s.srs_id WHERE "
                            "g.table_name = 'sections'")
        if not wkt:
            raise CRSError(f"{self.db}: no surveys with a CRS; add surveys with `roadmetry "
                           "db add`")
        return CRS.from_user_input(wkt)

    def stamp(self):
        """What changes when a survey is added or replaced: SQLite's data version (it
        moves with every other connection's commit) or the surveys' rows' versions."""
        if self.kind == "postgis":
            return tuple(self._rows("SELECT count(*) AS n, COALESCE(max(survey_id), 0) AS "
                                    "last, COALESCE(max(xmin::text::bigint), 0) AS x FROM "
                                    "surveys")[0].values())
        return (self._one("PRAGMA data_version"), self._one("SELECT count(*) FROM surveys"))

    def refresh(self) -> bool:
        """Rebuild the index where the database changed (checked every ``refresh_s``);
        whether it was rebuilt."""
        now = time.monotonic()
        if now - self._checked < self.refresh_s:
            return False
        with self._lock:
            self._checked = now
            if self.stamp() == self._stamp:
                return False
            self.index = self._load()
            return True

    # -- the index -------------------------------------------------------------------

    def _load(self) -> SectionIndex:
        self._stamp = self.stamp()
        self._overviews, self._shown, self._table_columns = {}, {}, {}
        have = set(self._columns("sections"))
        measures = [m for m in MEASURES if m in have]
        cols = ["survey_id", "lane", "section_m", "s_start_m", "s_end_m",
                "s_common_start_m", "road", "date", "condition", "flags"] + measures
        sel = ", ".join(f'"{c}"' for c in cols)
        if self.kind == "postgis":
            rows = self._rows(f"SELECT 0 AS fid, {sel}, ST_X(ST_Centroid(geom)) AS cx, "
                              "ST_Y(ST_Centroid(geom)) AS cy FROM sections")
        else:
            rows = self._rows(f"SELECT s.fid, {sel}, (r.minx + r.maxx) / 2 AS cx, "
                              "(r.miny + r.maxy) / 2 AS cy FROM sections s JOIN "
                              "rtree_sections_geom r ON r.id = s.fid ORDER BY s.fid")
        n = len(rows)

        def arr(name, dtype=float):
            if dtype is object:
                return np.array([r[name] if r[name] is not None else "" for r in rows],
                                dtype=object)
            return np.array([r[name] if r[name] is not None else np.nan for r in rows],
                            dtype=float).astype(dtype) if n else np.zeros(0, dtype)

        x, y = self._to_3857.transform(arr("cx"), arr("cy")) if n else (np.zeros(0),) * 2
        fid = arr("fid", np.int64) if self.kind == "gpkg" else np.arange(n, dtype=np.int64)
        index = SectionIndex(
            fid=fid, survey_id=arr("survey_id", np.int64), lane=arr("lane", np.int64),
            section_m=arr("section_m"), s_start_m=arr("s_start_m"), s_end_m=arr("s_end_m"),
            s_common_start_m=arr("s_common_start_m"), road=arr("road", object),
            date=arr("date", object), x=np.asarray(x), y=np.asarray(y),
            values={m: arr(m) for m in measures}, condition=arr("condition", object),
            flags=arr("flags", object))
        trends = {(r["road"], int(r["lane"]), float(r["section_m"]),
                   float(r["s_common_start_m"])): r for r in self._rows(
                       "SELECT road, lane, section_m, s_common_start_m, " +
                       ", ".join(f'"{c}"' for c in RATES if c in self._columns("trends")) +
                       " FROM trends")}
        starts = np.round(index.s_common_start_m / index.section_m) * index.section_m \
            if n else np.zeros(0)
        found = [trends.get(k) for k in zip(index.road.tolist(), index.lane.tolist(),
                                             index.section_m.tolist(), starts.tolist())]
        for rate in RATES:
            index.values[rate] = np.array([t[rate] if t is not None and t.get(rate) is not None
                                           else np.nan for t in found], dtype=float)
        return index

    def surveys(self) -> list[dict]:
        cols = [c for c in ("survey_id", "road", "date", "folder", "passes", "points",
                            "station_offset_m", "crs") if c in self._columns("surveys")]
        return self._rows("SELECT " + ", ".join(cols) + " FROM surveys ORDER BY road, date")

    def shown_surveys(self, as_of: str | None = None) -> list[int]:
        """Each road's latest survey on or before ``as_of`` (YYYY-MM-DD; None: the latest)."""
        if as_of is not None:
            try:
                as_of = Date.fromisoformat(str(as_of)).isoformat()
            except ValueError:
                raise InputError(f"as_of {as_of!r}: give a date as YYYY-MM-DD") from None
        key = (as_of, self._stamp)
        if key in self._shown:
            return self._shown[key]
        latest: dict = {}
        for sv in self.surveys():
            if as_of is not None and sv["date"] > as_of:
                continue
            if sv["road"] not in latest or sv["date"] > latest[sv["road"]]["date"]:
                latest[sv["road"]] = sv
        self._shown[key] = sorted(int(sv["survey_id"]) for sv in latest.values())
        return self._shown[key]

    def info(self) -> dict:
        """Roads, survey dates, lanes, section lengths, the network's extent (degrees) and
        the measures with their units."""
        ix = self.index
        if len(ix):
            lon, lat = Transformer.from_crs(3857, 4326, always_xy=True).transform(
                [ix.x.min(), ix.x.max()], [ix.y.min(), ix.y.max()])
            bounds = [lon[0], lat[0], lon[1], lat[1]]
        else:
            bounds = None
        return {"database": Path(self.db).name if self.kind == "gpkg" else "PostGIS",
                "backend": self.kind, "crs": self.crs.name, "sections": len(ix),
                "roads": sorted(set(ix.road.tolist())),
                "dates": sorted(set(ix.date.tolist())),
                "lanes": sorted(int(v) for v in set(ix.lane.tolist())),
                "section_lengths_m": ix.lengths,
                "bounds": bounds,
                "measures": {m: MEASURES.get(m) or RATES.get(m, "") for m in ix.values},
                "surveys": [{k: v for k, v in sv.items() if k != "folder"}
                            for sv in self.surveys()]}

    # -- tiles -----------------------------------------------------------------------

    def selection(self, survey_ids, section_m: float,
                  ix: SectionIndex | None = None) -> np.ndarray:
        """Positions in ``ix`` (default: the current index) of the sections of
        ``survey_ids`` and length ``section_m``."""
        ix = self.index if ix is None else ix
        return np.flatnonzero(np.isin(ix.survey_id, list(survey_ids)) &
                              np.isclose(ix.section_m, section_m))

    def overview(self, survey_ids, section_m: float, group: int) -> Overview:
        """Lines of ``group`` consecutive sections each (per survey and lane), with each
        measure's worst value (built once per surveys, length and group, vectorised)."""
        ix = self.index
        key = (tuple(survey_ids), float(section_m), int(group), id(ix))
        if key not in self._overviews:
            self._overviews[key] = build_overview(ix, self.selection(survey_ids, section_m, ix),
                                                  section_m, group)
        return self._overviews[key]

    def section_polygons(self, bounds_3857, survey_ids, section_m: float):
        """The GeoPackage's section outlines in a tile's bounds (3857): (geometry in 3857,
        tile properties) each, found through the layer's R-tree."""
        x0, y0, x1, y1 = self._from_3857.transform_bounds(*bounds_3857, densify_pts=5)
        with self._lock:
            fids = np.array([r[0] for r in self.conn.execute(
                "SELECT id FROM rtree_sections_geom WHERE minx <= ? AND maxx >= ? AND "
                "miny <= ? AND maxy >= ?", (x1, x0, y1, y0))], dtype=np.int64)
        ix = self.index
        pos = np.searchsorted(ix.fid, fids)
        pos = pos[(pos < len(ix.fid)) & (ix.fid[np.minimum(pos, len(ix.fid) - 1)] == fids)]
        pos = pos[np.isin(ix.survey_id[pos], list(survey_ids)) &
                  np.isclose(ix.section_m[pos], section_m)]
        if not len(pos):
            return []
        marks = ",".join("?" * len(pos))
        with self._lock:
            blobs = dict(self.conn.execute(f"SELECT fid, geom FROM sections WHERE fid IN "
                                           f"({marks})", [int(f) for f in ix.fid[pos]]))
        geoms = np.array([from_blob(blobs[int(f)]) for f in ix.fid[pos]], dtype=object)
        geoms = shapely.transform(geoms, lambda xy: np.column_stack(
            self._to_3857.transform(xy[:, 0], xy[:, 1])))
        return [(g, self.properties(i, ix)) for g, i in zip(geoms, pos)]

    def properties(self, i: int, ix: SectionIndex | None = None) -> dict:
        """A section's tile properties: its key, road, date, condition, flags, measures
        (``i`` a position in ``ix``, by default the current index)."""
        ix = self.index if ix is None else ix
        p = {"survey_id": int(ix.survey_id[i]), "road": ix.road[i], "date": ix.date[i],
             "lane": int(ix.lane[i]), "section_m": float(ix.section_m[i]),
             "s_start_m": float(ix.s_start_m[i]), "s_end_m": float(ix.s_end_m[i]),
             "s_common_start_m": float(ix.s_common_start_m[i]),
             "condition": ix.condition[i], "flags": ix.flags[i]}
        for m, v in ix.values.items():
            if math.isfinite(v[i]):
                p[m] = float(v[i])
        return p

    def mvt_sections(self, z: int, x: int, y: int, survey_ids, section_m: float) -> bytes:
        """PostGIS: the tile's section outlines as an MVT layer ``sections`` by
        ``ST_AsMVT``, with the same properties as :meth:`properties`."""
        have = set(self._columns("sections"))
        cols = ["survey_id", "road", "date", "lane", "section_m", "s_start_m", "s_end_m",
                "s_common_start_m", "condition", "flags"] + [m for m in MEASURES if m in have]
        trend_cols = set(self._columns("trends"))
        rates = [r for r in RATES if r in trend_cols]
        sel = ", ".join(f's."{c}"' for c in cols)
        rate_sel = "".join(f', t."{r}"' for r in rates)
        sql = (
            "SELECT ST_AsMVT(q, 'sections', 4096, 'geom') FROM (SELECT " + sel + rate_sel +
            ", ST_AsMVTGeom(ST_Transform(s.geom, 3857), ST_TileEnvelope(%s, %s, %s), 4096, "
            "64, true) AS geom FROM sections s LEFT JOIN trends t ON t.road = s.road AND "
            "t.lane = s.lane AND t.section_m = s.section_m AND t.s_common_start_m = "
            "round(s.s_common_start_m / s.section_m) * s.section_m WHERE s.geom && "
            "ST_Transform(ST_TileEnvelope(%s, %s, %s), %s) AND s.survey_id = ANY(%s) AND "
            "abs(s.section_m - %s) < 1e-9) q WHERE q.geom IS NOT NULL")
        with self._lock:
            row = self.conn.execute(sql, (z, x, y, z, x, y, self.srid, list(survey_ids),
                                          float(section_m))).fetchone()
        return bytes(row[0]) if row and row[0] is not None else b""

    # -- one section -----------------------------------------------------------------

    def section_row(self, survey_id: int, lane: int, section_m: float,
                    s_start_m: float) -> dict:
        """Every column of one section; InputError where there is none such."""
        cols = [c for c in self._columns("sections") if c not in ("fid", "geom")]
        rows = self._rows("SELECT " + ", ".join(f'"{c}"' for c in cols) + " FROM sections "
                          "WHERE survey_id = ? AND lane = ? AND abs(section_m - ?) < 1e-6 "
                          "AND abs(s_start_m - ?) < 1e-6",
                          (int(survey_id), int(lane), float(section_m), float(s_start_m)))
        if not rows:
            raise LookupError(f"no section of survey {survey_id}, lane {lane}, "
                              f"{section_m:g} m, starting at {s_start_m:g} m")
        return rows[0]

    def history(self, road: str, lane: int, section_m: float,
                s_common_start_m: float) -> list[dict]:
        """The section's place on every survey of its road, oldest first."""
        cols = [c for c in self._columns("sections") if c not in ("fid", "geom")]
        start = trend_start(s_common_start_m, section_m)
        rows = self._rows("SELECT " + ", ".join(f'"{c}"' for c in cols) + " FROM sections "
                          "WHERE road = ? AND lane = ? AND abs(section_m - ?) < 1e-6",
                          (road, int(lane), float(section_m)))
        rows = [r for r in rows if abs(trend_start(r["s_common_start_m"], section_m) -
                                       start) < 1e-6]
        return sorted(rows, key=lambda r: r["date"])

    def trend(self, road: str, lane: int, section_m: float, s_common_start_m: float):
        rows = self._rows("SELECT * FROM trends WHERE road = ? AND lane = ? AND "
                          "abs(section_m - ?) < 1e-6 AND abs(s_common_start_m - ?) < 1e-6",
                          (road, int(lane), float(section_m),
                           trend_start(s_common_start_m, section_m)))
        if rows:
            rows[0].pop("geom", None)
        return rows[0] if rows else None

    def sections_of(self, survey_id: int, lane: int, section_m: float) -> list[dict]:
        """A survey's sections of one lane and length, by station."""
        rows = self._rows("SELECT * FROM sections WHERE survey_id = ? AND lane = ? AND "
                          "abs(section_m - ?) < 1e-6 ORDER BY s_start_m",
                          (int(survey_id), int(lane), float(section_m)))
        for r in rows:
            r.pop("geom", None)
        return rows

    def survey_bounds(self, survey_ids) -> dict:
        """survey -> (xmin, ymin, xmax, ymax) of its sections' centres in 3857, widened
        by 20 m (a lane's half width and more)."""
        boxes = self.index.survey_boxes
        return {int(sid): boxes[int(sid)] for sid in survey_ids if int(sid) in boxes}

    def folder(self, survey_id: int) -> Path | None:
        """The survey's run folder as the database records it (None: not recorded)."""
        f = self._one("SELECT folder FROM surveys WHERE survey_id = ?", (int(survey_id),))
        return Path(f) if f else None

    def to_3857(self, xy: np.ndarray) -> np.ndarray:
        return np.column_stack(self._to_3857.transform(xy[:, 0], xy[:, 1]))

    def close(self):
        with self._lock:
            self.conn.close()
