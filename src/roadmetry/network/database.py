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

Every add is one SQL transaction (:mod:`roadmetry.network.gpkg_store` for the
GeoPackage, :mod:`roadmetry.network.postgis_store` for PostGIS): adds from several
processes at once all land, one after the other; a failed or killed add leaves the database
as it was; an add writes only its survey's rows and its road's trends. Adding a survey again
(same road and date) replaces it under its survey number.
"""

from __future__ import annotations

from datetime import date as Date
from pathlib import Path

import numpy as np
from pyproj import CRS

from roadmetry.checks import count, non_negative, positive
from roadmetry.condition.classes import as_float as _num
from roadmetry.condition.classes import condition
from roadmetry.errors import ConfigError, InputError
from roadmetry.export.gpkg import section_polygon
from roadmetry.export.view import open_run
from roadmetry.network.compare import compare_transverse, read_our_profiles
from roadmetry.network.gpkg_store import GpkgStore
from roadmetry.network.postgis_store import PostgisStore

#: Measures kept per section (all numeric columns of sections.csv are; these trend).
TRENDED = ("rut_max_mm", "mri_m_per_km")
#: Profiles kept per survey: every this-many metres of station.
PROFILE_STEP_M = 1.0


def _profiles_dict(rows, shift_m: float = 0.0):
    """station -> (offsets, heights mm) of one survey's stored profiles (lanes merged:
    the comparison cancels the cross slope per lane again)."""
    out: dict = {}
    for r in rows:
        out.setdefault(r["s_m"] + shift_m, []).append((r["t_m"], r["height_mm"]))
    return {s: (np.array([p[0] for p in v]), np.array([p[1] for p in v]))
            for s, v in sorted(out.items())}


def _survey_rows(run, run_folder, ours, *, road, day, sid, offset):
    """The survey's rows in ``sections`` (with their map outlines) and ``profiles``."""
    sections, geoms = [], []
    for r in run.table("sections.csv"):
        sec = {"survey_id": sid, "road": road, "date": day}
        for k, v in r.items():
            sec[k] = v if k == "flags" else _num(v)
        sec["lane"] = int(sec["lane"])
        sec["s_common_start_m"] = sec["s_start_m"] + offset
        sec["condition"] = condition(r.get("mci"))
        sections.append(sec)
        geoms.append(section_polygon(run, _num(r["s_start_m"]), _num(r["s_end_m"]),
                                     _num(r["t_right_m"]), _num(r["t_left_m"])))
    step = max(1, int(round(PROFILE_STEP_M / float(ours.stations_m[1] -
                                                   ours.stations_m[0])))) \
        if len(ours.stations_m) > 1 else 1
    profiles = []
    for lane, g in ours.heights_mm.items():
        for i in range(0, len(ours.stations_m), step):
            for j in np.flatnonzero(np.isfinite(g[i])):
                profiles.append({"survey_id": sid, "lane": int(lane),
                                 "s_m": float(ours.stations_m[i]), "t_m": float(ours.t_m[j]),
                                 "height_mm": float(g[i, j])})
    return sections, geoms, profiles


def _rebuilt_polygon(row: dict, folder: str | None):
    """A version-1 section's map outline rebuilt from its run ``folder`` where that is
    still there, else None."""
    try:
        run = open_run(folder) if folder else None
    except InputError:
        return None
    if run is None:
        return None
    return section_polygon(run, _num(row["s_start_m"]), _num(row["s_end_m"]),
                           _num(row["t_right_m"]), _num(row["t_left_m"]))


def add_survey(db, run_folder, *, road: str, date: str, max_shift_m: float = 5.0,
               busy_timeout_s: float = 600.0, input_sha256: str | None = None) -> dict:
    """Add (or replace) the survey in ``run_folder`` as road ``road`` on ``date``
    (YYYY-MM-DD) to the database ``db`` (a GeoPackage path, or a ``postgresql://`` URL);
    returns its row in ``surveys`` (with ``replaced``: whether it took an earlier copy's
    place). One transaction: concurrent adds wait for each other up to
    ``busy_timeout_s``."""

    try:
        day = Date.fromisoformat(date).isoformat()
    except ValueError:
        raise InputError(f"--date {date!r}: give the survey's date as YYYY-MM-DD") from None
    if not road.strip():
        raise InputError("--road: give the road's name")
    non_negative("--max-shift", max_shift_m, "the largest station offset to the road's "
                 "first survey, a distance >= 0 m")
    run = open_run(run_folder)
    ours = read_our_profiles(Path(run_folder))
    crs = run.crs_wkt()
    with open_store(db, write=True, crs_wkt=crs, busy_timeout_s=busy_timeout_s) as store:
        have = store.crs_wkt()
        if have and not CRS.from_user_input(have).equals(CRS.from_wkt(crs)):
            raise InputError(f"{run_folder}: its CRS ({run.summary.get('crs')}) is not the "
                             "database's; reproject the survey (--set read.crs=...) or use "
                             "another database")
        surveys = store.surveys(road)
        old = [sv["survey_id"] for sv in surveys if sv["date"] == day]
        for sid_old in old:
            store.delete_survey(sid_old)
        sid = old[0] if old else store.next_survey_id()
        first = sorted((sv for sv in surveys if sv["survey_id"] not in old),
                       key=lambda sv: sv["date"])
        offset = 0.0
        if first:
            # the first survey's profiles, in its own stations, as the reference
            ref = _profiles_dict(store.profiles(first[0]["survey_id"]))
            ds, _, _, _ = compare_transverse(ours, ref, max_shift_m=max_shift_m)
            offset = -ds  # our station + offset = the first survey's station
        row = {"survey_id": sid, "road": road, "date": day,
               "folder": str(Path(run_folder).resolve()),
               "software": run.summary.get("software", ""),
               "crs": run.summary.get("crs", ""), "points": int(run.summary.get("points", 0)),
               "passes": int(len(run.summary.get("pass_ids", [])) or 1),
               "station_offset_m": round(offset, 3)}
        if input_sha256 is not None:
            row["input_sha256"] = input_sha256
        sections, geoms, profiles = _survey_rows(run, run_folder, ours, road=road, day=day,
                                                 sid=sid, offset=offset)
        store.insert_survey(dict(row, crs_wkt=crs), sections, geoms, profiles)
        road_surveys = store.surveys(road)
        road_sections, road_geoms = store.sections(road=road)
        trend_rows, trend_geoms = section_trends(road_surveys, road_sections, road_geoms)
        store.replace_trends(road, trend_rows, trend_geoms)
    return dict(row, replaced=bool(old))


def survey_checksums(db) -> dict[tuple[str, str], str]:
    """(road, date) -> the input checksum each survey was added with (``network run``);
    empty where the database does not exist yet."""
    text = str(db)
    if not text.startswith(("postgresql://", "postgres://")) and not Path(text).exists():
        return {}
    with open_store(db) as store:
        return {(sv["road"], sv["date"]): sv.get("input_sha256") or ""
                for sv in store.surveys()}


def open_store(db, *, write: bool = False, crs_wkt: str | None = None,
               busy_timeout_s: float = 600.0):
    """The database behind ``db``: a GeoPackage path, or a ``postgresql://`` URL.
    ``write``: one transaction (a new GeoPackage is created in ``crs_wkt``)."""
    text = str(db)
    if text.startswith(("postgresql://", "postgres://")):
        return PostgisStore(text, write=write)
    if "://" in text:
        raise InputError(f"--db {text}: give a GeoPackage path or a postgresql:// URL")
    return GpkgStore(Path(text), write=write, busy_timeout_s=busy_timeout_s,
                     crs_wkt=crs_wkt, polygon_of=_rebuilt_polygon)


def section_trends(surveys, sections, geoms):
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
    top = count("--top", top, 1, "how many sections to list, a whole number >= 1")
    positive("--section", section_m, "a section length in metres > 0 (one the surveys "
             "were run with, such as 10 or 100)")
    with open_store(db) as store:
        trend = measure.endswith("_per_year") or measure.endswith("_latest")
        if trend:
            rows = store.rows("trends")
        else:
            latest: dict = {}
            for sv in store.surveys():
                if sv["road"] not in latest or sv["date"] > latest[sv["road"]]["date"]:
                    latest[sv["road"]] = sv
            rows = [r for sv in latest.values()
                    for r in store.rows("sections", survey_id=sv["survey_id"])]
    lengths = sorted({float(r["section_m"]) for r in rows})
    rows = [r for r in rows if r["section_m"] == section_m]
    if lengths and not rows:
        raise ConfigError(f"--section {section_m:g}: the database has sections of "
                          f"{', '.join(f'{x:g}' for x in lengths)} m; give one of those")
    if rows and measure not in rows[0]:
        raise InputError(f"measure {measure!r}: not in the database; use a column of "
                         "sections.csv (rut_max_mm, mri_m_per_km, distress_level_pct, mci, "
                         "...) or a trend (rut_max_mm_per_year, mri_m_per_km_per_year)")
    worst = worst or ("min" if measure == "mci" else "max")
    sign = 1.0 if worst == "min" else -1.0
    rows = [r for r in rows if np.isfinite(_num(r[measure]))]
    rows.sort(key=lambda r: sign * _num(r[measure]))
    return rows[:int(top)]
