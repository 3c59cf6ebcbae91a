# SPDX-License-Identifier: BSD-3-Clause
"""The network database: surveys of many roads, kept over time, in one GeoPackage.

``add_survey`` takes a finished run's folder with the road's name and the survey's date.
The road's first survey fixes its stations; a later survey's stations are moved onto them
by the offset that best matches its transverse profiles to the first survey's
(:func:`roadmetry.compare.compare_transverse`: the two seldom start at the same spot).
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

import os
from datetime import date as Date
from pathlib import Path

import numpy as np

from roadmetry.errors import InputError

#: Measures kept per section (all numeric columns of sections.csv are; these trend).
TRENDED = ("rut_max_mm", "mri_m_per_km")
#: Profiles kept per survey: every this-many metres of station.
PROFILE_STEP_M = 1.0


def _read_layers(path: Path) -> dict:
    """layer -> (list of row dicts, list of WKB geometries or None)."""
    import pyogrio
    import pyogrio.raw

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
    import pyogrio.raw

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


def _num(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return np.nan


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


def add_survey(db_path, run_folder, *, road: str, date: str, max_shift_m: float = 5.0) -> dict:
    """Add (or replace) the survey in ``run_folder`` as road ``road`` on ``date``
    (YYYY-MM-DD); returns its row in ``surveys``."""
    import shapely

    from roadmetry.compare import compare_transverse, read_our_profiles
    from roadmetry.export.gpkg import condition, open_run, section_polygon

    db_path = Path(db_path)
    try:
        day = Date.fromisoformat(date)
    except ValueError:
        raise InputError(f"--date {date!r}: give the survey's date as YYYY-MM-DD") from None
    if not road.strip():
        raise InputError("--road: give the road's name")
    run = open_run(run_folder)
    layers = _read_layers(db_path)
    surveys, _, _ = layers.get("surveys", ([], None, None))
    sections, sec_geom, db_crs = layers.get("sections", ([], [], None))
    profiles, _, _ = layers.get("profiles", ([], None, None))
    crs = run.crs_wkt()
    if db_crs and sections:
        from pyproj import CRS

        if not CRS.from_user_input(db_crs).equals(CRS.from_wkt(crs)):
            raise InputError(f"{run_folder}: its CRS ({run.summary.get('crs')}) is not the "
                             "database's; reproject the survey (--set read.crs=...) or use "
                             "another database")
    # the same road and date again: the old copy goes
    old = [s["survey_id"] for s in surveys if s["road"] == road and s["date"] == day.isoformat()]
    keep = [i for i, r in enumerate(sections) if r["survey_id"] not in old]
    sections = [sections[i] for i in keep]
    sec_geom = [sec_geom[i] for i in keep]
    profiles = [p for p in profiles if p["survey_id"] not in old]
    surveys = [s for s in surveys if s["survey_id"] not in old]
    sid = max([s["survey_id"] for s in surveys] + [0]) + 1

    ours = read_our_profiles(run.folder)
    first = [s for s in sorted(surveys, key=lambda s: s["date"]) if s["road"] == road]
    offset = 0.0
    if first:
        base = first[0]
        # the first survey's profiles, in its own stations, as the reference
        ref = _profiles_dict(profiles, base["survey_id"])
        offset, _, agree, _ = compare_transverse(ours, ref, max_shift_m=max_shift_m)
        offset = -offset  # our station + offset = the first survey's station
    new_row = {"survey_id": sid, "road": road, "date": day.isoformat(),
               "folder": str(Path(run_folder).resolve()),
               "software": run.summary.get("software", ""),
               "crs": run.summary.get("crs", ""), "points": int(run.summary.get("points", 0)),
               "passes": int(len(run.summary.get("pass_ids", [])) or 1),
               "station_offset_m": round(offset, 3)}
    surveys.append(new_row)
    for r in run.read_csv("sections.csv"):
        row = {"survey_id": sid, "road": road, "date": day.isoformat()}
        for k, v in r.items():
            row[k] = v if k == "flags" else _num(v)
        row["lane"] = int(row["lane"])
        row["s_common_start_m"] = row["s_start_m"] + offset
        row["condition"] = condition(r.get("mci"))
        sections.append(row)
        sec_geom.append(shapely.to_wkb(section_polygon(run, _num(r["s_start_m"]),
                                                       _num(r["s_end_m"]),
                                                       _num(r["t_right_m"]),
                                                       _num(r["t_left_m"]))))
    step = max(1, int(round(PROFILE_STEP_M / float(ours.stations_m[1] - ours.stations_m[0])))) \
        if len(ours.stations_m) > 1 else 1
    for lane, g in ours.heights_mm.items():
        for i in range(0, len(ours.stations_m), step):
            for j in np.flatnonzero(np.isfinite(g[i])):
                profiles.append({"survey_id": sid, "lane": int(lane),
                                 "s_m": float(ours.stations_m[i]),
                                 "t_m": float(ours.t_m[j]), "height_mm": float(g[i, j])})
    trend_rows, trend_geom = _trends(surveys, sections, sec_geom)
    tmp = db_path.with_name(f".{db_path.stem}.part.gpkg")
    if tmp.exists():
        tmp.unlink()
    try:
        _write_layers(tmp, {"surveys": (surveys, None, None),
                            "sections": (sections, sec_geom, crs),
                            "profiles": (profiles, None, None),
                            "trends": (trend_rows, trend_geom, crs)})
        os.replace(tmp, db_path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return new_row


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


def rank(db_path, measure: str = "rut_max_mm", *, top: int = 20, section_m: float = 10.0,
         worst: str | None = None) -> list[dict]:
    """The ``top`` worst sections of the network by ``measure`` (a column of sections.csv,
    or a trend rate such as ``rut_max_mm_per_year``), on each road's latest survey."""
    db_path = Path(db_path)
    if not db_path.exists():
        raise InputError(f"{db_path}: no such database; add a survey with `roadmetry db add`")
    layers = _read_layers(db_path)
    if measure.endswith("_per_year") or measure.endswith("_latest"):
        rows = [r for r in layers["trends"][0] if r["section_m"] == section_m]
    else:
        surveys = layers["surveys"][0]
        latest = {}
        for s in surveys:
            if s["road"] not in latest or s["date"] > latest[s["road"]]["date"]:
                latest[s["road"]] = s
        ids = {s["survey_id"] for s in latest.values()}
        rows = [r for r in layers["sections"][0]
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

