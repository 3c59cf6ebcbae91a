# SPDX-License-Identifier: BSD-3-Clause
"""Transverse and longitudinal profiles from the surface grids.

Transverse: every grid station (1 m) gives one profile at the grid's 5 cm across.
Within a lane its heights are made relative to the line through the heights at the
lane's two edges (the markings; the car-roof study's cross-slope cancellation), so
profiles of different stations and passes can be stacked although the road climbs
and banks. A section's profile is the median of its stations' relative profiles per
offset (where at least half of them see that offset), smoothed by a robust local
quadratic (``smooth``) before a rut method runs on it: the taut wire rests on the
highest samples, so noise left in the profile lifts it and biases the depth upward;
the median over stations and the smoothing take that noise out first.

Longitudinal: sampled every ``dx`` (25 cm) along each wheel path's line from the fine
profile grid (the heights of 25 cm x 5 cm cells, i.e. of the points themselves, not of
the 1 m cells), with a profiler's footprint ``footprint_m`` across (10 cm): each sample
is the mean of the cells whose centres lie within half the footprint of the line,
weighted by a tent across it, 1 on the line and 0 at half the footprint, and by their
points (with 5 cm cells and a 10 cm footprint: the two cells either side of the line,
linear between their centres, so the points used lie within 5 cm of it). A sample with
no valid cell there is NaN (a gap, which the IRI never bridges). The samples are cell
averages along the road; ``point_values`` turns them into the profile's heights at the
cells' centres, as the IRI takes its samples.

Why a line, not a band: a road's roughness differs across the lane (each wheel path
wears its own way), so a band mixes in the neighbouring surface and reads the IRI low,
by about the band's mean distance from the line over the distance to the next wheel
path (a 50 cm band on a 3.5 m lane: 5 %); a profiler measures a line.

Noise: what the sensor's noise adds to a sample is measured beside the line
(:func:`longitudinal_noise`): per station, the sum with alternating signs of the third
differences across of every four neighbouring cells within ``noise_band_m`` (blind to a
surface that varies across as a quadratic: the cross slope, a rut's flank), scaled by the
ratio of the standard errors of the footprint's sample and of that sum, from the cells'
points, and clipped at ``NOISE_CLIP`` robust standard deviations along the profile; or,
with several passes, from each pass's departure from the combined profile
(:func:`pass_noise`), which holds what the passes got wrong as a whole as well. Either is a
series with the statistics of the profile's noise; the IRI of that series is the noise's own
IRI.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numba
import numpy as np

from roadmetry.errors import ConfigError

#: Half-width of the band at a lane edge whose heights define the edge (half a 0.15 m
#: marking), m.
EDGE_BAND_M = 0.075


#: The noise beside the line is clipped at this many robust standard deviations of its
#: median along the profile.
NOISE_CLIP = 4.0


#: How far in from a lane edge its height may be taken where the edge's own cells are
#: empty, m.
EDGE_REACH_M = 0.3


@dataclass
class TransverseProfiles:
    """Per lane, its transverse profile rows relative to its edges (``relative``: one
    (n_s, n_t) array per lane, :func:`relative_rows`), and the same per pass
    (``relative_pass``: pass id -> one per lane)."""

    relative: list
    relative_pass: dict = field(default_factory=dict)


@dataclass
class LongitudinalProfiles:
    """The wheel paths' longitudinal profiles at ``stations_m``: ``tracks`` (lane index,
    ``"right"``/``"left"``) -> (offsets, heights), ``noise`` the same key -> series with
    the statistics of the heights' noise, (rows, stations): from the passes' differences
    (:func:`pass_noise`, ``noise_source`` ``"passes"``) or one row measured beside the line
    (:func:`longitudinal_noise`, ``"beside"``); the noise's IRI is the RMS of the rows'.
    Empty without a fine grid."""

    stations_m: np.ndarray | None
    tracks: dict = field(default_factory=dict)
    noise: dict = field(default_factory=dict)
    noise_source: str = "beside"


def relative_rows(z, t_centres, lo, hi, *, band_m: float = EDGE_BAND_M):
    """Heights of each row (station) between its lane edges ``lo[i]``..``hi[i]``, less
    the line through the mean heights within ``2 band_m`` inside each edge (as many cells
    as a band of ``band_m`` either side, none outside; where those cells are empty, of the nearest valid cells up to 0.3 m inside
    the lane); NaN outside the lane and where an edge has no valid height. Cells outside
    the lane never define its edge: a kerb's face or a car parked beside the lane would
    tilt the line by decimetres."""
    out = np.full(z.shape, np.nan)
    for i in range(z.shape[0]):
        if not (np.isfinite(lo[i]) and np.isfinite(hi[i])):
            continue
        row = z[i]
        ok = np.isfinite(row)
        a = (t_centres >= lo[i] - 1e-9) & (t_centres - lo[i] <= 2 * band_m) & ok
        b = (t_centres <= hi[i] + 1e-9) & (hi[i] - t_centres <= 2 * band_m) & ok
        if not a.any():
            a = _nearest_inside(t_centres, ok, lo[i], +1.0, band_m)
        if not b.any():
            b = _nearest_inside(t_centres, ok, hi[i], -1.0, band_m)
        if not a.any() or not b.any():
            continue
        ta, za = t_centres[a].mean(), row[a].mean()
        tb, zb = t_centres[b].mean(), row[b].mean()
        inside = (t_centres >= lo[i] - 1e-9) & (t_centres <= hi[i] + 1e-9)
        line = za + (zb - za) * (t_centres - ta) / (tb - ta)
        out[i, inside] = row[inside] - line[inside]
    return out


def _nearest_inside(t_centres, ok, edge, inward, band_m):
    """The valid cells within ``band_m`` of the valid cell nearest to the edge, up to
    :data:`EDGE_REACH_M` inside the lane (``inward`` +1: towards larger t)."""
    u = (t_centres - edge) * inward
    cand = ok & (u >= 0) & (u <= EDGE_REACH_M)
    if not cand.any():
        return cand
    first = u[cand].min()
    return cand & (u <= first + 2 * band_m)


#: The smoother's outlier scale is never taken below this (m).
ROBUST_FLOOR_M = 1e-4


def smooth(t, z, half_width_m: float, *, iterations: int = 2):
    """Robust local quadratic smoothing (tricube weights over ``half_width_m``, then Tukey
    reweighting of outliers); NaN in, NaN out; fewer than 4 valid neighbours: NaN."""
    t = np.asarray(t, dtype=float)
    z = np.asarray(z, dtype=float)
    out = np.full(len(z), np.nan)
    if half_width_m <= 0:
        return z.copy()
    ok = np.isfinite(z)
    robust = np.ones(len(z))
    for it in range(iterations):
        fitted = np.full(len(z), np.nan)
        for i in np.flatnonzero(ok):
            near = ok & (np.abs(t - t[i]) <= half_width_m)
            if near.sum() < 4:
                continue
            u = (t[near] - t[i]) / half_width_m
            w = (1 - np.abs(u) ** 3) ** 3 * robust[near]
            if w.sum() <= 0:
                continue
            a = np.column_stack([np.ones(near.sum()), u, u * u])
            aw = a * w[:, None]
            try:
                coef = np.linalg.solve(aw.T @ a + 1e-12 * np.eye(3), aw.T @ z[near])
            except np.linalg.LinAlgError:
                continue
            fitted[i] = coef[0]
        out = fitted
        if it + 1 < iterations:
            r = z - fitted
            # floored: on a profile quieter than that (a noise-free one) every real
            # feature the quadratic does not fit, a heave beside a rut, would be an outlier
            scale = max(1.4826 * float(quiet(np.nanmedian, np.abs(r))), ROBUST_FLOOR_M)
            v = np.nan_to_num(r / (6 * scale), nan=1.0)
            robust = np.where(np.abs(v) < 1, (1 - v * v) ** 2, 0.0)
    return out


def smoothing_gain(half_width_m: float, spacing_m: float) -> float:
    """What of white noise of unit standard deviation is left in the residual of
    :func:`smooth`'s local quadratic (its first pass), at an interior sample of a regular
    profile ``spacing_m`` apart: sqrt((1 - l0)^2 + sum of the other l_j^2) of the
    smoother's weights l. A residual's robust scale over this is the noise's.

    >>> round(smoothing_gain(0.15, 0.05), 3)
    0.647
    """
    k = int(np.floor(half_width_m / spacing_m + 1e-9))
    u = np.arange(-k, k + 1) * spacing_m / half_width_m
    w = (1 - np.abs(u) ** 3) ** 3
    a = np.column_stack([np.ones_like(u), u, u * u])
    aw = a * w[:, None]
    weights = np.linalg.solve(aw.T @ a + 1e-12 * np.eye(3), aw.T)[0]
    weights[k] -= 1.0
    return float(np.sqrt(np.sum(weights ** 2)))


def quiet(reduce, values, **kw):
    """``reduce`` (np.nanmedian, np.nanmean, ...) without the warning an all-NaN slice
    gives: such a slice is NaN, which is the answer wanted."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return reduce(values, **kw)


def section_profile(rel_rows, *, min_share: float = 0.5):
    """Median over stations per offset, and the number of stations with a height there;
    NaN at an offset seen by fewer than ``min_share`` of the stations that have a
    profile (a vehicle parked over part of a section leaves its offsets to the few
    stations beside it, whose median is no longer the section's)."""
    rel_rows = np.asarray(rel_rows, dtype=float)
    count = np.isfinite(rel_rows).sum(axis=0)
    stations = int(np.isfinite(rel_rows).any(axis=1).sum()) if rel_rows.ndim == 2 else 0
    prof = quiet(np.nanmedian, rel_rows, axis=0)
    return np.where(count >= max(1.0, min_share * stations), prof, np.nan), count


@numba.njit(cache=True)
def _contrast(z_fine, counts, t_centres, offsets, band_m):
    # Per fine station: the sum, signs alternating, of the third differences across of
    # every four neighbouring valid cells within band_m of the line (blind to a height
    # that varies across as a quadratic: the cross slope, a rut's flank and its curvature),
    # and its noise variance's factor sum c_j^2 / n_j (times sigma^2 of a point; counts
    # empty: each cell counts as one point). NaN where no four neighbours are valid.
    n, m = z_fine.shape
    out = np.full(n, np.nan)
    var = np.full(n, np.nan)
    weighted = counts.shape[0] > 0
    coef = np.zeros(m)
    third = np.array([1.0, -3.0, 3.0, -1.0])
    for i in range(n):
        o = offsets[i]
        if not np.isfinite(o):
            continue
        coef[:] = 0.0
        sign = 1.0
        used = 0
        for j in range(m - 3):
            ok = True
            for q in range(4):
                v = z_fine[i, j + q]
                if not (v == v and abs(t_centres[j + q] - o) <= band_m + 1e-9):
                    ok = False
                    break
            if ok:
                for q in range(4):
                    coef[j + q] += sign * third[q]
                sign = -sign
                used += 1
        if used == 0:
            continue
        acc = 0.0
        v2 = 0.0
        for j in range(m):
            c = coef[j]
            if c != 0.0:
                acc += c * z_fine[i, j]
                v2 += c * c / (max(counts[i, j], 1.0) if weighted else 1.0)
        out[i] = acc
        var[i] = v2
    return out, var


@numba.njit(cache=True)
def _footprint(z_fine, counts, t_centres, offsets, half_m):
    # Per fine station: the tent-weighted mean of the cells within half_m of the line, its
    # standard error's factor sqrt(sum w^2 n) / sum w n (times sigma of a point), and its
    # weight sum w n (0 where no cell is valid).
    n, m = z_fine.shape
    out = np.full(n, np.nan)
    se = np.full(n, np.nan)
    weight = np.zeros(n)
    weighted = counts.shape[0] > 0
    for i in range(n):
        o = offsets[i]
        if not np.isfinite(o):
            continue
        acc = 0.0
        total = 0.0
        sq = 0.0
        for j in range(m):
            v = z_fine[i, j]
            d = abs(t_centres[j] - o)
            if v == v and d < half_m + 1e-9:
                w = max(1.0 - d / half_m, 1e-6)
                c = max(counts[i, j], 1.0) if weighted else 1.0
                acc += w * c * v
                total += w * c
                sq += w * w * c
        if total > 0:
            out[i] = acc / total
            se[i] = np.sqrt(sq) / total
            weight[i] = total
    return out, se, weight


def _counts_of(counts, z_fine):
    if counts is None:
        return np.zeros((0, 0))
    return np.ascontiguousarray(np.broadcast_to(counts, z_fine.shape), dtype=np.float64)


def _arrays(z_fine, counts, t_centres, offsets):
    z = np.ascontiguousarray(z_fine, dtype=np.float64)
    return (z, _counts_of(counts, z), np.ascontiguousarray(t_centres, dtype=np.float64),
            np.ascontiguousarray(offsets, dtype=np.float64))


def longitudinal(z_fine, t_centres, offsets, *, footprint_m: float = 0.10, counts=None):
    """Heights along a wheel path's line: per fine station i, the mean of the cells of
    ``z_fine[i]`` whose centres lie within ``footprint_m / 2`` of ``offsets[i]``, weighted
    by a tent (1 on the line, 0 at half the footprint) and, with ``counts``, by their
    points; NaN where no cell there is valid (see the module docstring)."""
    if not footprint_m > 0:
        raise ConfigError("profiles.footprint_m must be positive")
    return _footprint(*_arrays(z_fine, counts, t_centres, offsets), 0.5 * float(footprint_m))[0]


def longitudinal_noise(z_fine, t_centres, offsets, *, footprint_m: float = 0.10,
                       noise_band_m: float = 0.15, counts=None):
    """The noise of :func:`longitudinal`'s heights (with the same ``counts``), measured
    beside the line: per fine station, the third differences across of every four
    neighbouring valid cells within ``noise_band_m`` of the line summed with alternating
    signs, scaled to the standard error of the footprint's sample and clipped at
    ``NOISE_CLIP`` robust standard deviations (see the module docstring). NaN where no four
    neighbouring cells are valid."""
    return line_profile(z_fine, t_centres, offsets, footprint_m=footprint_m,
                        noise_band_m=noise_band_m, counts=counts)[1]


def line_profile(z_fine, t_centres, offsets, *, footprint_m: float = 0.10,
                 noise_band_m: float = 0.15, counts=None):
    """(:func:`longitudinal`'s heights, :func:`longitudinal_noise`'s noise) in one pass
    over the footprint."""
    if not footprint_m > 0:
        raise ConfigError("profiles.footprint_m must be positive")
    arrays = _arrays(z_fine, counts, t_centres, offsets)
    h, se, _ = _footprint(*arrays, 0.5 * float(footprint_m))
    contrast, var = _contrast(*arrays, float(noise_band_m))
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = contrast / np.sqrt(var)  # the noise of one point, where it is white
    ok = np.isfinite(unit)
    if ok.sum() >= 5:  # a crack or a stone in the band is no noise of the footprint's
        med = np.median(unit[ok])
        mad = 1.4826 * np.median(np.abs(unit[ok] - med))
        if mad > 0:
            unit = np.clip(unit, med - NOISE_CLIP * mad, med + NOISE_CLIP * mad)
    return h, unit * se


def walsh_signs(n: int) -> np.ndarray:
    """The signs of ``n`` passes in the rows 1 .. M - 1 of the Walsh-Hadamard matrix of
    order M (the least power of two >= ``n``): (M - 1, n) of +-1, sign (j, p) =
    (-1) ** popcount(j & p). Any two passes' columns, with row 0 (all +1) added, are
    orthogonal."""
    m = 1
    while m < n:
        m *= 2
    j = np.arange(1, m)[:, None]
    p = np.arange(n)[None, :]
    bits = np.zeros((m - 1, n), dtype=np.int64)
    x = j & p
    while np.any(x):
        bits += x & 1
        x = x >> 1
    return np.where(bits % 2 == 0, 1.0, -1.0)


def pass_noise(z_passes, counts_passes, t_centres, offsets, *, footprint_m: float = 0.10):
    """Series with the statistics of the noise of the passes' combined footprint profile
    (:func:`longitudinal` on the count-weighted mean of their cells), from each pass's own
    profile along the same line; (rows, stations), no rows for fewer than two passes.

    Each pass p gives heights h_p with footprint weight W_p (the sum of its cells' tent
    weights times points); the combined profile is h = sum W_p h_p / W. A pass's
    departure h_p - h holds no road, only that pass's errors: its points' noise and what
    the pass as a whole got wrong (its pose, its mapping), which the third differences beside
    the line cannot see as it is the same in neighbouring cells. Row j is
    sum_p s_jp W_p (h_p - h) / W with the signs s_jp of Walsh row j
    (:func:`walsh_signs`), scaled by sqrt(N / (N - 1)) for the departures' own loss of
    one pass's share (N = W^2 / sum W_p^2, the passes' effective number) and by
    sqrt((M - 1) / M): over the rows, the mean square of any linear function of the
    series (as the IRI's rectified slope is, up to its rectification) is that of the
    combined profile's noise. The noise's IRI is the RMS of the rows' IRIs. A station
    that one pass alone sees takes the rows' values interpolated from its neighbours."""
    if not footprint_m > 0:
        raise ConfigError("profiles.footprint_m must be positive")
    n_pass = len(z_passes)
    n = np.asarray(offsets).shape[0]
    if n_pass < 2:
        return np.zeros((0, n))
    half = 0.5 * float(footprint_m)
    hs, ws = np.zeros((n_pass, n)), np.zeros((n_pass, n))
    for q, (z, c) in enumerate(zip(z_passes, counts_passes)):
        h, _, w = _footprint(*_arrays(z, c, t_centres, offsets), half)
        hs[q], ws[q] = np.nan_to_num(h), w
    total = ws.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        combined = (ws * hs).sum(axis=0) / total
        n_eff = total ** 2 / (ws ** 2).sum(axis=0)
        scale = np.sqrt(n_eff / (n_eff - 1.0))
    share = np.where(ws > 0, ws * (hs - combined), 0.0) / np.where(total > 0, total, 1.0)
    signs = walsh_signs(n_pass)
    rows = signs @ share * np.sqrt(signs.shape[0] / (signs.shape[0] + 1.0))
    known = (n_eff > 1.0 + 1e-6) & (total > 0)
    rows = rows * np.where(known, scale, 0.0)
    seen = total > 0
    fill = seen & ~known
    if fill.any() and known.sum() >= 2:
        idx = np.flatnonzero(known)
        for r in rows:
            r[fill] = np.interp(np.flatnonzero(fill), idx, r[idx])
    rows[:, ~seen] = np.nan
    return rows


def point_values(h):
    """The heights at the centres of consecutive cells along a profile from the cells'
    averages ``h``: h_i - (h_(i-1) - 2 h_i + h_(i+1)) / 24, the value at the middle cell's
    centre of the parabola whose averages over three neighbouring cells are theirs (exact
    for a profile of degree three or less); ``h_i`` itself where a neighbour is missing.

    A 25 cm cell's mean is the profile smoothed by a 25 cm moving average; the IRI takes
    its samples as points and joins them by straight lines, which smooths once more: the
    IRI of 25 cm cell means is 1.8 % under that of the profile's points on an ISO 8608
    road of wavelengths 0.5 m and longer, 3-4 % on the simulator's roads (down to 10 cm).
    The point values undo the first smoothing to the second order in the wavenumber."""
    h = np.asarray(h, dtype=float)
    out = h.copy()
    if h.shape[0] >= 3:
        lap = h[:-2] - 2 * h[1:-1] + h[2:]
        ok = np.isfinite(lap)
        out[1:-1][ok] = h[1:-1][ok] - lap[ok] / 24.0
    return out
