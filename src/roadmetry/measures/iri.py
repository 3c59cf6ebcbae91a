# SPDX-License-Identifier: BSD-3-Clause
"""International Roughness Index (ASTM E1926; Sayers, World Bank Technical Paper 46).

The Golden Car quarter-car model runs at 80 km/h over the profile; the IRI is the
mean absolute rectified slope of its suspension (sprung minus unsprung velocity
over forward speed), in m/km. The method, as the standard and the paper's
reference program give it:

* the state-transition matrix ST = expm(A dt) and PR = A^-1 (ST - I) B of the
  continuous model, exact for any sample interval dx (dt = dx / v), with the
  profile slope as input, constant over each interval;
* the 250 mm moving average: the slope input at sample i is taken over the base
  k = max(1, round(0.25 / dx)) samples, (h[i+k] - h[i]) / (k dx), the same as
  the slope of the profile smoothed by a 250 mm moving average (nothing is
  smoothed at dx >= 0.25 m);
* initialisation from the profile slope over the first 11 m (0.5 s at 80 km/h):
  both masses at that slope, at rest relative to each other;
* the filter runs continuously along the profile; a segment's IRI is the mean of
  the rectified slope over the segment.

Missing data (NaN) are never bridged: the filter stops before a gap and starts
again, with a new 11 m initialisation, after it. Each segment reports its valid
length. The computation streams: :class:`IriMeter` takes a profile in chunks
and gives the same numbers as one pass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy.linalg import expm

from roadmetry.errors import ConfigError, InputError

#: 1 m/km in inches per mile.
IN_PER_MI_PER_M_PER_KM = 63.36


@dataclass(frozen=True)
class QuarterCar:
    """Quarter-car parameters per unit sprung mass (s^-2, s^-1) and the simulation speed."""

    k1: float = 653.0  # tyre spring
    k2: float = 63.3  # suspension spring
    c: float = 6.0  # suspension damper
    mu: float = 0.15  # unsprung / sprung mass
    speed_kmh: float = 80.0


#: The Golden Car of the IRI (ASTM E1926, TP46).
GOLDEN_CAR = QuarterCar()
#: Base length of the moving average (ASTM E1926), m.
BASE_LENGTH_M = 0.25
#: Length over which the initial slope is taken (0.5 s at 80 km/h), m.
INIT_LENGTH_M = 11.0


def quarter_car_matrices(dx_m: float, car: QuarterCar = GOLDEN_CAR):
    """ST (4 x 4) and PR (4,) of the discrete quarter car for a sample interval ``dx_m``.

    States: sprung displacement and velocity, unsprung displacement and velocity, all
    in slope units; x[i+1] = ST x[i] + PR slope[i].

    >>> st, pr = quarter_car_matrices(0.25)
    >>> round(float(st[0, 0]), 7), round(float(pr[3]), 5)
    (0.9966071, 35.79262)
    """
    if not dx_m > 0:
        raise ConfigError(f"sample interval {dx_m} m must be positive")
    a = np.array([[0.0, 1.0, 0.0, 0.0],
                  [-car.k2, -car.c, car.k2, car.c],
                  [0.0, 0.0, 0.0, 1.0],
                  [car.k2 / car.mu, car.c / car.mu, -(car.k1 + car.k2) / car.mu,
                   -car.c / car.mu]])
    b = np.array([0.0, 0.0, 0.0, car.k1 / car.mu])
    dt = dx_m / (car.speed_kmh / 3.6)
    st = expm(a * dt)
    pr = np.linalg.solve(a, (st - np.eye(4)) @ b)
    return st, pr


def base_samples(dx_m: float) -> int:
    """Samples in the 250 mm moving-average base: max(1, round(0.25 / dx))."""
    return max(1, int(round(BASE_LENGTH_M / dx_m)))


@dataclass(frozen=True)
class IriSegments:
    """IRI per segment: ``start_m``, ``end_m``, ``valid_m`` and ``iri_m_per_km`` arrays."""

    start_m: np.ndarray
    end_m: np.ndarray
    valid_m: np.ndarray
    iri_m_per_km: np.ndarray

    @property
    def iri_in_per_mi(self) -> np.ndarray:
        return self.iri_m_per_km * IN_PER_MI_PER_M_PER_KM


class IriMeter:
    """The IRI of a profile fed in chunks (equal to one pass over the whole profile).

    Parameters
    ----------
    dx_m : float
        Sample interval of the profile.
    segment_m : float
        Reporting segment (100 m; 10 or 20 m, or 160.9344 m for 0.1 mi).
    start_m : float
        Distance of the first sample.
    origin_m : float, optional
        Where segments start counting (default: ``start_m``); segment j covers
        [origin + j L, origin + (j+1) L).
    keep_rs : bool
        Keep the rectified slope of every sample (for :func:`continuous_iri`).

    Examples
    --------
    >>> m = IriMeter(0.25, segment_m=10.0)
    >>> m.feed(np.zeros(200)); m.feed(np.zeros(201))
    >>> seg = m.finish()
    >>> seg.iri_m_per_km.tolist()[:3], seg.valid_m.tolist()[:2], len(seg.valid_m)
    ([0.0, 0.0, 0.0], [10.0, 10.0], 10)
    """

    def __init__(self, dx_m: float, *, segment_m: float = 100.0, start_m: float = 0.0,
                 origin_m: float | None = None, car: QuarterCar = GOLDEN_CAR,
                 keep_rs: bool = False):
        if not segment_m > 0:
            raise ConfigError(f"segment length {segment_m} m must be positive")
        self.dx_m = float(dx_m)
        self.segment_m = float(segment_m)
        self.start_m = float(start_m)
        self.origin_m = self.start_m if origin_m is None else float(origin_m)
        self.st, self.pr = quarter_car_matrices(self.dx_m, car)
        self.k = base_samples(self.dx_m)
        self.i11 = max(1, int(round(INIT_LENGTH_M / self.dx_m)))
        self._buf = np.empty(0)
        self._g0 = 0  # global index of _buf[0]
        self._p = 0  # where processing resumes in _buf
        self._x = np.zeros(4)
        self._in_run = False
        self._sums: dict[int, list[float]] = {}
        self._rs = [] if keep_rs else None
        self._n = 0

    def feed(self, heights) -> None:
        """Add the next samples (m); NaN marks missing data."""
        h = np.asarray(heights, dtype=np.float64).ravel()
        keep = max(0, self._p - self.k)
        self._buf = np.concatenate([self._buf[keep:], h])
        self._g0 += keep
        self._p -= keep
        self._n += len(h)
        self._run(final=False)

    def finish(self) -> IriSegments:
        """Process what is left and return the segments covering the profile."""
        self._run(final=True)
        if self._n == 0:
            raise InputError("the profile holds no samples")
        length = (self._n - 1) * self.dx_m
        first = int(np.floor((self.start_m - self.origin_m) / self.segment_m + 1e-9))
        last = int(np.ceil((self.start_m + length - self.origin_m) / self.segment_m - 1e-9))
        idx = np.arange(first, max(last, first + 1))
        total = np.array([self._sums.get(int(j), (0.0, 0))[0] for j in idx])
        count = np.array([self._sums.get(int(j), (0.0, 0))[1] for j in idx], dtype=float)
        start = np.maximum(self.origin_m + idx * self.segment_m, self.start_m)
        end = np.minimum(self.origin_m + (idx + 1) * self.segment_m, self.start_m + length)
        with np.errstate(invalid="ignore", divide="ignore"):
            iri = np.where(count > 0, 1000.0 * total / count, np.nan)
        return IriSegments(start, end, count * self.dx_m, iri)

    @property
    def rectified_slope(self) -> np.ndarray:
        """Rectified slope per sample (m/m; NaN where none), when ``keep_rs`` was set."""
        if self._rs is None:
            raise ConfigError("create the IriMeter with keep_rs=True to keep the slopes")
        out = np.full(self._n, np.nan)
        for g, values in self._rs:
            out[g:g + len(values)] = values
        return out

    def _run(self, *, final: bool) -> None:
        buf = self._buf
        n = len(buf)
        if n == 0:
            return
        lo = int(np.floor((self.start_m + self._g0 * self.dx_m - self.origin_m)
                          / self.segment_m)) - 1
        hi = int(np.floor((self.start_m + (self._g0 + n) * self.dx_m - self.origin_m)
                          / self.segment_m)) + 2
        sums = np.zeros(hi - lo)
        counts = np.zeros(hi - lo, dtype=np.int64)
        rs = np.full(n, np.nan) if self._rs is not None else np.empty(0)
        p, in_run = _iri_kernel(buf, self._p, self._x, self._in_run, final, self.dx_m, self.k,
                                self.i11, self.st, self.pr,
                                self.start_m + self._g0 * self.dx_m - self.origin_m,
                                self.segment_m, lo, sums, counts, rs)
        begin = self._p
        self._p, self._in_run = int(p), bool(in_run)
        if self._rs is not None and self._p > begin:
            self._rs.append((self._g0 + begin, rs[begin:self._p]))
        for j in np.flatnonzero(counts):
            acc = self._sums.setdefault(int(lo + j), [0.0, 0])
            acc[0] += float(sums[j])
            acc[1] += int(counts[j])


@numba.njit(cache=True, inline="always")
def _segment_of(p, offset_m, dx, k, seg_m):
    # the slope at sample p belongs to the middle of its base
    return int(np.floor((offset_m + (p + 0.5 * k) * dx) / seg_m))


@numba.njit(cache=True)
def _iri_kernel(h, p, x, in_run, final, dx, k, i11, st, pr, offset_m, seg_m, seg_lo, sums,
                counts, rs):
    # Runs the quarter car from h[p] on; x (updated in place) and in_run carry the state.
    # Stops, unless final, where more samples are needed: the base length ahead of a slope,
    # or the 11 m ahead of a run's start.
    n = h.shape[0]
    keep_rs = rs.shape[0] > 0
    x0, x1, x2, x3 = x[0], x[1], x[2], x[3]
    kdx = k * dx
    j = -1
    p_next = -1  # the first sample of the next segment: j is recomputed there
    while True:
        if not in_run:
            while p < n and not np.isfinite(h[p]):
                p += 1
            if p >= n:
                break
            q = p
            while q + 1 < n and q + 1 <= p + i11 and np.isfinite(h[q + 1]):
                q += 1
            if q < p + i11 and q + 1 >= n and not final:
                break  # the run may go on in the next chunk: wait for its first 11 m
            if q - p < k:
                p = q + 1  # a run shorter than the base gives no slope
                continue
            x0 = (h[q] - h[p]) / ((q - p) * dx)
            x1 = 0.0
            x2 = x0
            x3 = 0.0
            in_run = True
        if p + k >= n:
            if final:
                in_run = False
                p = n
            break
        if not np.isfinite(h[p + k]):
            in_run = False  # the gap: the filter stops and restarts after it
            p = p + k
            continue
        s = (h[p + k] - h[p]) / kdx
        y0 = st[0, 0] * x0 + st[0, 1] * x1 + st[0, 2] * x2 + st[0, 3] * x3 + pr[0] * s
        y1 = st[1, 0] * x0 + st[1, 1] * x1 + st[1, 2] * x2 + st[1, 3] * x3 + pr[1] * s
        y2 = st[2, 0] * x0 + st[2, 1] * x1 + st[2, 2] * x2 + st[2, 3] * x3 + pr[2] * s
        y3 = st[3, 0] * x0 + st[3, 1] * x1 + st[3, 2] * x2 + st[3, 3] * x3 + pr[3] * s
        x0, x1, x2, x3 = y0, y1, y2, y3
        r = abs(x0 - x2)
        if p >= p_next:
            j = _segment_of(p, offset_m, dx, k, seg_m) - seg_lo
            p_next = int(np.ceil(((j + seg_lo + 1) * seg_m - offset_m) / dx - 0.5 * k))
            while p_next > p + 1 and _segment_of(p_next - 1, offset_m, dx, k, seg_m) > j + seg_lo:
                p_next -= 1
            while _segment_of(p_next, offset_m, dx, k, seg_m) == j + seg_lo:
                p_next += 1
        sums[j] += r
        counts[j] += 1
        if keep_rs:
            rs[p] = r
        p += 1
    x[0], x[1], x[2], x[3] = x0, x1, x2, x3
    return p, in_run


def iri(heights, dx_m: float, *, segment_m: float = 100.0, start_m: float = 0.0,
        origin_m: float | None = None, car: QuarterCar = GOLDEN_CAR) -> IriSegments:
    """IRI per segment of a regularly sampled profile (heights in m, NaN for gaps).

    >>> x = np.arange(0, 200.01, 0.25)  # 801 samples, 800 slopes
    >>> seg = iri(np.zeros_like(x), 0.25)
    >>> seg.iri_m_per_km.tolist(), seg.valid_m.tolist()
    ([0.0, 0.0], [100.0, 100.0])
    """
    meter = IriMeter(dx_m, segment_m=segment_m, start_m=start_m, origin_m=origin_m, car=car)
    meter.feed(heights)
    return meter.finish()


def continuous_iri(heights, dx_m: float, *, window_m: float = 7.62,
                   car: QuarterCar = GOLDEN_CAR) -> np.ndarray:
    """Short continuous IRI (ProVAL's 25 ft / 7.62 m window for localized roughness), m/km.

    The mean rectified slope over a window centred on each sample; NaN where the window
    holds no valid slope.
    """
    meter = IriMeter(dx_m, segment_m=1e12, car=car, keep_rs=True)
    meter.feed(heights)
    meter.finish()
    rs = meter.rectified_slope
    w = max(1, int(round(window_m / dx_m)))
    valid = np.isfinite(rs)
    csum = np.concatenate([[0.0], np.cumsum(np.where(valid, rs, 0.0))])
    ccnt = np.concatenate([[0], np.cumsum(valid)])
    lo = np.clip(np.arange(len(rs)) - w // 2, 0, len(rs))
    hi = np.clip(lo + w, 0, len(rs))
    cnt = ccnt[hi] - ccnt[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, 1000.0 * (csum[hi] - csum[lo]) / cnt, np.nan)


@dataclass(frozen=True)
class TrackIri:
    """IRI of both wheel paths per segment, their mean (MRI) and the half-car (HRI)."""

    left: IriSegments
    right: IriSegments
    mri_m_per_km: np.ndarray
    hri_m_per_km: np.ndarray


def track_iri(left, right, dx_m: float, **kwargs) -> TrackIri:
    """IRI of two wheel-path profiles, MRI = mean of the two, HRI = IRI of their average."""
    left = np.asarray(left, dtype=np.float64)
    right = np.asarray(right, dtype=np.float64)
    if left.shape != right.shape:
        raise InputError(f"left and right profiles differ in length ({len(left)}, {len(right)})")
    a = iri(left, dx_m, **kwargs)
    b = iri(right, dx_m, **kwargs)
    h = iri(0.5 * (left + right), dx_m, **kwargs)
    return TrackIri(a, b, 0.5 * (a.iri_m_per_km + b.iri_m_per_km), h.iri_m_per_km)


def resample_profile(distance_m, heights, *, dx_m: float = 0.25, max_gap_m: float = 1.0):
    """Irregular samples onto a regular grid by linear interpolation.

    The grid starts at the first distance. A grid point between two samples more than
    ``max_gap_m`` apart is NaN (a gap, never bridged); so is one next to a NaN sample.
    Returns ``(start_m, heights_on_grid)``.
    """
    d = np.asarray(distance_m, dtype=np.float64)
    h = np.asarray(heights, dtype=np.float64)
    if d.shape != h.shape or d.ndim != 1 or len(d) < 2:
        raise InputError("a profile needs matching distance and height columns, 2 rows or more")
    if np.any(np.diff(d) <= 0):
        raise InputError("profile distances must increase strictly; sort the rows and drop "
                         "repeated distances")
    grid = d[0] + np.arange(int(np.floor((d[-1] - d[0]) / dx_m + 1e-9)) + 1) * dx_m
    out = np.interp(grid, d, h)
    right = np.clip(np.searchsorted(d, grid, side="left"), 1, len(d) - 1)
    left = right - 1
    exact = np.isclose(d[left], grid) | np.isclose(d[right], grid)
    bad = ((d[right] - d[left]) > max_gap_m) & ~exact
    bad |= ~np.isfinite(h[left]) | ~np.isfinite(h[right])
    out[bad] = np.nan
    return float(d[0]), out


def less_noise(measured: float, noise: float) -> float:
    """An IRI less the IRI of its noise, in quadrature (the rectified slopes of independent
    random profiles add as their variances); the measured value where the noise's is
    unknown."""
    if not np.isfinite(noise):
        return measured
    return float(np.sqrt(max(measured * measured - noise * noise, 0.0)))
