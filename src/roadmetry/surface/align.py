# SPDX-License-Identifier: BSD-3-Clause
"""Pass-to-pass alignment on the road surface.

Several passes over one road, each placed by its own poses, disagree by those poses'
errors: centimetres across the road and in height, a small roll, all changing slowly
along it as the odometry drifts. Combined as mapped, the passes smear the ruts sideways
(a 40 mm rut averaged over passes 10 cm apart reads millimetres shallower) and stack
height offsets into steps wherever the mix of passes changes. The car-roof study averages
passes; this stage makes them agree first.

Each pass's height grid (the 1 m x 5 cm cells) is matched to the consensus of the other
passes, window by window along the road (``window_m``, overlapping by half):

* the lateral shift ``dt`` by a search over whole cells within ``max_shift_m``,
  refined by a parabola through the best three, and
* at that shift the height offset and cross-slope change ``dz + roll * t`` by least
  squares, trimmed at three robust standard deviations (cars, walls and people differ
  from pass to pass and are left out), scored by the trimmed residual.

Each round moves the corrections (n - 1) / n of the way to what the match found (a pass
matched to the mean of the n - 1 others shows n / (n - 1) times its departure from the
mean of all); they are made to average zero over the passes (so the survey stays where
its passes are on average), smoothed along the road by a running median over five windows,
interpolated to every row, and applied to the pass's grids: ``z'(s, t) = z(s, t + dt) -
dz - roll t``. The consensus is then re-formed from the aligned passes (count-weighted
mean of the passes' cell medians) and the estimate repeated, each time from the passes as
mapped, until no correction changes by more than ``tolerance_m`` (at most ``rounds``).

A road with no transverse shape (no ruts, crown or curbs) leaves ``dt`` undetermined, and
then harmless: a shift that changes nothing measurable. The search's curvature is kept per
window (``sharpness``, in ``pass_alignment.csv``) so that a report can tell a determined
shift from a guess.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roadmetry.config import AlignConfig
from roadmetry.measures.profiles import quiet
from roadmetry.surface.deformation import running_median
from roadmetry.surface.survey_grid import SurveyGrids


@dataclass
class PassCorrection:
    """One pass's corrections at the window centres ``s_m``, and at every grid row."""

    pass_id: int
    s_m: np.ndarray
    dt_m: np.ndarray
    dz_m: np.ndarray
    roll: np.ndarray  # change of cross slope, m/m
    rms_before_m: np.ndarray
    rms_after_m: np.ndarray
    sharpness: np.ndarray  # curvature of the match: mm^2 of mean square misfit per cm^2

    def at(self, stations_m):
        """(dt, dz, roll) interpolated to ``stations_m``."""
        return tuple(np.interp(stations_m, self.s_m, v) for v in (self.dt_m, self.dz_m,
                                                                    self.roll))


def shift_rows(z, t, dt, dz=None, roll=None):
    """``z(s, t + dt(s)) - dz(s) - roll(s) t`` by linear interpolation across each row
    (uniform ``t``); where one of the two neighbouring cells is empty (a sparse grid),
    the other alone; NaN where both are, or outside the grid."""
    z = np.asarray(z, float)
    n_s, n_t = z.shape
    step = float(t[1] - t[0])
    pos = np.arange(n_t)[None, :] + (np.asarray(dt, float) / step)[:, None]
    k = np.floor(pos + 1e-9).astype(np.int64)
    f = np.clip(pos - k, 0.0, 1.0)
    rows = np.arange(n_s)[:, None]
    a = np.where((k >= 0) & (k < n_t), z[rows, np.clip(k, 0, n_t - 1)], np.nan)
    b = np.where((k + 1 >= 0) & (k + 1 < n_t), z[rows, np.clip(k + 1, 0, n_t - 1)], np.nan)
    wa = np.where(np.isfinite(a), 1 - f, 0.0)
    wb = np.where(np.isfinite(b) & (f > 1e-9), f, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (wa * np.nan_to_num(a) + wb * np.nan_to_num(b)) / (wa + wb)
    out = np.where(wa + wb > 0, out, np.nan)
    if dz is not None:
        out = out - np.asarray(dz, float)[:, None]
    if roll is not None:
        out = out - np.asarray(roll, float)[:, None] * np.asarray(t, float)[None, :]
    return out


def _offset_fit(diff, t_rows):
    """Trimmed least squares of diff = dz + roll t: (dz, roll, rms, kept mask)."""
    ok = np.isfinite(diff)
    d, tt = diff[ok], t_rows[ok]
    mask = np.zeros(diff.shape, bool)
    if d.size < 20:
        return np.nan, np.nan, np.inf, mask
    keep = np.ones(d.size, bool)
    dz = roll = 0.0
    for _ in range(3):
        a = np.column_stack([np.ones(keep.sum()), tt[keep]])
        (dz, roll), *_ = np.linalg.lstsq(a, d[keep], rcond=None)
        r = d - dz - roll * tt
        scale = 1.4826 * np.median(np.abs(r[keep])) + 1e-4
        keep = np.abs(r) < 3 * scale
        if keep.sum() < 20:
            return np.nan, np.nan, np.inf, mask
    mask[ok] = keep
    r = r[keep]
    return float(dz), float(roll), float(np.sqrt(np.mean(r * r))), mask


def _lattice_mse(zp, zc, t, n, keep):
    """Mean square residual of the least-squares dz + roll t fit of zp(t + k cells) - zc(t)
    over the kept cells, for k = -n..n (inf where too few cells)."""
    n_t = zc.shape[1]
    out = np.full(2 * n + 1, np.inf)
    for i, k in enumerate(range(-n, n + 1)):
        if k >= 0:
            a, b, tt, m = zp[:, k:], zc[:, :n_t - k], t[:n_t - k], keep[:, :n_t - k]
        else:
            a, b, tt, m = zp[:, :k], zc[:, -k:], t[-k:], keep[:, -k:]
        d = a - b
        ok = np.isfinite(d) & m
        cnt = ok.sum()
        if cnt < 20:
            continue
        tw = np.where(ok, tt[None, :], 0.0)
        dw = np.where(ok, d, 0.0)
        st, stt = tw.sum(), (tw * tw).sum()
        sd, std, sdd = dw.sum(), (tw * dw).sum(), (dw * dw).sum()
        det = cnt * stt - st * st
        if det <= 0:
            continue
        # residual sum of squares of the two-parameter fit, in closed form
        dz = (stt * sd - st * std) / det
        roll = (cnt * std - st * sd) / det
        out[i] = max(sdd - dz * sd - roll * std, 0.0) / cnt
    return out


def match_window(zp, zc, t, *, max_shift_m: float = 0.3):
    """(dt, dz, roll, rms_before, rms_after, sharpness) matching pass heights ``zp`` to
    the consensus ``zc`` (rows x cells of one window) as in the module docstring.

    The search runs over whole cells: a fractional shift interpolates, and interpolation
    averages the noise of two cells, which would pull every estimate towards half a cell;
    the parabola through the best three whole-cell scores gives the fraction. The score
    is the mean square misfit, quadratic in a small shift (the RMS would be V-shaped and
    pull the parabola's vertex to the lattice). Cells the trimmed fit at the best shift
    rejects (what differs between the passes: vehicles, people) are left out and the
    search repeated once."""
    t = np.asarray(t, float)
    t_rows = np.broadcast_to(t, zp.shape)
    step_m = float(t[1] - t[0])
    n = int(np.floor(max_shift_m / step_m + 1e-9))
    before = _offset_fit(zp - zc, t_rows)[2]
    keep = np.ones(zc.shape, bool)
    d, sharp = 0.0, 0.0
    for _ in range(2):
        mse = _lattice_mse(zp, zc, t, n, keep)
        if not np.isfinite(mse).any():
            return 0.0, np.nan, np.nan, before, np.nan, 0.0
        i = int(np.argmin(mse))
        d, sharp = float((i - n) * step_m), 0.0
        if 0 < i < len(mse) - 1 and np.isfinite(mse[i - 1:i + 2]).all():
            a, b, c = mse[i - 1], mse[i], mse[i + 1]
            curv = a - 2 * b + c
            if curv > 0:
                d += step_m * 0.5 * (a - c) / curv
                sharp = curv / step_m ** 2 * 1e6 * 1e-4  # mm^2 of mean square per cm^2
        dz, roll, after, kept = _offset_fit(shift_rows(zp, t, np.full(len(zp), d)) - zc,
                                            t_rows)
        keep = kept | ~np.isfinite(zc)
    return d, dz, roll, before, after, sharp


def consensus(zs, counts, *, outlier_m: float | None = None, masks: bool = False):
    """Count-weighted mean of the passes' cell heights (NaN where no pass has one).

    With ``outlier_m``, a pass whose height lies further than that from the median of
    the passes in a cell is left out there (a vehicle or person one pass saw); where
    only two passes disagree by more, the lower is kept (what stands on the road is
    always above it). ``masks``: also the cells each pass was kept in."""
    zs = [np.asarray(z, float) for z in zs]
    valid = [np.isfinite(z) & (c > 0) for z, c in zip(zs, counts)]
    use = valid
    if outlier_m is not None and len(zs) >= 2:
        stack = np.stack([np.where(v, z, np.nan) for z, v in zip(zs, valid)])
        n = np.isfinite(stack).sum(axis=0)
        med = quiet(np.nanmedian, stack, axis=0)
        low = quiet(np.nanmin, stack, axis=0)
        spread = quiet(np.nanmax, stack, axis=0) - low
        pair = (n == 2) & (spread > outlier_m)
        use = []
        for z, v in zip(zs, valid):
            with np.errstate(invalid="ignore"):
                keep = v & ((n < 3) | (np.abs(z - med) <= outlier_m))
                keep &= ~pair | (z <= low)
            use.append(keep)
    num = np.zeros(zs[0].shape)
    den = np.zeros(zs[0].shape)
    for z, c, ok in zip(zs, counts, use):
        num += np.where(ok, z * c, 0.0)
        den += np.where(ok, c, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(den > 0, num / den, np.nan)
    return (out, use) if masks else out


def _fill(v):
    ok = np.isfinite(v)
    if not ok.any():
        return np.zeros_like(v)
    x = np.arange(len(v))
    return np.interp(x, x[ok], v[ok])


def align_passes(zs: dict, counts: dict, stations_m, t_m, *, window_m: float = 20.0,
                 max_shift_m: float = 0.3, rounds: int = 10,
                 tolerance_m: float = 5e-4) -> dict:
    """Corrections per pass (``PassCorrection`` by pass id) aligning the height grids
    ``zs[p]`` (n_s, n_t; cell counts ``counts[p]``) to one another; see the module
    docstring."""
    passes = sorted(zs)
    s = np.asarray(stations_m, float)
    t = np.asarray(t_m, float)
    ds = float(s[1] - s[0]) if len(s) > 1 else 1.0
    half = max(1, int(round(window_m / ds / 2)))
    starts = list(range(0, max(1, len(s) - half), half))
    centres = np.array([s[min(len(s) - 1, i0 + half)] - ds / 2 if i0 + 2 * half <= len(s)
                        else 0.5 * (s[i0] + s[-1]) for i0 in starts])
    zero = np.zeros(len(s))
    current = {p: (zero, zero, zero) for p in passes}
    # the corrections per window; each round moves them (n - 1) / n of the way to what
    # the match against the others found: matched to the others' mean, a pass's error
    # shows as n / (n - 1) times its departure from the mean of all, and the plain
    # update would overshoot (with two passes, swing between two wrong answers for ever)
    win = {p: np.zeros((len(starts), 3)) for p in passes}
    gain = (len(passes) - 1) / len(passes)
    result = {}
    for _ in range(max(1, rounds)):
        aligned = {p: shift_rows(zs[p], t, *current[p]) for p in passes}
        est = {p: np.full((len(starts), 6), np.nan) for p in passes}
        for p in passes:
            # the others' consensus: a pass matched to a mean that holds itself would be
            # pulled towards no shift at all (by 1/n of its error)
            zc = consensus([aligned[q] for q in passes if q != p],
                           [counts[q] for q in passes if q != p])
            for w, i0 in enumerate(starts):
                rows = slice(i0, min(len(s), i0 + 2 * half))
                est[p][w] = match_window(zs[p][rows], zc[rows], t, max_shift_m=max_shift_m)
        for p in passes:
            found = est[p][:, :3]
            win[p] = np.where(np.isfinite(found), win[p] + gain * (found - win[p]), win[p])
        # gauge: the corrections of the passes average to zero in every window
        mean = np.mean([win[p] for p in passes], axis=0)
        for p in passes:
            win[p] = win[p] - mean
        result = {}
        change = 0.0
        for p in passes:
            e = est[p]
            # a running median over five windows, any of them with a value
            smooth = running_median(np.ascontiguousarray(win[p]), 2, 1)
            dt, dz, roll = (_fill(smooth[:, j]) for j in range(3))
            result[p] = PassCorrection(p, centres, dt, dz, roll, e[:, 3], e[:, 4], e[:, 5])
            new = result[p].at(s)
            change = max(change, float(np.max(np.abs(new[0] - current[p][0]))),
                         float(np.max(np.abs(new[1] - current[p][1]))))
            current[p] = new
        if change < tolerance_m:
            break
    return result


def apply(correction: PassCorrection, z, stations_m, t_m, *, heights: bool = True):
    """A grid of this pass (its own stations) with the correction applied; ``heights``
    False shifts only (intensity, counts)."""
    dt, dz, roll = correction.at(np.asarray(stations_m, float))
    if heights:
        return shift_rows(z, t_m, dt, dz, roll)
    return shift_rows(z, t_m, dt)


def apply_counts(correction: PassCorrection, counts, stations_m, t_m):
    """A pass's cell counts moved with its grids (rounded; 0 where nothing lands)."""
    moved = apply(correction, np.asarray(counts, float), stations_m, t_m, heights=False)
    return np.rint(np.nan_to_num(moved)).astype(np.asarray(counts).dtype)


def align_grids(grids: SurveyGrids, ac: AlignConfig) -> SurveyGrids:
    """The grids with their passes aligned to one another (:func:`align_passes`): each
    pass's 1 m and fine grids corrected, the combined heights re-formed from the aligned
    passes. Unchanged with fewer than two passes or ``ac.enabled`` false."""
    if not ac.enabled or len(grids.passes) < 2:
        return grids
    s, t = grids.stations_m, grids.t_m
    ids = sorted(grids.passes)
    zs = {p: grids.passes[p]["z_median_m"] for p in ids}
    counts = {p: grids.passes[p]["count"] for p in ids}
    corr = align_passes(zs, counts, s, t, window_m=ac.window_m, max_shift_m=ac.max_shift_m)
    passes = {}
    for p in ids:
        st = dict(grids.passes[p])
        st["z_median_m"] = apply(corr[p], zs[p], s, t)
        if "z_robust_m" in st:
            st["z_robust_m"] = apply(corr[p], st["z_robust_m"], s, t)
        st["count"] = apply_counts(corr[p], counts[p], s, t)
        if "intensity_mean" in st:
            st["intensity_mean"] = apply(corr[p], st["intensity_mean"], s, t, heights=False)
        passes[p] = st
    stats = dict(grids.stats)
    z_new, kept = consensus([passes[p]["z_median_m"] for p in ids],
                            [passes[p]["count"] for p in ids], outlier_m=ac.outlier_m,
                            masks=True)
    for p, k in zip(ids, kept):  # what the others do not see (a vehicle) leaves the pass
        for name in ("z_median_m", "z_robust_m"):
            if name in passes[p]:
                passes[p][name] = np.where(k, passes[p][name], np.nan)
    # a cell no aligned pass covers has no height (the combined one would be misaligned)
    stats["z_median_m"] = z_new
    if all("z_robust_m" in passes[p] for p in ids):
        stats["z_robust_m"] = consensus([passes[p]["z_robust_m"] for p in ids],
                                        [passes[p]["count"] for p in ids])
    else:
        stats.pop("z_robust_m", None)
    if "intensity_mean" in stats and all("intensity_mean" in passes[p] for p in ids):
        i_new = consensus([passes[p]["intensity_mean"] for p in ids],
                          [passes[p]["count"] for p in ids])
        stats["intensity_mean"] = np.where(np.isfinite(i_new), i_new,
                                           stats["intensity_mean"])
    fine_z, fine_passes, fine_robust, fine_count = _aligned_fine(grids, corr, kept)
    return SurveyGrids(stats, s, t, passes, fine_z, grids.fine_stations_m, fine_passes, corr,
                       fine_robust, fine_count)


def _aligned_fine(grids: SurveyGrids, corr: dict, kept: list):
    """The fine grid re-formed from the aligned passes' fine grids (each pass's cells kept
    where its 1 m cell is): (median, per pass, robust mean, count)."""
    s, t = grids.stations_m, grids.t_m
    ids = sorted(grids.passes)
    fine_z, fine_passes = grids.fine_z, {}
    fine_robust, fine_count = grids.fine_robust, grids.fine_count
    if grids.fine_z is not None and set(grids.fine_passes) >= set(ids):
        fs = grids.fine_stations_m
        # which pass a fine cell may use is decided on its 1 m cell (a fine cell holds a
        # few points, and their noise would pass for a vehicle)
        ds = float(s[1] - s[0]) if len(s) > 1 else 1.0
        parent = np.clip(np.floor((fs - (s[0] - ds / 2)) / ds).astype(int), 0, len(s) - 1)
        for p, k in zip(ids, kept):
            c_p, z_p, r_p = grids.fine_passes[p]
            fine_passes[p] = (apply_counts(corr[p], c_p, fs, t),
                              *(None if z is None else
                                np.where(k[parent], apply(corr[p], z, fs, t), np.nan)
                                for z in (z_p, r_p)))
        counts = [fine_passes[p][0] for p in ids]
        fine_z = consensus([fine_passes[p][1] for p in ids], counts)
        fine_robust = consensus([fine_passes[p][2] for p in ids], counts) \
            if all(fine_passes[p][2] is not None for p in ids) else None
        fine_count = np.sum(counts, axis=0)
    return fine_z, fine_passes, fine_robust, fine_count


def alignment_summary(alignment: dict) -> dict:
    """Per pass: the corrections' median and range, and the misfit to the other passes
    before and after (median RMS over the windows, mm)."""
    out = {}
    for p, c in sorted(alignment.items()):
        out[str(p)] = {
            "dt_median_mm": round(1000 * float(np.median(c.dt_m)), 1),
            "dt_range_mm": [round(1000 * float(c.dt_m.min()), 1),
                            round(1000 * float(c.dt_m.max()), 1)],
            "dz_median_mm": round(1000 * float(np.median(c.dz_m)), 1),
            "dz_range_mm": [round(1000 * float(c.dz_m.min()), 1),
                            round(1000 * float(c.dz_m.max()), 1)],
            "roll_median_pct": round(100 * float(np.median(c.roll)), 3),
            "rms_before_mm": round(1000 * float(np.nanmedian(c.rms_before_m)), 2),
            "rms_after_mm": round(1000 * float(np.nanmedian(c.rms_after_m)), 2)}
    return out
