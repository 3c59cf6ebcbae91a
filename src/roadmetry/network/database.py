# SPDX-License-Identifier: BSD-3-Clause
"""The network database: surveys of many roads, kept over time, in one GeoPackage.

``add_survey`` takes a finished run's folder with the road's name and the survey's date.
The road's first survey fixes its stations; a later survey's stations are moved onto them
by the offset that best matches its transverse profiles to the first survey's
(:func:`roadmetry.network.compare.compare_transverse`: the two seldom start at the same spot).
Sections of one road, lane and length are then matched by their start in those common
stations, which gives each section's history: every measure per date, and a deterioration
rate per year (least squares over the surveys) for rut depth and MRI. ``rank`` lists the
worst sections of the network by a measure, on each road's latest survey.

Layers: ``surveys`` (road, date, folder, CRS, points, passes, the station offset found),
``sections`` (every section of every survey with its measures, in the common stations,
on the map), ``profiles`` (the transverse profiles the offsets are found from, every
metre), ``trends`` (per road, lane and section: surveys, first and last date,
latest rut depth and MRI, their rates per year; on the map as the latest section).

Every add writes a new copy and renames it over the old one: a failed add leaves the
database as it was, and adding a survey again (same road and date) replaces it.
"""

from __future__ import annotations

from datetime import date as Date
from pathlib import Path

import numpy as np
import pyogrio
import pyogrio.raw
import shapely
from pyproj import CRS

from roadmetry.condition.classes import as_float as _num
from roadmetry.condition.classes import condition
from roadmetry.errors import InputError
from roadmetry.export.files import atomic_file
from roadmetry.export.gpkg import section_polygon
from roadmetry.export.view import open_run
from roadmetry.network.compare import compare_transverse, read_our_profiles

#: Measures kept per section (all numeric columns of sections.csv are; these trend).
TRENDED = ("rut_max_mm", "mri_m_per_km")
#: Profiles kept per survey: every this-many metres of station.
PROFILE_STEP_M = 1.0


def _read_layers(path: Path) -> dict:
    """layer -> (list of row dicts, list of WKB geometries or None)."""
    out = {}
    if not path.exists():
        return out
    for name, _ in pyogrio.list_layers(path):
        meta, _, geom, fields = pyogrio.raw.read(str(path), layer=name)
        names = list(meta["fields"])
        rows = [{n: _plain(fields[k][i]) for k, n in enumerate(names)}
                for i in range(len(fields[0]) if len(fields) else 0)]
        out[name] = (rows, list(geom) if geom is not None else None, meta.get("crs"))
    return out


def _plain(v):
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    return v


def _write_layers(path: Path, layers: dict) -> None:
    for name, (rows, geoms, crs) in layers.items():
        if not rows:
            continue
        names = list(rows[0].keys())
        data = []
        for n in names:
            vals = [r.get(n) for r in rows]
            if all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in vals):
                data.append(np.array(vals, dtype=np.int64))
            elif all(isinstance(v, (int, float, np.number)) and not isinstance(v, bool)
                     or v is None for v in vals):
                data.append(np.array([np.nan if v is None else v for v in vals], dtype=float))
            else:
                data.append(np.array(["" if v is None else str(v) for v in vals], dtype=object))
        kw = {}
        if geoms is not None:
            kw = dict(geometry_type="MultiPolygon", crs=crs, promote_to_multi=True)
        pyogrio.raw.write(str(path), np.array(geoms, dtype=object) if geoms is not None
                          else None, data, names, layer=name, driver="GPKG",
                          append=path.exists(), **kw)


def _profiles_dict(rows, survey_id, shift_m: float = 0.0):
    """station -> (offsets, heights mm) of one survey's stored profiles (lanes merged:
    the comparison cancels the cross slope per lane again)."""
    out: dict = {}
    for r in rows:
        if r["survey_id"] != survey_id:
            continue
        out.setdefault(r["s_m"] + shift_m, []).append((r["t_m"], r["height_mm"]))
    return {s: (np.array([p[0] for p in v]), np.array([p[1] for p in v]))
            for s, v in sorted(out.items())}


def add_survey(db, run_folder, *, road: str, date: str, max_shift_m: float = 5.0) -> dict:
    """Add (or replace) the survey in ``run_folder`` as road ``road`` on ``date``
    (YYYY-MM-DD) to the database ``db`` (a GeoPackage path, or a ``postgresql://`` URL);
    returns its row in ``surveys``."""

    try:
        day = Date.fromisoformat(date)
    except ValueError:
        raise InputError(f"--date {date!r}: give the survey's date as YYYY-MM-DD") from None
    if not road.strip():
        raise InputError("--road: give the road's name")
    run = open_run(run_folder)
    ours = read_our_profiles(Path(run_folder))
    crs = run.crs_wkt()
    with open_store(db) as store:
        state = store.state(road)
        if state["crs"]:
            if not CRS.from_user_input(state["crs"]).equals(CRS.from_wkt(crs)):
                raise InputError(f"{run_folder}: its CRS ({run.summary.get('crs')}) is not the "
                                 "database's; reproject the survey (--set read.crs=...) or use "
                                 "another database")
        # the same road and date again: the old copy goes
        old = [sv["survey_id"] for sv in state["surveys"]
               if sv["road"] == road and sv["date"] == day.isoformat()]
        surveys = [sv for sv in state["surveys"] if sv["survey_id"] not in old]
        keep = [k for k, r in enumerate(state["sections"]) if r["survey_id"] not in old]
        sections = [state["sections"][k] for k in keep]
        geoms = [state["geoms"][k] for k in keep]
        sid = max([sv["survey_id"] for sv in state["surveys"]] + [0]) + 1
        first = sorted((sv for sv in surveys if sv["road"] == road), key=lambda sv: sv["date"])
        offset = 0.0
        if first:
            # the first survey's profiles, in its own stations, as the reference
            ref = _profiles_dict(store.profiles(first[0]["survey_id"]), first[0]["survey_id"])
            ds, _, _, _ = compare_transverse(ours, ref, max_shift_m=max_shift_m)
            offset = -ds  # our station + offset = the first survey's station
        row = {"survey_id": sid, "road": road, "date": day.isoformat(),
               "folder": str(Path(run_folder).resolve()),
               "software": run.summary.get("software", ""),
               "crs": run.summary.get("crs", ""), "points": int(run.summary.get("points", 0)),
               "passes": int(len(run.summary.get("pass_ids", [])) or 1),
               "station_offset_m": round(offset, 3)}
        new_sections, new_geoms = [], []
        for r in run.table("sections.csv"):
            sec = {"survey_id": sid, "road": road, "date": day.isoformat()}
            for k, v in r.items():
                sec[k] = v if k == "flags" else _num(v)
            sec["lane"] = int(sec["lane"])
            sec["s_common_start_m"] = sec["s_start_m"] + offset
            sec["condition"] = condition(r.get("mci"))
            new_sections.append(sec)
            new_geoms.append(shapely.to_wkb(section_polygon(
                run, _num(r["s_start_m"]), _num(r["s_end_m"]), _num(r["t_right_m"]),
                _num(r["t_left_m"]))))
        step = max(1, int(round(PROFILE_STEP_M / float(ours.stations_m[1] -
                                                       ours.stations_m[0])))) \
            if len(ours.stations_m) > 1 else 1
        new_profiles = []
        for lane, g in ours.heights_mm.items():
            for i in range(0, len(ours.stations_m), step):
                for j in np.flatnonzero(np.isfinite(g[i])):
                    new_profiles.append({"survey_id": sid, "lane": int(lane),
                                         "s_m": float(ours.stations_m[i]),
                                         "t_m": float(ours.t_m[j]),
                                         "height_mm": float(g[i, j])})
        road_surveys = [sv for sv in surveys if sv["road"] == road] + [row]
        road_sections = [(r, g) for r, g in zip(sections, geoms) if r["road"] == road] + \
            list(zip(new_sections, new_geoms))
        trend_rows, trend_geoms = _trends(road_surveys, [r for r, _ in road_sections],
                                          [g for _, g in road_sections])
        store.commit(road, old, row, new_sections, new_geoms, new_profiles, trend_rows,
                     trend_geoms, crs)
    return row


def open_store(db):
    """The database behind ``db``: a GeoPackage path, or a ``postgresql://`` URL."""
    text = str(db)
    if text.startswith(("postgresql://", "postgres://")):
        return PostgisStore(text)
    if "://" in text:
        raise InputError(f"--db {text}: give a GeoPackage path or a postgresql:// URL")
    return GpkgStore(Path(text))


class GpkgStore:
    """The embedded database: one GeoPackage, rewritten as a whole and renamed over the
    old file on every change."""

    def __init__(self, path: Path):
        self.path = path
        self.layers: dict = {}

    def __enter__(self):
        self.layers = _read_layers(self.path)
        return self

    def __exit__(self, *exc):
        return False

    def state(self, road):
        surveys = self.layers.get("surveys", ([], None, None))[0]
        sections, geoms, crs = self.layers.get("sections", ([], [], None))
        return {"surveys": surveys, "sections": sections, "geoms": geoms or [],
                "crs": crs if sections else None}

    def profiles(self, survey_id):
        return [p for p in self.layers.get("profiles", ([], None, None))[0]
                if p["survey_id"] == survey_id]

    def commit(self, road, old, row, sections, geoms, profiles, trends, trend_geoms, crs):
        s_all = [sv for sv in self.layers.get("surveys", ([], None, None))[0]
                 if sv["survey_id"] not in old] + [row]
        sec, geo, _ = self.layers.get("sections", ([], [], None))
        kept = [k for k, r in enumerate(sec) if r["survey_id"] not in old]
        sec = [sec[k] for k in kept] + sections
        geo = [geo[k] for k in kept] + geoms
        prof = [p for p in self.layers.get("profiles", ([], None, None))[0]
                if p["survey_id"] not in old] + profiles
        tr, tg, _ = self.layers.get("trends", ([], [], None))
        kept = [k for k, r in enumerate(tr) if r["road"] != road]
        tr = [tr[k] for k in kept] + trends
        tg = [tg[k] for k in kept] + trend_geoms
        with atomic_file(self.path, overwrite=True, fresh=True) as tmp:
            _write_layers(tmp, {"surveys": (s_all, None, None), "sections": (sec, geo, crs),
                                "profiles": (prof, None, None), "trends": (tr, tg, crs)})

    def rows(self, layer):
        return self.layers.get(layer, ([], None, None))[0]


#: Columns of the PostGIS tables that are not double precision.
_INT = {"survey_id", "lane", "passes", "rut_passes", "points", "surveys"}
_TEXT = {"road", "date", "flags", "condition", "folder", "software", "crs", "first_date",
         "last_date"}


class PostgisStore:
    """PostgreSQL with PostGIS: tables surveys, sections, profiles and trends (created on
    first use); every add is one transaction."""

    def __init__(self, url: str):
        self.url = url
        self.conn = None

    def __enter__(self):
        try:
            import psycopg
        except ImportError:
            raise InputError("--db postgresql://...: install the PostGIS extra "
                             "(pip install 'roadmetry[postgis]')") from None
        try:
            self.conn = psycopg.connect(self.url)
        except psycopg.Error as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise InputError(f"--db {self.url}: cannot connect ({first}); check the server "
                             "and the URL") from None
        with self.conn.cursor() as cur:
            cur.execute("CREATE EXTENSION IF NOT EXISTS postgis")
            cur.execute("CREATE TABLE IF NOT EXISTS surveys (survey_id integer PRIMARY KEY, "
                        "road text NOT NULL, date text NOT NULL, folder text, software text, "
                        "crs text, crs_wkt text, points bigint, passes integer, "
                        "station_offset_m double precision, UNIQUE (road, date))")
            cur.execute("CREATE TABLE IF NOT EXISTS profiles (survey_id integer REFERENCES "
                        "surveys ON DELETE CASCADE, lane integer, s_m double precision, "
                        "t_m double precision, height_mm double precision)")
            cur.execute("LOCK TABLE surveys IN EXCLUSIVE MODE")
        return self

    def __exit__(self, kind, value, tb):
        if kind is None:
            self.conn.commit()
        else:
            self.conn.rollback()
        self.conn.close()
        return False

    def _dicts(self, sql, args=()):
        with self.conn.cursor() as cur:
            cur.execute(sql, args)
            if cur.description is None:
                return []
            names = [d.name for d in cur.description]
            return [dict(zip(names, r)) for r in cur.fetchall()]

    def _has(self, table):
        return bool(self._dicts("SELECT to_regclass(%s) AS t", (table,))[0]["t"])

    def state(self, road):
        surveys = self._dicts("SELECT survey_id, road, date, folder, software, crs, points, "
                              "passes, station_offset_m, crs_wkt FROM surveys")
        crs = next((sv["crs_wkt"] for sv in surveys if sv.get("crs_wkt")), None)
        for sv in surveys:
            sv.pop("crs_wkt", None)
        sections, geoms = [], []
        if self._has("sections"):
            for r in self._dicts("SELECT *, ST_AsBinary(geom) AS wkb FROM sections "
                                 "WHERE road = %s", (road,)):
                geoms.append(bytes(r.pop("wkb")))
                r.pop("geom", None)
                sections.append(r)
        return {"surveys": surveys, "sections": sections, "geoms": geoms, "crs": crs}

    def profiles(self, survey_id):
        return self._dicts("SELECT survey_id, lane, s_m, t_m, height_mm FROM profiles "
                           "WHERE survey_id = %s", (survey_id,))

    def _table(self, name, row, srid):
        cols = []
        for k in row:
            kind = "integer" if k in _INT else "text" if k in _TEXT else "double precision"
            cols.append(f'"{k}" {kind}')
        ref = " REFERENCES surveys ON DELETE CASCADE" if "survey_id" in row else ""
        with self.conn.cursor() as cur:
            cur.execute(f"CREATE TABLE IF NOT EXISTS {name} ("
                        + ", ".join(c + (ref if c.startswith('"survey_id"') else "")
                                    for c in cols)
                        + f", geom geometry(MultiPolygon, {srid}))")
            for c in cols:
                cur.execute(f"ALTER TABLE {name} ADD COLUMN IF NOT EXISTS {c}")

    def _insert(self, name, rows, geoms, srid):
        if not rows:
            return
        names = list(rows[0])
        sql = (f"INSERT INTO {name} (" + ", ".join(f'"{n}"' for n in names) + ", geom) "
               "VALUES (" + ", ".join(["%s"] * len(names)) +
               f", ST_Multi(ST_SetSRID(ST_GeomFromWKB(%s), {srid})))")
        with self.conn.cursor() as cur:
            cur.executemany(sql, [[_sql_value(r[n]) for n in names] + [g]
                                  for r, g in zip(rows, geoms)])

    def commit(self, road, old, row, sections, geoms, profiles, trends, trend_geoms, crs):
        srid = CRS.from_wkt(crs).to_epsg() or 0
        with self.conn.cursor() as cur:
            if old:
                cur.execute("DELETE FROM surveys WHERE survey_id = ANY(%s)", (old,))
            cur.execute("INSERT INTO surveys (survey_id, road, date, folder, software, crs, "
                        "crs_wkt, points, passes, station_offset_m) VALUES "
                        "(%s, %s, %s, %s, %s, %s, %s, %s, %s, %s)",
                        (row["survey_id"], row["road"], row["date"], row["folder"],
                         row["software"], row["crs"], crs, row["points"], row["passes"],
                         row["station_offset_m"]))
            with cur.copy("COPY profiles (survey_id, lane, s_m, t_m, height_mm) FROM STDIN") \
                    as cp:
                for p in profiles:
                    cp.write_row((p["survey_id"], p["lane"], p["s_m"], p["t_m"],
                                  p["height_mm"]))
        if sections:
            self._table("sections", sections[0], srid)
            self._insert("sections", sections, geoms, srid)
        if trends:
            self._table("trends", trends[0], srid)
            with self.conn.cursor() as cur:
                cur.execute("DELETE FROM trends WHERE road = %s", (road,))
            self._insert("trends", trends, trend_geoms, srid)

    def rows(self, layer):
        if not self._has(layer):
            return []
        out = self._dicts(f"SELECT * FROM {layer}")
        for r in out:
            r.pop("geom", None)
            r.pop("crs_wkt", None)
        return out


def _sql_value(v):
    if isinstance(v, float) and not np.isfinite(v):
        return None
    if isinstance(v, np.floating):
        return float(v)
    if isinstance(v, np.integer):
        return int(v)
    return v


def _trends(surveys, sections, geoms):
    """Per road, lane, section length and common start: the history of the trended
    measures and their rates per year."""
    when = {s["survey_id"]: Date.fromisoformat(s["date"]) for s in surveys}
    groups: dict = {}
    for r, g in zip(sections, geoms):
        key = (r["road"], r["lane"], r["section_m"], round(r["s_common_start_m"] /
                                                           r["section_m"]) * r["section_m"])
        groups.setdefault(key, []).append((when[r["survey_id"]], r, g))
    rows, out_geom = [], []
    for (road, lane, length, start), items in sorted(groups.items()):
        items.sort(key=lambda x: x[0])
        years = np.array([(d - items[0][0]).days / 365.25 for d, _, _ in items])
        row = {"road": road, "lane": int(lane), "section_m": float(length),
               "s_common_start_m": float(start), "surveys": len(items),
               "first_date": items[0][0].isoformat(), "last_date": items[-1][0].isoformat()}
        for m in TRENDED:
            v = np.array([_num(r.get(m)) for _, r, _ in items])
            row[f"{m}_latest"] = float(v[-1])
            ok = np.isfinite(v)
            rate = np.nan
            if ok.sum() >= 2 and np.ptp(years[ok]) > 0:
                rate = float(np.polyfit(years[ok], v[ok], 1)[0])
            row[f"{m}_per_year"] = rate
        rows.append(row)
        out_geom.append(items[-1][2])
    return rows, out_geom


def rank(db, measure: str = "rut_max_mm", *, top: int = 20, section_m: float = 10.0,
         worst: str | None = None) -> list[dict]:
    """The ``top`` worst sections of the network by ``measure`` (a column of sections.csv,
    or a trend such as ``rut_max_mm_per_year``), on each road's latest survey."""
    if "://" not in str(db) and not Path(db).exists():
        raise InputError(f"{db}: no such database; add a survey with `roadmetry db add`")
    with open_store(db) as store:
        if measure.endswith("_per_year") or measure.endswith("_latest"):
            rows = [r for r in store.rows("trends") if r["section_m"] == section_m]
        else:
            latest: dict = {}
            for sv in store.rows("surveys"):
                if sv["road"] not in latest or sv["date"] > latest[sv["road"]]["date"]:
                    latest[sv["road"]] = sv
            ids = {sv["survey_id"] for sv in latest.values()}
            rows = [r for r in store.rows("sections")
                    if r["survey_id"] in ids and r["section_m"] == section_m]
    if rows and measure not in rows[0]:
        raise InputError(f"measure {measure!r}: not in the database; use a column of "
                         "sections.csv (rut_max_mm, mri_m_per_km, distress_level_pct, mci, "
                         "...) or a trend (rut_max_mm_per_year, mri_m_per_km_per_year)")
    worst = worst or ("min" if measure == "mci" else "max")
    sign = 1.0 if worst == "min" else -1.0
    rows = [r for r in rows if np.isfinite(_num(r[measure]))]
    rows.sort(key=lambda r: sign * _num(r[measure]))
    return rows[:top]
