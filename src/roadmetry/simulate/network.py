# SPDX-License-Identifier: BSD-3-Clause
"""A synthetic road network written straight into a network database: many roads, each
surveyed on several dates, its sections' measures deteriorating at known rates.

For what needs network size rather than point clouds (the web map's benchmark and
tests): each road is a smooth random curve in EPSG:28992 (RD New) with two 3.5 m lanes
cut into sections; a section's rut depth and MRI grow linearly from a random start at a
random rate per year (so a section's trend is known exactly), its MCI follows from the
rut depth (roadmetry.measures.mci, no cracking). The surveys carry no run folder.
"""

from __future__ import annotations

from datetime import date as Date
from datetime import timedelta

import numpy as np
import shapely
from pyproj import CRS

from roadmetry.condition.classes import condition
from roadmetry.measures.mci import mci
from roadmetry.network.database import open_store, section_trends

LANE_M = 3.5


def road_line(rng, length_m: float, *, origin, step_m: float = 10.0) -> np.ndarray:
    """A smooth random road centreline (x, y every ``step_m``), curvature below 1/300 m."""
    n = int(round(length_m / step_m)) + 1
    k = np.convolve(rng.normal(0, 1, n + 40), np.ones(40) / 40, mode="same")[20:20 + n]
    curvature = np.clip(k * 0.01, -1 / 300, 1 / 300)
    heading = rng.uniform(0, 2 * np.pi) + np.cumsum(curvature * step_m)
    xy = np.column_stack([np.cos(heading), np.sin(heading)]) * step_m
    return np.asarray(origin) + np.vstack([[0, 0], np.cumsum(xy[:-1], axis=0)])


def _outline(line, i0, i1, t0, t1):
    """The quadrilateral of stations i0..i1 (points of ``line``) between offsets t0, t1
    (left of the direction of travel positive)."""
    d = line[i1] - line[i0]
    nrm = np.array([-d[1], d[0]]) / np.hypot(*d)
    ring = [line[i0] + t0 * nrm, line[i1] + t0 * nrm, line[i1] + t1 * nrm,
            line[i0] + t1 * nrm]
    return shapely.MultiPolygon([shapely.Polygon(ring)])


def write_network(db, *, roads: int = 50, road_km: float = 10.0, surveys: int = 3,
                  section_m: float = 10.0, seed: int = 0, first_date: str = "2024-05-01",
                  area_km: float = 60.0) -> dict:
    """Write the network into ``db`` (GeoPackage path or postgresql:// URL); returns the
    truth: per (road, lane, section start) the rut depth's and MRI's start and rate."""
    rng = np.random.default_rng(seed)
    crs = CRS.from_epsg(28992).to_wkt()
    day0 = Date.fromisoformat(first_date)
    truth = {}
    sid = 0
    for r in range(roads):
        road = f"Road {r + 1:03d}"
        origin = np.array([120000.0, 487000.0]) + rng.uniform(-500, 500, 2) * area_km
        line = road_line(rng, road_km * 1000, origin=origin, step_m=section_m)
        n = len(line) - 1
        start = {lane: (rng.gamma(2.0, 3.0, n), rng.gamma(2.0, 0.8, n)) for lane in (1, 2)}
        rate = {lane: (rng.uniform(0, 3, n), rng.uniform(0, 0.15, n)) for lane in (1, 2)}
        for lane in (1, 2):
            for i in range(n):
                truth[(road, lane, i * section_m)] = {
                    "rut_max_mm": (start[lane][0][i], rate[lane][0][i]),
                    "mri_m_per_km": (start[lane][1][i] + 0.8, rate[lane][1][i])}
        with open_store(db, write=True, crs_wkt=crs) as store:
            road_surveys, road_sections, road_geoms = [], [], []
            for k in range(surveys):
                day = (day0 + timedelta(days=round(365.25 * k))).isoformat()
                years = (Date.fromisoformat(day) - day0).days / 365.25
                sid = store.next_survey_id()
                row = {"survey_id": sid, "road": road, "date": day, "folder": "",
                       "software": "roadmetry simulate network", "crs": "EPSG:28992",
                       "points": 0, "passes": 1, "station_offset_m": 0.0}
                sections, geoms = [], []
                for lane, (t0, t1) in ((1, (-LANE_M, 0.0)), (2, (0.0, LANE_M))):
                    for i in range(n):
                        rut0, rut_rate = truth[(road, lane, i * section_m)]["rut_max_mm"]
                        mri0, mri_rate = truth[(road, lane, i * section_m)]["mri_m_per_km"]
                        rut = rut0 + rut_rate * years
                        m = mci(0.0, rut).mci
                        sections.append({
                            "survey_id": sid, "road": road, "date": day, "lane": lane,
                            "section_m": section_m, "t_right_m": t0, "t_left_m": t1,
                            "s_start_m": i * section_m, "s_end_m": (i + 1) * section_m,
                            "s_common_start_m": i * section_m, "rut_max_mm": rut,
                            "mri_m_per_km": mri0 + mri_rate * years,
                            "iri_right_m_per_km": mri0 + mri_rate * years,
                            "iri_left_m_per_km": mri0 + mri_rate * years, "mci": m,
                            "distress_level_pct": 0.0, "deformation_area_pct": 0.0,
                            "cross_slope_pct": 2.5, "passes": 1, "flags": "",
                            "condition": condition(m)})
                        geoms.append(_outline(line, i, i + 1, t0, t1))
                store.insert_survey(dict(row, crs_wkt=crs), sections, geoms, [])
                road_surveys.append(row)
                road_sections += sections
                road_geoms += geoms
            trend_rows, trend_geoms = section_trends(road_surveys, road_sections, road_geoms)
            store.replace_trends(road, trend_rows, trend_geoms)
    return truth
