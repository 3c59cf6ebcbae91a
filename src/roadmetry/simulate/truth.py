# SPDX-License-Identifier: BSD-3-Clause
"""Ground truth computed from the noise-free surface, by the index library's methods.

* rut depth per lane and metre (taut wire, straightedge, 5-point bar, the Japanese
  MLIT depth) and cross slope, from the transverse profile at each metre's middle
  sampled every centimetre;
* IRI per wheel path (1/4 and 3/4 of each lane) per segment, from the longitudinal
  profile sampled every 0.25 m, and MRI per lane;
* depressions: outline polygon (road frame), area, maximum depth and volume.
"""

from __future__ import annotations

import numpy as np
import shapely

from roadmetry.measures.iri import iri
from roadmetry.measures.rutting import cross_slope_pct, five_point_rut, straightedge_rut, wire_rut


def rut_truth(surface, *, length_m: float, ds_m: float = 1.0, dt_m: float = 0.01,
              straightedge_m: float = 1.8) -> dict[str, np.ndarray]:
    """Columns ``s_m, lane, wire_low_mm, wire_high_mm, wire_mm, straightedge_mm,
    r48_mm, mlit_mm, cross_slope_pct``, one row per lane and metre (``mlit_mm`` is the
    deeper wheel path under the wire, ``r48_mm`` the deeper of the 5-point bar's)."""
    rows = []
    for s in np.arange(0.5 * ds_m, length_m, ds_m):
        for k, (t0, t1) in enumerate(surface.lanes):
            t = np.linspace(t0, t1, int(round((t1 - t0) / dt_m)) + 1)
            z = surface.height(np.full_like(t, s), t)
            w = wire_rut(t, z, (t0, t1))
            se = straightedge_rut(t, z, (t0, t1), length_m=straightedge_m)
            five = five_point_rut(t, z, (t0, t1))
            rows.append((s, k, w.low.depth_mm, w.high.depth_mm, w.depth_mm, se.depth_mm,
                         five.depth_mm, w.depth_mm, cross_slope_pct(t, z, (t0, t1))))
    names = ("s_m", "lane", "wire_low_mm", "wire_high_mm", "wire_mm", "straightedge_mm",
             "r48_mm", "mlit_mm", "cross_slope_pct")
    table = np.array(rows)
    return {n: table[:, i] for i, n in enumerate(names)}


def wheel_paths(lanes, fractions=(0.25, 0.75)) -> list[tuple[int, float]]:
    """(lane, offset) of the wheel paths at the given fractions of each lane's width."""
    return [(k, t0 + f * (t1 - t0)) for k, (t0, t1) in enumerate(lanes) for f in fractions]


def iri_truth(surface, *, length_m: float, segment_m: float = 100.0, dx_m: float = 0.25,
              fractions=(0.25, 0.75)) -> dict:
    """IRI per wheel path and segment, and MRI per lane (the mean of its two paths)."""
    s = np.arange(0.0, length_m + 1e-9, dx_m)
    paths = {}
    for k, t in wheel_paths(surface.lanes, fractions):
        seg = iri(surface.height(s, np.full_like(s, t)), dx_m, segment_m=segment_m)
        paths[(k, round(t, 4))] = seg
    mri = {}
    for k in range(len(surface.lanes)):
        mine = [v.iri_m_per_km for (lane, _), v in paths.items() if lane == k]
        mri[k] = np.mean(mine, axis=0)
    return {"paths": paths, "mri": mri}


def depression_truth(surface, *, cell_m: float = 0.01) -> list[dict]:
    """Outline (shapely Polygon in s, t), area (m2), max depth (mm), volume (m3) of each."""
    out = []
    for dep in surface.depressions:
        angle = np.linspace(0, 2 * np.pi, 361)[:-1]
        r = dep.outline(angle)
        poly = shapely.Polygon(np.column_stack([dep.station_m + r * np.cos(angle),
                                                dep.offset_m + r * np.sin(angle)]))
        reach = r.max() + cell_m
        s = np.arange(dep.station_m - reach, dep.station_m + reach, cell_m) + cell_m / 2
        t = np.arange(dep.offset_m - reach, dep.offset_m + reach, cell_m) + cell_m / 2
        ss, tt = np.meshgrid(s, t, indexing="ij")
        depth = -dep.height(ss, tt)
        out.append({"polygon": poly, "area_m2": float(poly.area),
                    "max_depth_mm": float(dep.depth_mm),
                    "volume_m3": float(depth.sum() * cell_m ** 2)})
    return out


def crack_truth(surface, *, section_m: float = 100.0, cell_m: float = 0.5,
                length_m: float) -> list[dict]:
    """Per lane and section: crack length (m) and the share (%) of ``cell_m`` cells that a
    crack crosses (the cells sampled every 5 cm along each crack)."""
    out = []
    for k, (t0, t1) in enumerate(surface.lanes):
        for a in np.arange(0.0, length_m, section_m):
            b = min(a + section_m, length_m)
            cells, total = set(), 0.0
            for c in surface.cracks:
                p = np.asarray(c.points, dtype=float)
                for (s0, u0), (s1, u1) in zip(p[:-1], p[1:]):
                    n = max(2, int(np.hypot(s1 - s0, u1 - u0) / 0.05) + 1)
                    ss, tt = np.linspace(s0, s1, n), np.linspace(u0, u1, n)
                    inside = (ss >= a) & (ss < b) & (tt >= t0) & (tt < t1)
                    if inside.any():
                        total += np.hypot(s1 - s0, u1 - u0) * inside.mean()
                        cells.update(zip((ss[inside] // cell_m).astype(int),
                                         (tt[inside] // cell_m).astype(int)))
            n_cells = ((b - a) / cell_m) * ((t1 - t0) / cell_m)
            out.append({"lane": k, "start_m": float(a), "end_m": float(b),
                        "crack_length_m": float(total),
                        "cracked_cells_pct": float(100.0 * len(cells) / n_cells)})
    return out
