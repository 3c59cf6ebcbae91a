# SPDX-License-Identifier: BSD-3-Clause
"""The network database on a PostgreSQL server with PostGIS.

Tables surveys, sections, profiles and trends (created on first use), with the schema's
version in ``roadmetry_meta``. A store opened to write is one transaction holding an
advisory lock, so that adds from several processes (the tables' creation included) follow
one another and each lands whole or not at all.
"""

from __future__ import annotations

import numpy as np
import shapely
from pyproj import CRS

from roadmetry.errors import InputError
from roadmetry.network.gpkg_store import SCHEMA_VERSION, column_kind

#: The advisory lock of roadmetry's adds (any fixed 64-bit key).
_LOCK_KEY = 0x524F41444D4554
_PG_KIND = {"INTEGER": "integer", "TEXT": "text", "REAL": "double precision"}


def _first_line(exc) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


class PostgisStore:
    """The network database behind a ``postgresql://`` URL (see the module's text)."""

    def __init__(self, url: str, *, write: bool = False, crs_wkt: str | None = None,
                 polygon_of=None):
        self.url = url
        self.write = write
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
            raise InputError(f"--db {self.url}: cannot connect ({_first_line(exc)}); check "
                             "the server and the URL") from None
        try:
            self._ensure_postgis(psycopg)
            if self.write:
                self.conn.execute("SELECT pg_advisory_xact_lock(%s)", (_LOCK_KEY,))
                self._schema()
            elif not self._has("surveys"):
                raise InputError(f"--db {self.url}: no surveys in this database; add one "
                                 "with `roadmetry db add`")
            version = self._version()
            if version > SCHEMA_VERSION:
                raise InputError(f"--db {self.url}: written by a newer roadmetry (schema "
                                 f"{version}); upgrade roadmetry to use it")
        except BaseException:
            self.conn.rollback()
            self.conn.close()
            raise
        return self

    def _ensure_postgis(self, psycopg):
        if self._dicts("SELECT 1 AS ok FROM pg_extension WHERE extname = 'postgis'"):
            return
        if not self.write:
            raise InputError(f"--db {self.url}: the database has no PostGIS; enable it with "
                             "`CREATE EXTENSION postgis;` (as the database's owner or a "
                             "superuser)")
        try:
            with self.conn.transaction():
                self.conn.execute("CREATE EXTENSION IF NOT EXISTS postgis")
        except psycopg.Error as exc:
            raise InputError(
                f"--db {self.url}: PostGIS is not enabled in this database and could not be "
                f"enabled ({_first_line(exc)}); install PostGIS on the server (e.g. the "
                "postgresql-15-postgis-3 package) and run `CREATE EXTENSION postgis;` in "
                "the database as its owner or a superuser") from None

    def _schema(self):
        cur = self.conn.cursor()
        cur.execute("CREATE TABLE IF NOT EXISTS roadmetry_meta (key text PRIMARY KEY, "
                    "value text)")
        cur.execute("CREATE TABLE IF NOT EXISTS surveys (survey_id integer PRIMARY KEY, "
                    "road text NOT NULL, date text NOT NULL, folder text, software text, "
                    "crs text, crs_wkt text, points bigint, passes integer, "
                    "station_offset_m double precision, UNIQUE (road, date))")
        # the input's checksum (network run): added to tables made before it
        cur.execute("ALTER TABLE surveys ADD COLUMN IF NOT EXISTS input_sha256 text")
        cur.execute("CREATE TABLE IF NOT EXISTS profiles (survey_id integer REFERENCES "
                    "surveys ON DELETE CASCADE, lane integer, s_m double precision, "
                    "t_m double precision, height_mm double precision)")
        cur.execute("CREATE INDEX IF NOT EXISTS profiles_survey_id ON profiles (survey_id)")
        # version 1 (before the metadata table) had the same tables, without the indexes
        cur.execute("INSERT INTO roadmetry_meta (key, value) VALUES ('schema_version', %s) "
                    "ON CONFLICT (key) DO NOTHING", (str(SCHEMA_VERSION),))

    def _version(self) -> int:
        if not self._has("roadmetry_meta"):
            return 1
        rows = self._dicts("SELECT value FROM roadmetry_meta WHERE key = 'schema_version'")
        return int(rows[0]["value"]) if rows else 1

    def __exit__(self, kind, value, tb):
        try:
            if kind is None:
                self.conn.commit()
            else:
                self.conn.rollback()
        finally:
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

    @staticmethod
    def _where(where):
        if not where:
            return "", []
        return " WHERE " + " AND ".join(f'"{k}" = %s' for k in where), list(where.values())

    # -- reading --

    def crs_wkt(self):
        rows = self._dicts("SELECT crs_wkt FROM surveys WHERE crs_wkt IS NOT NULL LIMIT 1")
        return rows[0]["crs_wkt"] if rows else None

    def surveys(self, road: str | None = None) -> list[dict]:
        sql, args = self._where({"road": road} if road is not None else None)
        # every column but the WKT (input_sha256 is missing from tables made before it)
        rows = self._dicts("SELECT * FROM surveys" + sql + " ORDER BY survey_id", args)
        for r in rows:
            r.pop("crs_wkt", None)
        return rows

    def profiles(self, survey_id: int) -> list[dict]:
        return self._dicts("SELECT survey_id, lane, s_m, t_m, height_mm FROM profiles "
                           "WHERE survey_id = %s", (survey_id,))

    def sections(self, **where):
        if not self._has("sections"):
            return [], []
        sql, args = self._where(where)
        rows, geoms = [], []
        for r in self._dicts("SELECT *, ST_AsBinary(geom) AS wkb FROM sections" + sql, args):
            wkb = r.pop("wkb")
            geoms.append(shapely.from_wkb(bytes(wkb)) if wkb is not None else None)
            r.pop("geom", None)
            rows.append(_floats(r))
        return rows, geoms

    def rows(self, layer: str, **where) -> list[dict]:
        if not self._has(layer):
            return []
        sql, args = self._where(where)
        out = self._dicts(f"SELECT * FROM {layer}" + sql, args)
        for r in out:
            r.pop("geom", None)
            r.pop("crs_wkt", None)
        return [_floats(r) for r in out]

    def next_survey_id(self) -> int:
        return int(self._dicts("SELECT COALESCE(MAX(survey_id), 0) + 1 AS n FROM surveys"
                               )[0]["n"])

    # -- writing --

    def _table(self, name, row, srid):
        cols = [f'"{k}" {_PG_KIND[column_kind(k)]}' for k in row]
        ref = " REFERENCES surveys ON DELETE CASCADE"
        with self.conn.cursor() as cur:
            cur.execute(f"CREATE TABLE IF NOT EXISTS {name} ("
                        + ", ".join(c + (ref if c.startswith('"survey_id"') else "")
                                    for c in cols)
                        + f", geom geometry(MultiPolygon, {srid}))")
            for c in cols:
                cur.execute(f"ALTER TABLE {name} ADD COLUMN IF NOT EXISTS {c}")
            for col in ("survey_id", "road"):
                if col in row:
                    cur.execute(f"CREATE INDEX IF NOT EXISTS {name}_{col} ON {name} ({col})")
            cur.execute(f"CREATE INDEX IF NOT EXISTS {name}_geom ON {name} USING GIST (geom)")

    def _insert(self, name, rows, geoms, srid):
        if not rows:
            return
        self._table(name, rows[0], srid)
        names = list(rows[0])
        sql = (f"INSERT INTO {name} (" + ", ".join(f'"{n}"' for n in names) + ", geom) "
               "VALUES (" + ", ".join(["%s"] * len(names)) +
               f", ST_Multi(ST_SetSRID(ST_GeomFromWKB(%s), {srid})))")
        with self.conn.cursor() as cur:
            cur.executemany(sql, [[_sql_value(r.get(n)) for n in names] +
                                  [shapely.to_wkb(g) if g is not None else None]
                                  for r, g in zip(rows, geoms)])

    def delete_survey(self, survey_id: int) -> None:
        self.conn.execute("DELETE FROM surveys WHERE survey_id = %s", (survey_id,))

    def insert_survey(self, row: dict, sections, geoms, profiles) -> None:
        crs = row["crs_wkt"]
        with self.conn.cursor() as cur:
            cur.execute("INSERT INTO surveys (survey_id, road, date, folder, software, crs, "
                        "crs_wkt, points, passes, station_offset_m, input_sha256) VALUES "
                        "(%s, %s, %s, %s, %s, %s, %s, %s, %s, %s, %s)",
                        (row["survey_id"], row["road"], row["date"], row["folder"],
                         row["software"], row["crs"], crs, row["points"], row["passes"],
                         row["station_offset_m"], row.get("input_sha256")))
            with cur.copy("COPY profiles (survey_id, lane, s_m, t_m, height_mm) FROM STDIN") \
                    as cp:
                for p in profiles:
                    cp.write_row((p["survey_id"], p["lane"], p["s_m"], p["t_m"],
                                  p["height_mm"]))
        self._insert("sections", sections, geoms, self._srid(crs))

    def _srid(self, crs_wkt):
        return CRS.from_wkt(crs_wkt).to_epsg() or 0

    def replace_trends(self, road: str, rows, geoms) -> None:
        if self._has("trends"):
            self.conn.execute("DELETE FROM trends WHERE road = %s", (road,))
        self._insert("trends", rows, geoms, self._srid(self.crs_wkt()))


def _floats(r: dict) -> dict:
    return {k: (np.nan if v is None and column_kind(k) == "REAL" else v) for k, v in r.items()}


def _sql_value(v):
    if isinstance(v, float) and not np.isfinite(v):
        return None
    if isinstance(v, np.floating):
        return float(v) if np.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v
