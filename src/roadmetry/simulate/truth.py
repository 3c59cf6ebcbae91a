# SPDX-License-Identifier: BSD-3-Clause
"""Ground truth computed from the noise-free surface, independently of the methods the
truth checks (none of :mod:`roadmetry.measures` is used here, so an error in a method is
not in its truth too):

* rut depth per lane and metre (taut wire, straightedge, 5-point bar, the Japanese
  MLIT depth) and cross slope, from the transverse profile at each metre's middle
  sampled every centimetre, each by the plain brute force of its definition
  (:func:`wire_gaps`, :func:`straightedge_gaps`; the 5-point bar reads the surface at
  its sensors; the cross slope is the least-squares slope in closed form);
* IRI per wheel path (1/4 and 3/4 of each lane) per segment, from the longitudinal
  profile sampled every 0.25 m, by the quarter car's equations of motion integrated as a
  linear time-invariant system (:func:`quarter_car_iri`: scipy.signal.lsim with the
  profile linear between samples), and MRI per lane;
* depressions: outline polygon (road frame), area, maximum depth and volume.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
import shapely
from scipy import signal

#: The Golden Car (Sayers, World Bank Technical Paper 46; ASTM E1926): k1, k2, c per unit
#: sprung mass (s^-2, s^-2, s^-1), mu the unsprung / sprung mass, at 80 km/h.
GOLDEN_K1, GOLDEN_K2, GOLDEN_C, GOLDEN_MU, GOLDEN_SPEED_KMH = 653.0, 63.3, 6.0, 0.15, 80.0


@numba.njit(cache=True)
def wire_gaps(t, z):
    """Gap under the taut wire at every sample (m): the wire at t_k is the highest chord
    between a sample at or left of k and one at or right of it (brute force, O(n^3))."""
    n = t.shape[0]
    gap = np.zeros(n)
    for k in range(n):
        top = z[k]
        for i in range(k + 1):
            for j in range(k, n):
                if t[j] > t[i]:
                    h = z[i] + (z[j] - z[i]) * (t[k] - t[i]) / (t[j] - t[i])
                    if h > top:
                        top = h
        gap[k] = top - z[k]
    return gap


@numba.njit(cache=True)
def straightedge_gaps(t, z, length_m, middle):
    """Deepest straightedge gap (m) with its deepest sample right of (index 0) and left of
    (index 1) ``middle``. At each start sample the straightedge spans [t_a, t_a + L] and
    rests on the profile: on the line through two samples under it, one left of its middle
    and one at or right of it, with no sample under it above the line (brute force: of the
    pairs whose line is highest over the middle, the one that passes that check); its gap
    is its height above the samples under it; the window's deepest sample counts for its
    side."""
    n = t.shape[0]
    best = np.zeros(2)
    if t[n - 1] - t[0] <= length_m + 1e-9:
        length_m = t[n - 1] - t[0]
    for a in range(n):
        if t[a] > t[n - 1] - length_m + 1e-9:
            break
        b = a
        while b + 1 < n and t[b + 1] <= t[a] + length_m + 1e-9:
            b += 1
        c = t[a] + 0.5 * length_m
        top = -1e300
        for i in range(a, b + 1):
            for j in range(i + 1, b + 1):
                if t[i] < c <= t[j]:
                    top = max(top, z[i] + (z[j] - z[i]) * (c - t[i]) / (t[j] - t[i]))
        found = False
        for i in range(a, b + 1):
            for j in range(i + 1, b + 1):
                if not (t[i] < c <= t[j]):
                    continue
                g = (z[j] - z[i]) / (t[j] - t[i])
                if z[i] + g * (c - t[i]) < top - 1e-12:
                    continue
                worst, deepest, at = -1e300, -1.0, 0
                for k in range(a, b + 1):
                    gap = z[i] + g * (t[k] - t[i]) - z[k]
                    worst = max(worst, -gap)
                    if gap > deepest:
                        deepest, at = gap, k
                if worst <= 1e-12:
                    side = 0 if t[at] <= middle else 1
                    best[side] = max(best[side], deepest)
                    found = True
                    break
            if found:
                break
    return best


def rut_truth(surface, *, length_m: float, ds_m: float = 1.0, dt_m: float = 0.01,
              straightedge_m: float = 1.8) -> dict[str, np.ndarray]:
    """Columns ``s_m, lane, wire_low_mm, wire_high_mm, wire_mm, straightedge_mm,
    r48_mm, mlit_mm, cross_slope_pct``, one row per lane and metre (``mlit_mm`` is the
    deeper wheel path under the wire, ``r48_mm`` the deeper of the 5-point bar's: B below
    the line A-C and D below C-E, the sensors at the lane's edges, quarter points and
    middle)."""
    rows = []
    for s in np.arange(0.5 * ds_m, length_m, ds_m):
        for k, (t0, t1) in enumerate(surface.lanes):
            t = np.linspace(t0, t1, int(round((t1 - t0) / dt_m)) + 1)
            z = surface.height(np.full_like(t, s), t)
            middle = 0.5 * (t0 + t1)
            gap = wire_gaps(t, z)
            low, high = gap[t <= middle].max(), gap[t >= middle].max()
            se = straightedge_gaps(t, z, straightedge_m, middle)
            sensors = t0 + (t1 - t0) * np.array([0.0, 0.25, 0.5, 0.75, 1.0])
            h = surface.height(np.full(5, s), sensors)
            bars = (0.5 * (h[0] + h[2]) - h[1], 0.5 * (h[2] + h[4]) - h[3])
            dt, dz = t - t.mean(), z - z.mean()
            slope = 100.0 * float(np.sum(dt * dz) / np.sum(dt * dt))
            rows.append((s, k, 1000 * low, 1000 * high, 1000 * max(low, high),
                         1000 * se.max(), 1000 * max(bars), 1000 * max(low, high), slope))
    names = ("s_m", "lane", "wire_low_mm", "wire_high_mm", "wire_mm", "straightedge_mm",
             "r48_mm", "mlit_mm", "cross_slope_pct")
    table = np.array(rows)
    return {n: table[:, i] for i, n in enumerate(names)}


class SegmentIri(NamedTuple):
    """IRI (m/km) of segments [start_m, end_m) with their profile length ``valid_m``."""

    start_m: np.ndarray
    end_m: np.ndarray
    valid_m: np.ndarray
    iri_m_per_km: np.ndarray


def quarter_car_iri(heights, dx_m: float, *, segment_m: float = 100.0) -> SegmentIri:
    """IRI (m/km) per segment of a profile sampled every ``dx_m`` from 0, by the Golden
    Car's equations of motion (sprung mass zs, unsprung zu, per unit sprung mass:
    zs'' = k2 (zu - zs) + c (zu' - zs'), mu zu'' = k1 (y - zu) - k2 (zu - zs) - c (zu' -
    zs')) driven at 80 km/h by the profile y, linear between samples, after the 250 mm
    moving average; started at rest relative to the profile's slope over its first 11 m;
    the IRI is the mean of |zs' - zu'| / v at the samples whose interval's middle lies in
    the segment."""
    raw = np.asarray(heights, dtype=float)
    k = max(1, int(round(0.25 / dx_m)))
    # the moving average over the base: the mean of k samples
    h = np.convolve(raw, np.ones(k) / k, mode="valid") if k > 1 else raw
    v = GOLDEN_SPEED_KMH / 3.6
    k1, k2, c, mu = GOLDEN_K1, GOLDEN_K2, GOLDEN_C, GOLDEN_MU
    a = np.array([[0.0, 1.0, 0.0, 0.0],
                  [-k2, -c, k2, c],
                  [0.0, 0.0, 0.0, 1.0],
                  [k2 / mu, c / mu, -(k1 + k2) / mu, -c / mu]])
    b = np.array([[0.0], [0.0], [0.0], [k1 / mu]])
    out = np.array([[0.0, 1.0, 0.0, -1.0]])
    time = np.arange(len(h)) * dx_m / v
    i11 = min(len(raw) - 1, int(round(11.0 / dx_m)))
    g = (raw[i11] - raw[0]) / (i11 * dx_m)  # of the profile itself, as the standard has it
    x0 = np.array([h[0], g * v, h[0], g * v])
    _, rel, _ = signal.lsim((a, b, out, np.zeros((1, 1))), h, time, X0=x0, interp=True)
    rs = np.abs(rel[1:]) / v  # after each interval
    middle = (np.arange(len(h) - 1) + 0.5 * k) * dx_m  # interval i: samples i .. i + k
    seg = np.floor(middle / segment_m + 1e-12).astype(int)
    n_seg = int(seg.max()) + 1 if len(seg) else 0
    total = np.bincount(seg, rs, minlength=n_seg)
    count = np.bincount(seg, minlength=n_seg)
    start = np.arange(n_seg) * segment_m
    end = np.minimum(start + segment_m, (len(raw) - 1) * dx_m)
    return SegmentIri(start, end, count * dx_m, 1000.0 * total / np.maximum(count, 1))


def wheel_paths(lanes, fractions=(0.25, 0.75)) -> list[tuple[int, float]]:
    """(lane, offset) of the wheel paths at the given fractions of each lane's width."""
    return [(k, t0 + f * (t1 - t0)) for k, (t0, t1) in enumerate(lanes) for f in fractions]


#: The truth's IRI samples the wheel-path line this often (m): the standard's 250 mm
#: moving average then spans 10 samples, and the IRI is that of the continuous profile to
#: 0.1 % on the simulator's roads (profiles down to 10 cm waves). Point samples 0.25 m apart
#: (the moving average one sample) alias the short waves: their IRI per 100 m differed by
#: up to 3 % (`demo`, `rural-1km-uav`).
TRUTH_IRI_DX_M = 0.025


def iri_truth(surface, *, length_m: float, segment_m: float = 100.0,
              dx_m: float = TRUTH_IRI_DX_M, fractions=(0.25, 0.75)) -> dict:
    """IRI per wheel path and segment, and MRI per lane (the mean of its two paths), of the
    surface's heights along each wheel path's line every ``dx_m``."""
    s = np.arange(0.0, length_m + 1e-9, dx_m)
    paths = {}
    for k, t in wheel_paths(surface.lanes, fractions):
        paths[(k, round(t, 4))] = quarter_car_iri(surface.height(s, np.full_like(s, t)), dx_m,
                                                  segment_m=segment_m)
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
