# SPDX-License-Identifier: BSD-3-Clause
"""The network database in one GeoPackage, changed by SQL transactions.

The file is a SQLite database (GeoPackage 1.4, created by GDAL so that its metadata tables
and spatial indexes are GDAL's own), opened in write-ahead-log mode with a busy timeout:
adds from several processes wait for one another (``BEGIN IMMEDIATE``) and each lands
whole, a killed add is rolled back by SQLite on the next open, and an add touches only its
survey's rows and its road's trends. GDAL's R-tree triggers stay in force: the SQL functions
they call (``ST_MinX`` ... ``ST_IsEmpty``) are given to the connection here.

Schema versions (table ``roadmetry_meta``, key ``schema_version``):
1. written whole by GDAL at every add (roadmetry before the transactional database);
2. the same tables, with indexes on survey and road, the metadata table, and polygon
   geometries only (version 1 put a section past the path's end in as a line).
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
import struct
import tempfile
from pathlib import Path

import numpy as np
import pyogrio.raw
import shapely

from roadmetry.errors import InputError
from roadmetry.export.files import remove_leftovers, temp_prefix

SCHEMA_VERSION = 2
#: Columns that are not REAL.
INT_COLUMNS = {"survey_id", "lane", "passes", "rut_passes", "points", "surveys"}
TEXT_COLUMNS = {"road", "date", "flags", "condition", "folder", "software", "crs",
                "first_date", "last_date"}
#: The layers with a map geometry.
SPATIAL = ("sections", "trends")
_INDEXES = (("sections", "survey_id"), ("sections", "road"), ("profiles", "survey_id"),
            ("trends", "road"))
_ENVELOPE_BYTES = {0: 0, 1: 32, 2: 48, 3: 48, 4: 64}


def column_kind(name: str) -> str:
    return "INTEGER" if name in INT_COLUMNS else "TEXT" if name in TEXT_COLUMNS else "REAL"


# -- GeoPackage geometry blobs ------------------------------------------------------------

def to_blob(geom, srs_id: int) -> bytes:
    """A shapely geometry as a GeoPackage geometry blob (little-endian, xy envelope)."""
    wkb = shapely.to_wkb(geom, flavor="iso", byte_order=1)
    if shapely.is_empty(geom):
        return b"GP" + bytes([0, 0b00010001]) + struct.pack("<i", srs_id) + wkb
    x0, y0, x1, y1 = shapely.bounds(geom)
    return (b"GP" + bytes([0, 0b00000011]) + struct.pack("<i", srs_id)
            + struct.pack("<4d", x0, x1, y0, y1) + wkb)


def _header(blob):
    if blob is None or len(blob) < 8 or blob[:2] != b"GP":
        return None
    flags = blob[3]
    return flags, _ENVELOPE_BYTES.get((flags >> 1) & 7, 0)


def from_blob(blob):
    """A GeoPackage geometry blob as a shapely geometry (None for NULL)."""
    head = _header(blob)
    if head is None:
        return None
    return shapely.from_wkb(bytes(blob[8 + head[1]:]))


def _bound(k):
    def fn(blob):
        head = _header(blob)
        if head is None or head[0] & 0b00010000:
            return None
        if head[1]:
            # envelope: minx, maxx, miny, maxy
            order = "<" if head[0] & 1 else ">"
            return struct.unpack_from(order + "4d", blob, 8)[k]
        x0, y0, x1, y1 = shapely.bounds(from_blob(blob))
        return (x0, x1, y0, y1)[k]
    return fn


def _is_empty(blob):
    head = _header(blob)
    if head is None:
        return 1
    return int(bool(head[0] & 0b00010000) or shapely.is_empty(from_blob(blob)))


def _sql_functions(conn):
    for k, name in enumerate(("ST_MinX", "ST_MaxX", "ST_MinY", "ST_MaxY")):
        conn.create_function(name, 1, _bound(k), deterministic=True)
    conn.create_function("ST_IsEmpty", 1, _is_empty, deterministic=True)


def _q(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


# -- creation and migration ---------------------------------------------------------------

def _create(path: Path, crs_wkt: str) -> None:
    """A new, empty database at ``path``, created beside it and linked into place, so that
    of two processes creating it at once one wins and the other uses its file."""
    remove_leftovers(path)
    fd, tmp = tempfile.mkstemp(prefix=temp_prefix(path), suffix=".tmp.gpkg", dir=path.parent)
    os.close(fd)
    os.unlink(tmp)
    try:
        empty_geom = np.array([], dtype=object)
        ints = np.array([], dtype=np.int64)
        texts = np.array([], dtype=object)
        for layer, names in (("sections", ["survey_id", "road", "date", "lane"]),
                             ("trends", ["road", "lane"])):
            pyogrio.raw.write(tmp, empty_geom, [ints if column_kind(n) == "INTEGER"
                                                else texts for n in names], names,
                              layer=layer, driver="GPKG", geometry_type="MultiPolygon",
                              crs=crs_wkt, append=Path(tmp).exists())
        for layer, names in (("surveys", ["survey_id", "road", "date"]),
                             ("profiles", ["survey_id", "lane"]),
                             ("roadmetry_meta", ["key", "value"])):
            pyogrio.raw.write(tmp, None, [ints if column_kind(n) == "INTEGER" else texts
                                          for n in names], names, layer=layer,
                              driver="GPKG", append=True)
        conn = sqlite3.connect(tmp)
        with conn:
            conn.execute("INSERT INTO roadmetry_meta (key, value) VALUES "
                         "('schema_version', ?)", (str(SCHEMA_VERSION),))
            _indexes(conn)
        conn.close()
        try:
            os.link(tmp, path)
        except FileExistsError:
            pass
        except OSError:
            if not path.exists():
                os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def _indexes(conn):
    conn.execute("CREATE UNIQUE INDEX IF NOT EXISTS surveys_road_date ON surveys "
                 "(road, date)")
    for table, col in _INDEXES:
        conn.execute(f"CREATE INDEX IF NOT EXISTS {table}_{col} ON {_q(table)} ({_q(col)})")


def _head(path: Path) -> bytes:
    with open(path, "rb") as f:
        return f.read(16)


def _tables(conn) -> set:
    return {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}


def _version(conn) -> int:
    tables = _tables(conn)
    if "roadmetry_meta" not in tables:
        return 1 if "surveys" in tables else 0
    row = conn.execute("SELECT value FROM roadmetry_meta WHERE key = 'schema_version'"
                       ).fetchone()
    return int(row[0]) if row else 1


def _migrate_1_to_2(conn, polygon_of) -> None:
    """Version 1 -> 2 in the caller's transaction: the metadata table, indexes, and each
    section's geometry that is not a polygon rebuilt from its run (``polygon_of(row,
    folder)``) or left out (its row stays)."""
    conn.execute("CREATE TABLE roadmetry_meta (fid INTEGER PRIMARY KEY AUTOINCREMENT NOT "
                 "NULL, key TEXT UNIQUE NOT NULL, value TEXT)")
    conn.execute("INSERT INTO gpkg_contents (table_name, data_type, identifier) VALUES "
                 "('roadmetry_meta', 'attributes', 'roadmetry_meta')")
    conn.execute("INSERT INTO roadmetry_meta (key, value) VALUES ('schema_version', '2')")
    _indexes(conn)
    folders = dict(conn.execute("SELECT survey_id, folder FROM surveys").fetchall())
    for layer in SPATIAL:
        if layer not in _tables(conn):
            continue
        srs = _srs_id(conn, layer)
        cols = [r[1] for r in conn.execute(f"PRAGMA table_info({_q(layer)})")]
        for row in conn.execute(f"SELECT * FROM {_q(layer)}").fetchall():
            r = dict(zip(cols, row))
            g = from_blob(r["geom"])
            if g is None or g.geom_type == "MultiPolygon":
                continue
            new = polygon_of(r, folders.get(r.get("survey_id"))) \
                if layer == "sections" else None
            conn.execute(f"UPDATE {_q(layer)} SET geom = ? WHERE fid = ?",
                         (to_blob(new, srs) if new is not None else None, r["fid"]))


def _srs_id(conn, layer) -> int:
    row = conn.execute("SELECT srs_id FROM gpkg_geometry_columns WHERE table_name = ?",
                       (layer,)).fetchone()
    return int(row[0]) if row else 0


class GpkgStore:
    """The network database in a GeoPackage. ``write``: one immediate transaction from
    ``__enter__`` to ``__exit__`` (committed on success, rolled back on an error or kill);
    otherwise read only."""

    def __init__(self, path: Path, *, write: bool = False, busy_timeout_s: float = 600.0,
                 crs_wkt: str | None = None, polygon_of=None):
        self.path = Path(path)
        self.write = write
        self.busy_timeout_s = busy_timeout_s
        self.crs_for_new = crs_wkt
        self.polygon_of = polygon_of or (lambda row, folder: None)
        self.conn: sqlite3.Connection | None = None

    def __enter__(self):
        p = self.path
        if p.is_dir():
            raise InputError(f"--db {p}: is a folder; give a GeoPackage file (network.gpkg)")
        if p.exists() and p.stat().st_size and _head(p) != b"SQLite format 3\x00":
            raise InputError(f"--db {p}: not a GeoPackage (not an SQLite file); give the "
                             "network's .gpkg or a new file name")
        if not p.exists():
            if not self.write:
                raise InputError(f"{p}: no such database; add a survey with `roadmetry db "
                                 "add`")
            p.parent.mkdir(parents=True, exist_ok=True)
            _create(p, self.crs_for_new)
        try:
            self.conn = self._connect("?mode=rw")
            _sql_functions(self.conn)
            version = self._checked_version()
            if self.write:
                # (only a file known to be the network's is switched to the log)
                self.conn.execute("PRAGMA journal_mode = WAL")
                self.conn.execute("BEGIN IMMEDIATE")
                version = _version(self.conn)
        except sqlite3.DatabaseError as exc:
            self._close()
            raise InputError(f"--db {p}: not a usable GeoPackage ({exc}); give the "
                             "network's .gpkg or a new file name") from None
        if version < SCHEMA_VERSION:
            if not self.write:
                self._close()
                raise InputError(f"--db {p}: an older database (schema {version}); add a "
                                 "survey to it with `roadmetry db add` to migrate it")
            try:
                _migrate_1_to_2(self.conn, self.polygon_of)
            except BaseException:
                self.conn.execute("ROLLBACK")
                self._close()
                raise
        return self

    def _checked_version(self) -> int:
        p = self.path
        version = _version(self.conn)
        if version > SCHEMA_VERSION:
            self._close()
            raise InputError(f"--db {p}: written by a newer roadmetry (schema "
                             f"{version}); upgrade roadmetry to use it")
        if not {"surveys", "sections", "profiles", "trends"} <= _tables(self.conn):
            self._close()
            raise InputError(f"--db {p}: a GeoPackage without the network's layers "
                             "(surveys, sections, profiles, trends); give the network's "
                             ".gpkg or a new file name")
        return version

    def _connect(self, mode):
        """A connection; a reader on a read-only medium opens the file read-only (its
        write-ahead log, if any, then stays beside it)."""
        uri = self.path.resolve().as_uri()
        try:
            return sqlite3.connect(uri + mode, uri=True, timeout=self.busy_timeout_s,
                                   isolation_level=None)
        except sqlite3.OperationalError:
            if self.write:
                raise
            return sqlite3.connect(uri + "?mode=ro", uri=True, timeout=self.busy_timeout_s,
                                   isolation_level=None)

    def _close(self):
        if self.conn is not None:
            self.conn.close()
            self.conn = None

    def __exit__(self, kind, value, tb):
        try:
            if self.write and self.conn is not None:
                self.conn.execute("COMMIT" if kind is None else "ROLLBACK")
        finally:
            self._close()
        return False

    # -- reading --

    def _select(self, table, where: dict | None = None, geometry: bool = False):
        cols = [r[1] for r in self.conn.execute(f"PRAGMA table_info({_q(table)})")]
        keep = [c for c in cols if c not in ("fid", "geom")]
        sql = f"SELECT {', '.join(map(_q, keep))}{', geom' if geometry else ''} " \
              f"FROM {_q(table)}"
        args: list = []
        if where:
            sql += " WHERE " + " AND ".join(f"{_q(k)} = ?" for k in where)
            args = list(where.values())
        rows, geoms = [], []
        for r in self.conn.execute(sql + " ORDER BY fid", args):
            rows.append({k: (np.nan if v is None and column_kind(k) == "REAL" else v)
                         for k, v in zip(keep, r)})
            if geometry:
                geoms.append(r[-1])
        return (rows, geoms) if geometry else rows

    def crs_wkt(self):
        """The database's CRS (WKT) where it holds a survey, else None."""
        if not self.conn.execute("SELECT 1 FROM surveys LIMIT 1").fetchone():
            return None
        row = self.conn.execute(
            "SELECT s.definition FROM gpkg_spatial_ref_sys s JOIN gpkg_geometry_columns g "
            "ON g.srs_id = s.srs_id WHERE g.table_name = 'sections'").fetchone()
        return row[0] if row else None

    def surveys(self, road: str | None = None) -> list[dict]:
        return self._select("surveys", {"road": road} if road is not None else None)

    def profiles(self, survey_id: int) -> list[dict]:
        return self._select("profiles", {"survey_id": survey_id})

    def sections(self, **where):
        """(rows, geometries as shapely) of the sections matching ``where``."""
        rows, blobs = self._select("sections", where or None, geometry=True)
        return rows, [from_blob(b) for b in blobs]

    def rows(self, layer: str, **where) -> list[dict]:
        return self._select(layer, where or None)

    def next_survey_id(self) -> int:
        return int(self.conn.execute("SELECT COALESCE(MAX(survey_id), 0) + 1 FROM surveys"
                                     ).fetchone()[0])

    # -- writing (inside the transaction) --

    def _columns(self, table, names):
        have = {r[1] for r in self.conn.execute(f"PRAGMA table_info({_q(table)})")}
        for n in names:
            if n not in have:
                self.conn.execute(f"ALTER TABLE {_q(table)} ADD COLUMN {_q(n)} "
                                  f"{column_kind(n)}")

    def _insert(self, table, rows, geoms=None):
        if not rows:
            return
        names = list(rows[0])
        self._columns(table, names)
        cols = ", ".join(map(_q, names)) + (", geom" if geoms is not None else "")
        marks = ", ".join(["?"] * (len(names) + (geoms is not None)))
        srs = _srs_id(self.conn, table) if geoms is not None else 0
        data = []
        for k, r in enumerate(rows):
            vals = [_value(r.get(n)) for n in names]
            if geoms is not None:
                vals.append(to_blob(geoms[k], srs) if geoms[k] is not None else None)
            data.append(vals)
        self.conn.executemany(f"INSERT INTO {_q(table)} ({cols}) VALUES ({marks})", data)
        if geoms is not None:
            self._extent(table, [g for g in geoms if g is not None and not g.is_empty])

    def _extent(self, table, geoms):
        if not geoms:
            return
        b = shapely.bounds(np.array(geoms, dtype=object))
        x0, y0 = np.nanmin(b[:, 0]), np.nanmin(b[:, 1])
        x1, y1 = np.nanmax(b[:, 2]), np.nanmax(b[:, 3])
        self.conn.execute(
            "UPDATE gpkg_contents SET min_x = MIN(COALESCE(min_x, ?), ?), "
            "min_y = MIN(COALESCE(min_y, ?), ?), max_x = MAX(COALESCE(max_x, ?), ?), "
            "max_y = MAX(COALESCE(max_y, ?), ?) WHERE table_name = ?",
            (x0, x0, y0, y0, x1, x1, y1, y1, table))

    def _touch(self, tables):
        self.conn.executemany("UPDATE gpkg_contents SET last_change = "
                              "strftime('%Y-%m-%dT%H:%M:%fZ', 'now') WHERE table_name = ?",
                              [(t,) for t in tables])

    def delete_survey(self, survey_id: int) -> None:
        for table in ("profiles", "sections", "surveys"):
            self.conn.execute(f"DELETE FROM {table} WHERE survey_id = ?", (survey_id,))

    def insert_survey(self, row: dict, sections, geoms, profiles) -> None:
        self._insert("surveys", [row])
        self._insert("sections", sections, geoms)
        self._insert("profiles", profiles)
        self._touch(("surveys", "sections", "profiles"))

    def replace_trends(self, road: str, rows, geoms) -> None:
        self.conn.execute("DELETE FROM trends WHERE road = ?", (road,))
        self._insert("trends", rows, geoms)
        self._touch(("trends",))


def _value(v):
    if isinstance(v, (np.floating, float)):
        return float(v) if np.isfinite(v) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, bool):
        return int(v)
    return v
