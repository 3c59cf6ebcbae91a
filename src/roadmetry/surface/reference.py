# SPDX-License-Identifier: BSD-3-Clause
"""Reference surfaces of the pavement, and the deviation (depth) from them.

* ``ransac_plane`` (the drone study): the plane with most points within a distance,
  refined by least squares on its inliers; ``level_rotation`` turns that plane level.
* ``quadric_fit`` (the SfM study): the 2.5D quadric z = a + b x + c y + d x^2 + e x y
  + f y^2 by least squares, with its RMS.
* ``road_reference`` (the default): a surface that follows the road, for long, curved
  and graded roads where one plane fails (as the SfM study found): in the road frame,
  per lane and station window of ``window_m``, z = a + b s + c s^2 + d t, with ``across``
  = "quadratic" (the default) + e t^2 + (f s + g s^2) t (a lane curved across, as a
  parabolic crown is, and a cross slope turning along the window, as through a
  superelevation runoff; f and g from the window's wide fit), fitted with
  Tukey biweights, harder on cells below the fit (so ruts, settlements and objects do
  not pull it: it rests on the intact pavement), the windows
  overlapping by half and blended with triangular weights so the surface is
  continuous. The biweights keep a rut or a small settlement out of the fit, but a
  settlement several metres across fills much of a lane's window and drags the fit
  down into it (by 5-10 mm under bowls 8 m across and 30-50 mm deep: the settlement
  then reads shallower and smaller than it is). ``sunken_cells`` finds such
  depressions in a first deviation map, and a second fit leaves them out
  (``exclude``) in the windows whose first fit lies 2.5 mm or more below their wide
  fit (dragged down; not where the road's own waves, which no window follows, dip
  below the fit); a window left with too few cells for a fit takes the wide fit.
  Those biweights are harder below the fit, so an object covering most of a window (a
  bus 9 m long across most of its lane) would carry the fit onto its roof, and the road
  around it would read as a depression metres deep: ``tall_cells`` finds such objects
  first, by a morphological top-hat (the height above the grey opening by a
  ``size_m`` square, wider than any vehicle: an opening leaves a plane, a grade or a
  crossfall as they are and removes everything narrower than the square that stands
  on them).

Deviation = height - reference, signed (negative below: a rut or settlement), as a
signed cloud-to-mesh distance measured vertically.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from roadmetry.errors import InputError
from roadmetry.surface.deformation import split_along


def ransac_plane(x, y, z, *, distance_m: float = 0.02, iterations: int = 500,
                 seed: int = 0):
    """(a, b, c) of z = a + b x + c y with most points within ``distance_m``, refined on
    its inliers; and the inlier mask."""
    x, y, z = (np.asarray(v, dtype=float) for v in (x, y, z))
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(z)
    if ok.sum() < 3:
        raise InputError("a plane needs 3 or more valid points")
    xs, ys, zs = x[ok], y[ok], z[ok]
    rng = np.random.default_rng(seed)
    x0, y0 = xs.mean(), ys.mean()
    best, best_n = None, -1
    for _ in range(iterations):
        i = rng.choice(len(xs), 3, replace=False)
        a = np.column_stack([np.ones(3), xs[i] - x0, ys[i] - y0])
        if abs(np.linalg.det(a)) < 1e-9:
            continue
        coef = np.linalg.solve(a, zs[i])
        n = int(np.sum(np.abs(coef[0] + coef[1] * (xs - x0) + coef[2] * (ys - y0) - zs)
                       <= distance_m))
        if n > best_n:
            best, best_n = coef, n
    inl = np.abs(best[0] + best[1] * (xs - x0) + best[2] * (ys - y0) - zs) <= distance_m
    a = np.column_stack([np.ones(inl.sum()), xs[inl] - x0, ys[inl] - y0])
    coef = np.linalg.lstsq(a, zs[inl], rcond=None)[0]
    mask = np.zeros(len(x), dtype=bool)
    mask[np.flatnonzero(ok)[inl]] = True
    return np.array([coef[0] - coef[1] * x0 - coef[2] * y0, coef[1], coef[2]]), mask


def level_rotation(plane) -> np.ndarray:
    """The rotation (3 x 3) that turns the plane z = a + b x + c y level (its normal to z)."""
    n = np.array([-plane[1], -plane[2], 1.0])
    n /= np.linalg.norm(n)
    axis = np.cross(n, [0.0, 0.0, 1.0])
    s = np.linalg.norm(axis)
    if s < 1e-15:
        return np.eye(3)
    axis /= s
    c = n[2]
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def quadric_fit(x, y, z):
    """Coefficients (a, b, c, d, e, f) of the 2.5D quadric and the RMS of its residuals."""
    x, y, z = (np.asarray(v, dtype=float) for v in (x, y, z))
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(z)
    if ok.sum() < 6:
        raise InputError("a quadric needs 6 or more valid points")
    x0, y0 = x[ok].mean(), y[ok].mean()
    u, v = x[ok] - x0, y[ok] - y0
    a = np.column_stack([np.ones_like(u), u, v, u * u, u * v, v * v])
    coef = np.linalg.lstsq(a, z[ok], rcond=None)[0]
    rms = float(np.sqrt(np.mean((a @ coef - z[ok]) ** 2)))
    return (coef, (x0, y0)), rms


def quadric_height(fit, x, y):
    coef, (x0, y0) = fit
    u, v = np.asarray(x) - x0, np.asarray(y) - y0
    return coef[0] + coef[1] * u + coef[2] * v + coef[3] * u * u + coef[4] * u * v \
        + coef[5] * v * v


def _robust_lstsq(a, z, iterations: int = 8, c: float = 4.685, c_below: float = 2.0):
    """Least squares with Tukey biweights, harder on points below the fit (``c_below``):
    deformations sink far more often than they rise, and the reference is meant to
    rest on the intact pavement, not halfway down the ruts."""
    w = np.ones(len(z))
    coef = np.zeros(a.shape[1])
    for _ in range(iterations):
        aw = a * w[:, None]
        coef = np.linalg.lstsq(aw.T @ a + 1e-9 * np.eye(a.shape[1]), aw.T @ z, rcond=None)[0]
        r = z - a @ coef
        scale = 1.4826 * np.median(np.abs(r[w > 0] - np.median(r[w > 0]))) + 5e-4
        u = r / (np.where(r < 0, c_below, c) * scale)
        w = np.where(np.abs(u) < 1, (1 - u * u) ** 2, 0.0)
    return coef, w


def road_reference(z, stations, t_centres, edges, *, window_m: float = 10.0,
                   switch_m: float = 0.015, exclude=None, drag_m: float = 0.0025,
                   fits: dict | None = None, across: str = "quadratic") -> np.ndarray:
    """Reference heights (n_s, n_t) per lane of a grid of heights ``z`` (n_s, n_t).

    ``edges``: (n_s, n_lanes + 1) lane edges per station (right to left); cells outside
    every lane are NaN. See the module docstring. A window short enough to follow the
    road's long undulations can be mostly covered by a large settlement, and its fit
    then rests on the settlement's floor. Each window is therefore also fitted over
    three times its length (centred on it); the wide fit replaces the narrow one where
    the narrow one lies more than ``switch_m`` below the wide one in the window's
    middle (a settlement, not an undulation).

    ``exclude``: (n_s, n_t) cells given no weight (the depressions of a first fit,
    :func:`sunken_cells`), in the windows whose fit with every cell lies more than
    ``drag_m`` below their wide fit in the middle; a window left with too few cells
    takes its wide fit, and rows no fit reaches are NaN. ``fits``: a dict to give every
    call on the same ``z`` and ``edges`` (it keeps their fits with every cell).
    """
    n_s, n_t = z.shape
    fits = {} if fits is None else fits

    def fit(k, inside, a, b, i0, *, every_cell, turn=None):
        # a fit with every cell, or one with no excluded cell in its rows, is the same in
        # every call on this grid: kept in ``fits``, so a second fit refits only the
        # windows around the excluded cells
        a, b = max(0, a), min(n_s, b)
        e = None if turn is None else tuple(float(v) for v in turn[0][5:7])
        if every_cell or not exclude[a:b][inside[a:b]].any():
            key = (k, a, b, i0, e)
            if key not in fits:
                fits[key] = _window_fit(z, stations, t_centres, inside, a, b, stations[i0],
                                        across, turn=e)
            return fits[key]
        return _window_fit(z, stations, t_centres, inside & ~exclude, a, b, stations[i0],
                           across, turn=e)

    def turning(wide):
        # the narrow window's cross slope turns along it as its wide fit's does: a turn
        # fitted over 10 m alone tilts into a settlement several metres across
        return wide if across == "quadratic" and wide is not None else None

    ref = np.zeros((n_s, n_t))
    weight = np.zeros((n_s, n_t))
    ds = float(stations[1] - stations[0]) if n_s > 1 else 1.0
    half = max(1, int(round(window_m / ds / 2)))
    # windows of 2 half rows every half rows, the first and last reaching half a window
    # past the ends, so every row lies in two windows and the road's ends in a window's
    # middle rather than at its extrapolated edge
    starts = list(range(-half, n_s, half))
    for k in range(edges.shape[1] - 1):
        lo, hi = edges[:, k][:, None], edges[:, k + 1][:, None]
        inside = (t_centres[None, :] >= lo) & (t_centres[None, :] < hi)
        for w0 in starts:
            i0, i1 = max(0, w0), min(n_s, w0 + 2 * half)
            if i1 <= i0:
                continue
            rows = slice(i0, i1)
            wide_rows = (i0 - 2 * half, i1 + 2 * half)
            wide = fit(k, inside, *wide_rows, i0, every_cell=exclude is None)
            coef = fit(k, inside, i0, i1, i0, every_cell=exclude is None, turn=turning(wide))
            if exclude is not None and exclude[rows][inside[rows]].any():
                # the cells left out are taken as a depression the fit sank into only
                # where the window's own fit with them lies drag_m below its wide fit (a bowl
                # drags the short window down more than the long one); elsewhere (the
                # road's own waves, which the fit was never meant to follow) the fit
                # with every cell stands
                first_wide = fit(k, inside, *wide_rows, i0, every_cell=True)
                first = fit(k, inside, i0, i1, i0, every_cell=True, turn=turning(first_wide))
                if first is not None and first_wide is not None and \
                        not (_below(first, first_wide, stations, t_centres, inside, i0, i1)
                             > drag_m):
                    coef, wide = first, first_wide
            if coef is None:  # too few cells left in the window itself
                coef = wide
            if coef is None:
                continue
            if wide is not None and coef is not wide and \
                    _below(coef, wide, stations, t_centres, inside, i0, i1) > switch_m:
                coef = wide
            si = stations[rows] - stations[i0]
            full = _at(coef, si[:, None], t_centres[None, :])
            # triangular blending weights along the whole window: 1 in its middle, 0 at its
            # ends (which may lie past the road's)
            u = (np.arange(i0, i1) - w0 + 0.5) / (2 * half)
            wt = np.clip(1 - np.abs(2 * u - 1), 1e-3, None)[:, None] * inside[rows]
            ref[rows] += full * wt
            weight[rows] += wt
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(weight > 0, ref / weight, np.nan)


def _design(s_c, t_c, across: str):
    """Columns of the window's fit: a + b s + c s^2 + d t, and with ``across`` =
    "quadratic" also e t^2 + (f s + g s^2) t (a lane curved across, a cross slope that
    turns along the window, as through a superelevation runoff)."""
    cols = [np.ones_like(s_c), s_c, s_c * s_c, t_c]
    if across == "quadratic":
        cols += [t_c * t_c, s_c * t_c, s_c * s_c * t_c]
    return np.column_stack(cols)


def _window_fit(z, stations, t_centres, inside, i0, i1, origin, across: str = "plane", *,
                turn: tuple[float, float] | None = None):
    """(coefficients about ``origin`` and the cells' mean offset, share of cells given no
    weight, that mean offset) over rows i0..i1 of one lane (the cells ``inside``); None
    with too few cells. ``turn``: with ``across`` = "quadratic", the coefficients of s t
    and s^2 t held at these values (from a longer window about the same origin, which a
    settlement moves far less)."""
    rows = slice(i0, i1)
    sel = inside[rows] & np.isfinite(z[rows])
    if sel.sum() < (12 if across == "plane" else 24):
        return None
    ii, jj = np.nonzero(sel)
    s_c = stations[rows][ii] - origin
    t0 = float(np.mean(t_centres[jj]))
    a = _design(s_c, t_centres[jj] - t0, across)
    zz = z[rows][sel]
    if turn is None:
        coef, w = _robust_lstsq(a, zz)
    else:
        free = [0, 1, 2, 3, 4]
        coef = np.zeros(7)
        coef[5:7] = turn
        coef[free], w = _robust_lstsq(a[:, free], zz - a[:, 5:7] @ coef[5:7])
    return coef, float(np.mean(w == 0)), t0


def _at(fit, s, t):
    """Height of window fit ``fit`` at (s, t) (s about the fit's origin)."""
    coef, _, t0 = fit
    s, t = np.broadcast_arrays(np.asarray(s, dtype=float), np.asarray(t, dtype=float) - t0)
    return _design(s.ravel(), t.ravel(), "plane" if len(coef) == 4 else "quadratic") \
        .dot(coef).reshape(s.shape)


def _below(fit, wide, stations, t_centres, inside, i0, i1) -> float:
    """How far (m) window i0..i1's ``fit`` lies below its ``wide`` fit in the window's
    middle, over the lane's cells there (0 where it has none)."""
    mid = 0.5 * (stations[i1 - 1] - stations[i0])
    tm = t_centres[inside[(i0 + i1) // 2]]
    if not tm.size:
        return 0.0
    return float(np.mean(_at(wide, mid, tm) - _at(fit, mid, tm)))


def sunken_cells(dev, stations, t_centres, *, depth_m: float, core_m: float = 0.010,
                 rut_window_m: float = 20.0, smooth_m: float = 1.0,
                 grow_m: float = 0.5) -> np.ndarray:
    """Cells of a deviation map ``dev`` (n_s, n_t; NaN: no height) in a local depression:
    the local part of the deviation (less its running median along the road over
    ``rut_window_m``, which holds the ruts: a rut is the pavement's own shape along a
    wheel path, and a reference without the wheel paths would have little left) averaged
    over ``smooth_m`` x ``smooth_m`` (NaN ignored; the noise of single cells must not
    decide) deeper than ``depth_m``, in connected areas that reach ``core_m`` deep
    somewhere (a depression, not one of the road's own shallow dips), grown by
    ``grow_m`` (the bowl's shallow rim)."""

    dev = np.asarray(dev, dtype=float)
    if dev.shape[0] < 2 or dev.shape[1] < 2:
        return np.zeros(dev.shape, dtype=bool)
    _, local = split_along(dev, stations, window_m=rut_window_m)
    ds = float(stations[1] - stations[0])
    dt = float(t_centres[1] - t_centres[0])
    size = (max(1, int(round(smooth_m / ds))), max(1, int(round(smooth_m / dt))))
    ok = np.isfinite(local)
    total = ndimage.uniform_filter(np.where(ok, local, 0.0), size=size, mode="constant")
    count = ndimage.uniform_filter(ok.astype(float), size=size, mode="constant")
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0.25, total / count, np.nan)
    level = np.nan_to_num(mean, nan=0.0)
    deep = level < -depth_m
    if not deep.any():
        return deep
    labels, n = ndimage.label(deep)
    lowest = ndimage.minimum(level, labels, index=np.arange(1, n + 1))
    deep = np.isin(labels, 1 + np.flatnonzero(np.asarray(lowest) <= -core_m))
    if not deep.any() or grow_m <= 0:
        return deep
    # grown by as many cells along each axis as grow_m spans (the cells are not square)
    reach = (2 * int(round(grow_m / ds)) + 1, 2 * int(round(grow_m / dt)) + 1)
    return ndimage.maximum_filter(deep, size=reach, mode="constant")


def tall_cells(z, stations, t_centres, *, height_m: float = 0.3,
               size_m: float = 4.0) -> np.ndarray:
    """Cells of a height grid ``z`` (n_s, n_t; NaN: none) standing more than ``height_m``
    above its grey opening by a ``size_m`` square (the white top-hat): objects narrower
    than the square, whatever the road's grade and crossfall. Give ``z`` with the cells
    off the carriageway NaN (a verge lower than the road would lower the opening at the
    road's edge)."""
    z = np.asarray(z, dtype=float)
    if z.shape[0] < 2 or z.shape[1] < 2:
        return np.zeros(z.shape, dtype=bool)
    ds = float(stations[1] - stations[0])
    dt = float(t_centres[1] - t_centres[0])
    size = (max(1, int(round(size_m / ds))), max(1, int(round(size_m / dt))))
    ok = np.isfinite(z)
    low = ndimage.minimum_filter(np.where(ok, z, np.inf), size=size, mode="constant",
                                 cval=np.inf)
    opened = ndimage.maximum_filter(np.where(np.isfinite(low), low, -np.inf), size=size,
                                    mode="constant", cval=-np.inf)
    with np.errstate(invalid="ignore"):
        return ok & np.isfinite(opened) & (z - opened > height_m)
