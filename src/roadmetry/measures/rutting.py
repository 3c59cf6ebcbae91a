# SPDX-License-Identifier: BSD-3-Clause
"""Rut depth and cross slope from a transverse profile (heights z at offsets t).

Every method works between the lane's limits [t0, t1] only, never "from the highest
point" of the whole profile, so a curb or a verge beside the lane changes nothing.
The lane is split at its middle into two wheel paths: ``low`` (t0 .. middle) and
``high`` (middle .. t1); with t positive to the left these are the right and left
wheel paths of a lane driven in the direction of rising station. NaN heights are
ignored. Depths are in mm, widths in m, areas in mm x m (= 1000 mm2 per m).

Methods:

* **Taut wire** (the upper convex envelope of the profile, as in AASHTO R 87,
  formerly PP 69): the wire stretched across the lane rests on the high points;
  per wheel path the rut depth is the largest gap under it, the rut width the
  wire's free span over that gap (between the nearest points either side where
  the profile touches the wire), the rut area
  the gap's integral over that span, and the heave (shoving) the largest height of
  the profile above the straight line joining the lane's two edges.
* **Straightedge** of length L (1.8 m, as the LTPP indices of FHWA-RD-01-024 use;
  or one lane width): at every position along the lane the straightedge rests on
  the profile (on the two points of the profile's upper envelope under it that
  straddle its middle); the rut depth of a wheel path is the largest gap found
  with its deepest point in that wheel path.
* **Sensor-bar rut depths** (5-point, as in AASHTO R 48, and 3-point), to compare
  with legacy rut-bar data: only the heights at the bar's sensor offsets are used
  (interpolated at each sensor; a sensor with no valid sample within 5 cm is an
  error). 5-point, sensors A..E: the rut of
  the low wheel path is the depth of B below the line A-C, of the high wheel path
  the depth of D below C-E. 3-point, sensors A, B, C: the depth of the middle sensor
  below the line through the outer two, per bar. Default offsets: the lane's limits,
  its quarter points (the wheel paths) and its middle; give the offsets of your bar.
* **Japanese survey-vehicle rut depth** (the rut depth D of the MCI): per the
  Japan Road Association's test handbook (Hosou Chousa Shiken-hou Binran, S030), the
  depth of each wheel path is measured below the line joining the profile's crests
  on either side of it within the lane, and the lane's rut depth is the larger of
  the two. Between the lane's limits this is the taut wire above, reported as the
  maximum of both wheel paths (``mlit_rut``).
* **Cross slope**: least squares over the lane, and lane edge to lane edge (the
  mean heights within 10 cm of each limit), in % (dz/dt x 100, rising to the left
  positive).
* **Cross-slope cancellation** (the car-roof LiDAR study): subtract the line
  through the heights at the lane's two markings, so the markings read 0 mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from roadmetry.checks import positive
from roadmetry.errors import ConfigError, InputError

#: Default straightedge length, m (FHWA-RD-01-024, LTPP rut indices).
STRAIGHTEDGE_M = 1.8
#: Half-width of the band at each lane limit averaged for the edge-to-edge slope, m.
EDGE_BAND_M = 0.10
#: A profile point this close under the wire touches it (rounding only), m.
_TOUCH_M = 1e-9


@dataclass(frozen=True)
class WheelPathRut:
    """One wheel path's rut: depth (mm) at offset ``at_m``, width (m), area (mm x m), heave."""

    depth_mm: float
    at_m: float
    width_m: float
    area_mm_m: float
    heave_mm: float


@dataclass(frozen=True)
class LaneRut:
    """Both wheel paths of a lane and the lane's rut depth (the deeper of the two)."""

    low: WheelPathRut
    high: WheelPathRut

    @property
    def depth_mm(self) -> float:
        return float(np.nanmax([self.low.depth_mm, self.high.depth_mm]))


def lane_points(t, z, lane):
    """The valid (t, z) samples between the lane limits, sorted by offset."""
    t0, t1 = float(min(lane)), float(max(lane))
    t = np.asarray(t, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    if t.shape != z.shape:
        raise InputError(f"offsets and heights differ in length ({t.size}, {z.size})")
    keep = (t >= t0 - 1e-9) & (t <= t1 + 1e-9) & np.isfinite(t) & np.isfinite(z)
    order = np.argsort(t[keep], kind="stable")
    tt, zz = t[keep][order], z[keep][order]
    if len(tt) < 3:
        raise InputError(f"the lane {t0:g} .. {t1:g} m holds {len(tt)} valid heights; a rut "
                         "needs 3 or more")
    return tt, zz, t0, t1


def upper_envelope(t, z):
    """Indices of the upper convex hull of points sorted by t (the taut wire's supports)."""
    return _upper_envelope(np.ascontiguousarray(t, dtype=np.float64),
                           np.ascontiguousarray(z, dtype=np.float64))


@numba.njit(cache=True)
def _upper_envelope(t, z):
    hull = np.empty(t.shape[0], dtype=np.int64)
    m = 0
    for i in range(t.shape[0]):
        while m >= 2:
            a, b = hull[m - 2], hull[m - 1]
            # drop b when it lies on or below the line from a to i
            if (z[b] - z[a]) * (t[i] - t[a]) <= (z[i] - z[a]) * (t[b] - t[a]):
                m -= 1
            else:
                break
        hull[m] = i
        m += 1
    return hull[:m]


def wire_rut(t, z, lane) -> LaneRut:
    """Taut-wire rut depth, width, area and heave of both wheel paths of a lane.

    >>> t = np.linspace(0.0, 3.5, 71)
    >>> z = np.where(abs(t - 0.9) < 0.4, -0.012 * (1 - ((t - 0.9) / 0.4) ** 2), 0.0)
    >>> r = wire_rut(t, z, (0.0, 3.5))
    >>> round(r.low.depth_mm, 3), round(r.low.width_m, 3), r.high.depth_mm
    (12.0, 0.8, 0.0)
    """
    tt, zz, t0, t1 = lane_points(t, z, lane)
    hull = upper_envelope(tt, zz)
    wire = np.interp(tt, tt[hull], zz[hull])
    gap = wire - zz
    # heave: height above the straight line joining the lane's edges
    edge = zz[0] + (zz[-1] - zz[0]) * (tt - tt[0]) / (tt[-1] - tt[0])
    above = zz - edge
    middle = 0.5 * (t0 + t1)
    out = []
    for sel in (tt <= middle, tt >= middle):
        if not sel.any():
            out.append(WheelPathRut(np.nan, np.nan, np.nan, np.nan, np.nan))
            continue
        idx = np.flatnonzero(sel)
        k = idx[np.argmax(gap[idx])]
        depth = gap[k]
        # the wire's free span over the deepest point: out to where the profile touches it
        touch = gap <= _TOUCH_M
        left = k
        while left > 0 and not touch[left]:
            left -= 1
        right = k
        while right < len(tt) - 1 and not touch[right]:
            right += 1
        if depth <= _TOUCH_M:
            width = area = 0.0
        else:
            span = slice(left, right + 1)
            width = tt[right] - tt[left]
            area = float(np.trapezoid(gap[span], tt[span]))
        out.append(WheelPathRut(1000 * float(depth), float(tt[k]), float(width),
                                1000 * area, 1000 * float(max(above[idx].max(), 0.0))))
    return LaneRut(out[0], out[1])


def straightedge_rut(t, z, lane, *, length_m: float = STRAIGHTEDGE_M) -> LaneRut:
    """Straightedge rut depth of both wheel paths (width: the straightedge's span there).

    A lane narrower than the straightedge is spanned whole. Area and heave are not
    defined for the straightedge and are NaN.
    """
    tt, zz, t0, t1 = lane_points(t, z, lane)
    if tt[-1] - tt[0] <= length_m + 1e-9:
        starts = [tt[0]]
        length_m = tt[-1] - tt[0]
    else:
        starts = tt[tt <= tt[-1] - length_m + 1e-9]
    middle = 0.5 * (t0 + t1)
    best = _straightedge(tt, zz, np.asarray(starts, dtype=np.float64), float(length_m), middle)
    paths = []
    for depth, at in ((best[0], best[1]), (best[2], best[3])):
        paths.append(WheelPathRut(1000 * depth, at, length_m if depth > 0 else 0.0, np.nan,
                                  np.nan))
    return LaneRut(paths[0], paths[1])


@numba.njit(cache=True)
def _straightedge(tt, zz, starts, length_m, middle):
    # deepest gap (and where) with its deepest point in the low and in the high half
    best = np.array([0.0, np.nan, 0.0, np.nan])
    n = tt.shape[0]
    lo = 0
    for a in starts:
        while lo < n and tt[lo] < a - 1e-9:
            lo += 1
        hi = lo
        while hi < n and tt[hi] <= a + length_m + 1e-9:
            hi += 1
        if hi - lo < 2:
            continue
        wt = tt[lo:hi]
        wz = zz[lo:hi]
        hull = _upper_envelope(wt, wz)
        centre = a + 0.5 * length_m
        j = 1
        while j < hull.shape[0] - 1 and wt[hull[j]] < centre:
            j += 1
        p, q = hull[j - 1], hull[j]  # the supports straddling the middle
        k_best = 0
        g_best = -1.0
        for k in range(wt.shape[0]):
            g = wz[p] + (wz[q] - wz[p]) * (wt[k] - wt[p]) / (wt[q] - wt[p]) - wz[k]
            if g > g_best:
                g_best = g
                k_best = k
        slot = 0 if wt[k_best] <= middle else 2
        if g_best > best[slot]:
            best[slot] = g_best
            best[slot + 1] = wt[k_best]
    return best


def cross_slope_pct(t, z, lane, *, method: str = "fit") -> float:
    """Cross slope of a lane in % (dz/dt x 100; positive rising to the left).

    ``method="fit"``: least squares line over the lane; ``"edges"``: the mean heights
    within 10 cm of each lane limit, edge to edge.

    >>> t = np.linspace(-1.75, 1.75, 71)
    >>> round(cross_slope_pct(t, 0.02 * t, (-1.75, 1.75)), 6)
    2.0
    """
    tt, zz, t0, t1 = lane_points(t, z, lane)
    if method == "fit":
        return float(100.0 * np.polyfit(tt, zz, 1)[0])
    if method == "edges":
        a = tt <= t0 + EDGE_BAND_M
        b = tt >= t1 - EDGE_BAND_M
        if not a.any() or not b.any():
            raise InputError("no valid heights within 10 cm of a lane limit; use method='fit'")
        return float(100.0 * (zz[b].mean() - zz[a].mean()) / (tt[b].mean() - tt[a].mean()))
    raise InputError(f"cross slope method {method!r}: use 'fit' or 'edges'")


def cancel_cross_slope(t, z, markings, *, half_width_m: float = 0.075):
    """Heights less the line through the heights at two markings (car-roof study).

    A marking is the centroid of the valid samples within ``half_width_m`` (half a
    0.15 m marking) of its offset; afterwards both markings read 0 on average.

    >>> t = np.linspace(0, 3.5, 8)
    >>> np.round(cancel_cross_slope(t, 0.03 + 0.02 * t, (0.0, 3.5)), 12).tolist()[:3]
    [0.0, 0.0, 0.0]
    """
    t = np.asarray(t, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    points = []
    for m in markings:
        near = (np.abs(t - m) <= half_width_m + 1e-9) & np.isfinite(z)
        if not near.any():
            raise InputError(f"no valid height within {half_width_m} m of the marking at "
                             f"{m:g} m")
        points.append((t[near].mean(), z[near].mean()))  # the marking's centroid
    (m0, h0), (m1, h1) = points
    return z - (h0 + (h1 - h0) * (t - m0) / (m1 - m0))


#: Sensor positions of a 5-point bar as fractions of the lane width (edges, wheel
#: paths at the quarter points, middle).
FIVE_POINT = (0.0, 0.25, 0.5, 0.75, 1.0)
#: A sensor reads the nearest valid sample within this distance, m.
SENSOR_REACH_M = 0.05


def _sensor_readings(tt, zz, offsets):
    """(offset, height) each sensor reads: the profile interpolated at the sensor where
    valid samples lie within the reach on both sides, else the nearest sample's."""
    at = np.empty(len(offsets))
    h = np.empty(len(offsets))
    for i, o in enumerate(offsets):
        k = int(np.argmin(np.abs(tt - o)))
        if abs(tt[k] - o) > SENSOR_REACH_M + 1e-9:
            raise InputError(f"no valid height within {SENSOR_REACH_M * 100:g} cm of the "
                             f"sensor at {o:g} m; give offsets where the profile has data")
        j = int(np.searchsorted(tt, o))
        if 0 < j < len(tt) and tt[j] - tt[j - 1] <= 2 * SENSOR_REACH_M + 1e-9:
            at[i], h[i] = o, np.interp(o, tt[j - 1:j + 1], zz[j - 1:j + 1])
        else:
            at[i], h[i] = tt[k], zz[k]
    return at, h


def _sag_mm(ta, za, tb, zb, tc, zc):
    """Depth (mm) of the middle sensor b below the line from a to c (negative: above)."""
    return float(1000.0 * (za + (zc - za) * (tb - ta) / (tc - ta) - zb))


def five_point_rut(t, z, lane, *, offsets_m=None) -> LaneRut:
    """5-point (rut bar, AASHTO R 48 style) rut depth of both wheel paths.

    ``offsets_m``: the five sensor offsets in m (default: lane edges, quarter points
    and middle). Width and area are not defined for a 5-point bar (NaN); a negative
    depth means the wheel path stands above its reference line.

    >>> t = np.linspace(0.0, 3.6, 73)
    >>> z = -0.01 * np.clip(1 - ((t - 0.9) / 0.5) ** 2, 0, None)   # 10 mm rut at 0.9 m
    >>> r = five_point_rut(t, z, (0.0, 3.6))
    >>> round(r.low.depth_mm, 3), round(r.high.depth_mm, 3)
    (10.0, 0.0)
    """
    tt, zz, t0, t1 = lane_points(t, z, lane)
    offsets = (np.asarray(offsets_m, dtype=np.float64) if offsets_m is not None
               else t0 + (t1 - t0) * np.asarray(FIVE_POINT))
    if offsets.shape != (5,) or np.any(np.diff(offsets) <= 0):
        raise InputError("a 5-point bar needs 5 increasing sensor offsets")
    o, h = _sensor_readings(tt, zz, offsets)
    low = _sag_mm(o[0], h[0], o[1], h[1], o[2], h[2])
    high = _sag_mm(o[2], h[2], o[3], h[3], o[4], h[4])
    return LaneRut(WheelPathRut(low, float(o[1]), np.nan, np.nan, np.nan),
                   WheelPathRut(high, float(o[3]), np.nan, np.nan, np.nan))


def three_point_rut(t, z, lane, *, offsets_m=None) -> LaneRut:
    """3-point rut depth per wheel path: each half lane read by a 3-sensor bar.

    ``offsets_m``: six offsets, three per half lane (default: each half lane's
    limits and middle). As FHWA-RD-01-024 found, a 3-point value can miss a rut
    that lies between sensors; it is here to compare with legacy data.

    >>> t = np.linspace(0.0, 3.6, 73)
    >>> z = -0.01 * np.clip(1 - ((t - 2.7) / 0.5) ** 2, 0, None)   # 10 mm rut at 2.7 m
    >>> r = three_point_rut(t, z, (0.0, 3.6))
    >>> round(r.low.depth_mm, 3), round(r.high.depth_mm, 3)
    (0.0, 10.0)
    """
    tt, zz, t0, t1 = lane_points(t, z, lane)
    mid = 0.5 * (t0 + t1)
    offsets = (np.asarray(offsets_m, dtype=np.float64) if offsets_m is not None
               else np.array([t0, 0.5 * (t0 + mid), mid, mid, 0.5 * (mid + t1), t1]))
    if offsets.shape != (6,) or np.any(np.diff(offsets[:3]) <= 0) \
            or np.any(np.diff(offsets[3:]) <= 0):
        raise InputError("a 3-point reading needs 3 increasing offsets per wheel path (6)")
    o, h = _sensor_readings(tt, zz, offsets)
    paths = [WheelPathRut(_sag_mm(o[i], h[i], o[i + 1], h[i + 1], o[i + 2], h[i + 2]),
                          float(o[i + 1]), np.nan, np.nan, np.nan) for i in (0, 3)]
    return LaneRut(paths[0], paths[1])


def mlit_rut(t, z, lane) -> float:
    """Japanese survey-vehicle rut depth D of a lane, mm (the rut depth of the MCI).

    The larger of the two wheel paths' depths below the lines joining the crests
    either side of them, between the lane's limits (see the module docstring).
    """
    return wire_rut(t, z, lane).depth_mm


#: The columns of :func:`rut_table`: per station and lane, both wheel paths' depth, width,
#: area and heave, the lane's depth and its cross slope.
RUT_TABLE_COLUMNS = ("s_m", "lane_t0_m", "lane_t1_m", "rut_low_mm", "rut_high_mm", "rut_mm",
                     "width_low_m", "width_high_m", "area_low_mm_m", "area_high_mm_m",
                     "heave_low_mm", "heave_high_mm", "cross_slope_pct")


def rut_method(method: str, *, straightedge_m: float = STRAIGHTEDGE_M):
    """The rut depth function ``f(t, z, lane) -> LaneRut`` of ``method``: ``wire`` (taut
    wire, AASHTO R 87), ``straightedge`` (``straightedge_m`` long), ``r48`` (5-point
    bar), ``3point`` or ``mlit`` (the deeper wheel path of the wire)."""
    methods = {"wire": wire_rut, "mlit": wire_rut, "r48": five_point_rut,
               "3point": three_point_rut,
               "straightedge": lambda t, z, lane: straightedge_rut(t, z, lane,
                                                                   length_m=straightedge_m)}
    if method not in methods:
        raise ConfigError(f"--method {method!r}: use wire, straightedge, r48, 3point or mlit")
    if method == "straightedge":
        positive("--straightedge", straightedge_m, "the straightedge's length in metres > 0 "
                 "(1.2 m or 1.8 m are usual)")
    return methods[method]


def rut_table(stations, t, z, lanes, *, method: str = "wire",
              straightedge_m: float = STRAIGHTEDGE_M) -> np.ndarray:
    """Rut depth and cross slope of every transverse profile (the points of one station
    each) in every lane ``(t0, t1)``: one row of :data:`RUT_TABLE_COLUMNS` per station and
    lane with 3 or more valid heights (none: an empty (0, 13) array)."""
    f = rut_method(method, straightedge_m=straightedge_m)
    rows = []
    for s in np.unique(stations):
        sel = stations == s
        for t0, t1 in lanes:
            try:
                r = f(t[sel], z[sel], (t0, t1))
                slope = cross_slope_pct(t[sel], z[sel], (t0, t1))
            except InputError:
                continue  # too few heights in this lane at this station
            rows.append([s, t0, t1, r.low.depth_mm, r.high.depth_mm, r.depth_mm,
                         r.low.width_m, r.high.width_m, r.low.area_mm_m, r.high.area_mm_m,
                         r.low.heave_mm, r.high.heave_mm, slope])
    return np.array(rows) if rows else np.zeros((0, len(RUT_TABLE_COLUMNS)))

