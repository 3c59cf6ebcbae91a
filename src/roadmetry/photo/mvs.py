# SPDX-License-Identifier: BSD-3-Clause
"""Plane-sweep multi-view stereo over road-parallel surfaces (the classical core of
MVSNet's cost volume), on the CPU with numba (or batched in torch, on a GPU:
:mod:`roadmetry.photo.mvs_torch`).

For a reference image and its neighbours, every pixel's ray is cut by the surfaces
``z = base(x, y) + delta_k`` (``base`` the pavement's level under each pixel from a
coarse sweep, ``delta_k`` evenly spaced over ``+-band_m``: the sweep's "planes", parallel
to the road rather than to the image). Each neighbour image is warped onto the reference through
those surfaces (bilinear), and the photo-consistency of each hypothesis is the
normalised cross-correlation (NCC) of a ``window`` x ``window`` patch, computed with box
filters; the costs of the ``best_of`` best neighbours are averaged (a vehicle or a
shadow in one view does not spoil the others). The volume is aggregated by one more box
filter of ``aggregate`` pixels per surface, the winner taken per pixel and refined
between surfaces by a parabola through its neighbours' scores. Confidence is the
winning score; winners on the band's first or last surface are rejected (the truth lies
outside: a vehicle, a wall), and so are pixels whose window has less texture than
``min_texture`` grey levels (standard deviation: a uniform patch of paint matches
anywhere).

The base comes from a coarse sweep of the images shrunk four times each way (48 surfaces
over +-0.3 m around a plane fitted to support points under the image, such as ground
control, or over +-1.5 m around a height guess): its confident heights averaged over
about 0.5 m (a vehicle's left out), so that the fine band need only hold what the
pavement does within half a metre (ruts, a settlement's wall, the crown), not the
crown and grade of the whole image.

That band is itself swept coarse to fine (``guide=2``, the default; the cascade of the
learned MVS networks after MVSNet): every second surface on the images shrunk twice each
way, then at full size only the surfaces within ``+-guide_band_m`` (1.5 cm) of those
heights, at the full sweep's step. On the rendered surveys it keeps the heights of the
sweep over every surface at full size in less than half the time (tests/photo/test_photo.py,
bench/RESULTS.md).

The estimator is pluggable: :data:`ESTIMATORS` maps a name to a function with
:func:`sweep`'s signature returning a :class:`DepthMap`.

Memory: the volume is never held; per pixel only the running best score, its surface
and the scores either side of it are kept (five float arrays of the image size).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial

import numba
import numpy as np
from scipy.ndimage import map_coordinates, median_filter, uniform_filter, zoom

from roadmetry.errors import ConfigError
from roadmetry.photo.flight import footprint
from roadmetry.photo.planes import winner


@dataclass
class DepthMap:
    """Heights (world z, m), NaN where rejected, and per-pixel confidence (NCC), with
    the base plane (a, b, c: z = a + b x + c y) and the surfaces' offsets."""

    z: np.ndarray
    confidence: np.ndarray
    base: tuple[float, float, float]
    deltas_m: np.ndarray
    camera: object
    sharpness: np.ndarray | None = None  # the score's curvature at the winner, 1/m^2

    def weight(self):
        """Per-pixel weights for fusion: the curvature of the score at the winner (a sharp
        peak fixes the height better; a short baseline gives a flat one)."""
        if self.sharpness is None:
            return np.ones(self.z.shape, np.float32)
        return np.clip(self.sharpness, 0.0, None)


def grey(image) -> np.ndarray:
    """float32 luminance of an RGB (h, w, 3) or grey (h, w) uint8 image."""
    a = np.asarray(image, dtype=np.float32)
    if a.ndim == 3:
        a = a[..., :3] @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    return np.ascontiguousarray(a)


def base_plane(points, *, iterations: int = 5):
    """(a, b, c) of z = a + b x + c y fitted to points (n, 3) by least squares with
    iterated 3-sigma rejection; None with fewer than 3 points."""
    p = np.asarray(points, float)
    if len(p) < 3:
        return None
    keep = np.ones(len(p), bool)
    coef = None
    for _ in range(iterations):
        a = np.column_stack([np.ones(keep.sum()), p[keep, 0], p[keep, 1]])
        coef = np.linalg.lstsq(a, p[keep, 2], rcond=None)[0]
        r = p[:, 2] - (coef[0] + coef[1] * p[:, 0] + coef[2] * p[:, 1])
        sd = 1.4826 * np.median(np.abs(r[keep])) + 1e-4
        new = np.abs(r) < 3 * sd
        if new.sum() < 3 or (new == keep).all():
            break
        keep = new
    return tuple(float(v) for v in coef)


@numba.njit(parallel=True, cache=True)
def window_means(a, r, out):
    """Mean of ``a`` (k, h, w) over (2r+1)^2 windows clipped at the borders, per layer:
    running sums along rows, then down blocks of columns (read row by row), each in
    parallel."""
    k, h, w = a.shape
    tmp = np.empty((k, h, w), np.float32)
    for q in numba.prange(k * h):
        c, i = q // h, q % h
        acc = 0.0
        for j in range(min(r, w)):
            acc += a[c, i, j]
        for j in range(w):
            if j + r < w:
                acc += a[c, i, j + r]
            if j - r - 1 >= 0:
                acc -= a[c, i, j - r - 1]
            tmp[c, i, j] = acc / (min(w, j + r + 1) - max(0, j - r))
    block = 64
    nb = (w + block - 1) // block
    for q in numba.prange(k * nb):
        c, b = q // nb, q % nb
        j0 = b * block
        m = min(w, j0 + block) - j0
        acc = np.zeros(block)
        for i in range(min(r, h)):
            for p in range(m):
                acc[p] += tmp[c, i, j0 + p]
        for i in range(h):
            if i + r < h:
                for p in range(m):
                    acc[p] += tmp[c, i + r, j0 + p]
            if i - r - 1 >= 0:
                for p in range(m):
                    acc[p] -= tmp[c, i - r - 1, j0 + p]
            n = min(h, i + r + 1) - max(0, i - r)
            for p in range(m):
                out[c, i, j0 + p] = acc[p] / n


@numba.njit(cache=True)
def _sample(rays, C, base, delta, P, k1, k2, cx, cy, fx, fy, img, margin, i, j):
    """The neighbour's grey value where reference ray (i, j) meets z = base[i, j] + delta,
    and whether that lies ``margin`` pixels or more inside the neighbour."""
    nh, nw = img.shape
    dx, dy, dz = rays[i, j, 0], rays[i, j, 1], rays[i, j, 2]
    lam = (base[i, j] + delta - C[2]) / dz
    X = C[0] + lam * dx
    Y = C[1] + lam * dy
    Z = C[2] + lam * dz
    xc = P[0, 0] * X + P[0, 1] * Y + P[0, 2] * Z + P[0, 3]
    yc = P[1, 0] * X + P[1, 1] * Y + P[1, 2] * Z + P[1, 3]
    zc = P[2, 0] * X + P[2, 1] * Y + P[2, 2] * Z + P[2, 3]
    if zc <= 0:
        return 0.0, False
    x, y = xc / zc, yc / zc
    if k1 != 0.0 or k2 != 0.0:
        r2 = x * x + y * y
        f = 1 + k1 * r2 + k2 * r2 * r2
        x, y = x * f, y * f
    u = fx * x + cx - 0.5  # pixel centres at .5
    v = fy * y + cy - 0.5
    if u < 0 or v < 0 or u > nw - 1.001 or v > nh - 1.001:
        return 0.0, False
    iu, iv = int(u), int(v)
    fu, fv = u - iu, v - iv
    val = ((1 - fu) * (1 - fv) * img[iv, iu] + fu * (1 - fv) * img[iv, iu + 1]
           + (1 - fu) * fv * img[iv + 1, iu] + fu * fv * img[iv + 1, iu + 1])
    inside = u >= margin and v >= margin and u <= nw - 1 - margin and v <= nh - 1 - margin
    return val, inside


@numba.njit(parallel=True, cache=True)
def _ncc_plane(rays, C, base, delta, P, k1, k2, cx, cy, fx, fy, img, ref, mi, vi, r, tmp,
               inside, out):
    """NCC per reference pixel of its (2r+1)^2 window against the neighbour warped
    through z = base + delta (see the module docstring); -1 where the window does not
    lie wholly inside the neighbour. Row pass (warp and running sums of the sample, its
    square and its product with ``ref``), then column pass over blocks of columns
    (running sums down each column, memory read row by row, and the NCC)."""
    h, w = ref.shape
    for i in numba.prange(h):
        row = np.empty((3, w), np.float32)
        for j in range(w):
            val, ok = _sample(rays, C, base, delta, P, k1, k2, cx, cy, fx, fy, img, r + 1, i,
                              j)
            row[0, j] = val
            row[1, j] = val * val
            row[2, j] = val * ref[i, j]
            inside[i, j] = ok
        for c in range(3):
            acc = 0.0
            for j in range(min(r, w)):
                acc += row[c, j]
            for j in range(w):
                if j + r < w:
                    acc += row[c, j + r]
                if j - r - 1 >= 0:
                    acc -= row[c, j - r - 1]
                tmp[c, i, j] = acc / (min(w, j + r + 1) - max(0, j - r))
    block = 64
    nb = (w + block - 1) // block
    for b in numba.prange(nb):
        j0 = b * block
        j1 = min(w, j0 + block)
        m = j1 - j0
        a = np.zeros((3, block))
        for i in range(min(r, h)):
            for c in range(3):
                for q in range(m):
                    a[c, q] += tmp[c, i, j0 + q]
        for i in range(h):
            n = min(h, i + r + 1) - max(0, i - r)
            for c in range(3):
                if i + r < h:
                    for q in range(m):
                        a[c, q] += tmp[c, i + r, j0 + q]
                if i - r - 1 >= 0:
                    for q in range(m):
                        a[c, q] -= tmp[c, i - r - 1, j0 + q]
            for q in range(m):
                j = j0 + q
                if not inside[i, j]:
                    out[i, j] = -1.0
                    continue
                mw = a[0, q] / n
                vw = a[1, q] / n - mw * mw
                cov = a[2, q] / n - mi[i, j] * mw
                d = vi[i, j] * vw
                out[i, j] = cov / np.sqrt(d) if d > 1e-6 else -1.0


@numba.njit(parallel=True, cache=True)
def mean_of_best(scores, k, out):
    """Mean of the k largest of scores (n, h, w) per pixel."""
    n, h, w = scores.shape
    for i in numba.prange(h):
        top = np.empty(k, np.float32)
        for j in range(w):
            m = 0
            for q in range(n):  # insertion into the k largest, kept in descending order
                v = scores[q, i, j]
                if m < k:
                    p = m
                    m += 1
                elif v > top[k - 1]:
                    p = k - 1
                else:
                    continue
                while p > 0 and top[p - 1] < v:
                    top[p] = top[p - 1]
                    p -= 1
                top[p] = v
            s = 0.0
            for q in range(k):
                s += top[q]
            out[i, j] = s / k


@numba.njit(parallel=True, cache=True)
def _track(score, k, best, best_k, prev, minus, plus):
    h, w = score.shape
    for i in numba.prange(h):
        for j in range(w):
            s = score[i, j]
            if s > best[i, j]:
                best[i, j] = s
                best_k[i, j] = k
                minus[i, j] = prev[i, j]
                plus[i, j] = np.nan
            elif best_k[i, j] == k - 1:
                plus[i, j] = s
            prev[i, j] = s


def neighbours(cameras, ref: int, *, count: int = 4, ground_z: float | None = None,
               min_overlap: float = 0.3, need: int = 2) -> list[int]:
    """Up to ``count`` cameras to pair with ``ref``, among those whose footprint overlaps
    its own by ``min_overlap`` or more: chosen one by one to cover the most of the
    reference's footprint (a 16 x 12 grid of its points on the pavement) that fewer than
    ``need`` chosen ones see yet, ties broken by overlap times baseline (a wide baseline
    fixes heights better). Every part of the image thus gets ``need`` neighbours where
    the flight allows, not only the part the widest pairs share."""
    c0 = cameras[ref]
    z = ground_z if ground_z is not None else c0.C[2] - 15.0
    f0 = footprint(c0, z)
    gu, gv = np.meshgrid((np.arange(16) + 0.5) * c0.width / 16,
                         (np.arange(12) + 0.5) * c0.height / 12)
    pts = c0.ground_points(np.column_stack([gu.ravel(), gv.ravel()]), z)
    cand, sees, rank = [], [], []
    for k, c in enumerate(cameras):
        if k == ref or np.hypot(*(c.C[:2] - c0.C[:2])) > 2 * np.sqrt(f0.area) + 1:
            continue
        ov = f0.intersection(footprint(c, z)).area / f0.area
        if ov < min_overlap:
            continue
        uv, depth = c.project(pts)
        sees.append((depth > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < c.width) & (uv[:, 1] >= 0)
                    & (uv[:, 1] < c.height))
        cand.append(k)
        rank.append(ov * np.linalg.norm(c.C - c0.C))
    chosen: list[int] = []
    cover = np.zeros(len(pts), int)
    rank = np.asarray(rank)
    left = list(range(len(cand)))
    while left and len(chosen) < count:
        gain = np.array([np.sum(sees[q] & (cover < need)) for q in left])
        score = gain + rank[left] / (rank.max() + 1e-9) * 0.5
        q = left[int(np.argmax(score))]
        chosen.append(cand[q])
        cover += sees[q]
        left.remove(q)
    return chosen


def sweep(ref_cam, ref_img, cams, imgs, *, base=None, z_guess=None, band_m: float = 0.06,
          planes: int = 64, window: int = 7, aggregate: int = 9, best_of: int = 2,
          min_confidence: float = 0.5, min_texture: float = 3.0, coarse_band_m: float = 1.5,
          coarse_planes: int = 48, guide: int = 2, guide_band_m: float = 0.015,
          backend: str = "numba", device: str = "cpu") -> DepthMap:
    """Depth (height) map of ``ref_img`` seen from ``ref_cam`` against neighbour cameras
    and grey images (see the module docstring). ``base``: (a, b, c) of the pavement's
    plane under the image; None: a coarse sweep over ``+-coarse_band_m`` around
    ``z_guess`` (required then) finds it. ``guide`` > 1: the band is first swept on the
    images shrunk ``guide`` times each way (half the surfaces), and the full-size sweep
    then spans only ``+-guide_band_m`` around those heights, at the same step
    (:func:`_guided_base`). ``backend``: ``numba`` (CPU) or ``torch``
    (:mod:`roadmetry.photo.mvs_torch`, on ``device``: the same maths batched, for a
    GPU)."""
    if backend == "torch":
        from roadmetry.photo.mvs_torch import device_of, sweep_volume

        device_of(device)
        sweeper = partial(sweep_volume, device=device)
    elif backend == "numba":
        if device != "cpu":
            raise ConfigError(f"the numba backend runs on the CPU, not on {device}; use the "
                              "torch backend (photo.backend: torch) for a GPU")
        sweeper = sweep_planes
    else:
        raise ConfigError(f"sweep backend {backend!r}: use numba or torch")
    if not cams:
        raise ConfigError(f"image {ref_cam.name}: no neighbour overlaps it; fly with more "
                          "overlap (75 % forward, 60 % side)")
    if planes < 3:
        raise ConfigError("a sweep needs at least 3 planes")
    ref = grey(ref_img)
    nimg = [grey(im) for im in imgs]
    rays = pixel_rays(ref_cam, *ref.shape)
    if base is None and z_guess is None:
        raise ConfigError(f"image {ref_cam.name}: give a base plane or a height guess")
    # the coarse sweep: around the given plane (+-0.3 m), else around the guess
    base_map, plane = _coarse_base(ref_cam, ref, cams, nimg,
                                   (float(z_guess), 0.0, 0.0) if base is None else base,
                                   coarse_band_m if base is None else 0.3, coarse_planes,
                                   best_of, min_confidence, sweeper)
    deltas = np.linspace(-band_m, band_m, planes)
    if guide > 1 and guide_band_m < band_m:
        coarse = np.linspace(-band_m, band_m, max(3, (planes - 1) // guide + 1))
        base_map = _guided_base(ref_cam, ref, cams, nimg, base_map, guide, coarse, window,
                                aggregate, best_of, min_confidence, min_texture, sweeper)
        step = float(deltas[1] - deltas[0])
        half = max(1, int(round(guide_band_m / step)))
        deltas = step * np.arange(-half, half + 1)
    z, conf, sharp, texture = sweeper(ref_cam, ref, rays, cams, nimg, base_map, deltas,
                                      window, aggregate, best_of)
    z = np.where((conf >= min_confidence) & (texture >= min_texture), z, np.nan)
    return DepthMap(z.astype(np.float32), conf.astype(np.float32), plane, deltas, ref_cam,
                    sharp.astype(np.float32))


def _plane_heights(plane, C, rays):
    """Height where each ray meets the plane z = a + b x + c y."""
    a, b, c = plane
    lam = (a + b * C[0] + c * C[1] - C[2]) / (rays[..., 2] - b * rays[..., 0]
                                              - c * rays[..., 1])
    return C[2] + lam * rays[..., 2]


def _coarse_base(ref_cam, ref, cams, nimg, centre, band_m, planes, best_of, min_confidence,
                 sweeper=None):
    """(base heights per pixel, plane) from a sweep of the images shrunk COARSE_FACTOR
    times over +-band_m around the plane ``centre`` (a, b, c): its confident heights
    averaged over about 0.5 m, the plane fitted to them where there are too few,
    enlarged to the image."""
    f = COARSE_FACTOR
    small = [scaled(c, f) for c in cams]
    sref, sr, srays = _shrunk_view(ref_cam, ref, f)
    hh, ww = sr.shape
    around = _plane_heights(centre, sref.C, srays)
    z, conf, _, _ = (sweeper or sweep_planes)(sref, sr, srays, small, [shrink(im, f) for im in nimg],
                                        around, np.linspace(-band_m, band_m, planes), 5, 3,
                                        best_of)
    good = np.isfinite(z) & (conf >= min_confidence)
    if good.sum() < 50:
        raise ConfigError(f"image {ref_cam.name}: the coarse sweep found no pavement "
                          f"within {band_m:g} m of z = {centre[0]:.2f}; check the camera "
                          "heights (photo.height_m) and the ground control")
    X = sref.C + ((z - sref.C[2]) / srays[..., 2])[..., None] * srays
    pts = np.column_stack([X[good][:, 0], X[good][:, 1], z[good]])
    plane = base_plane(pts[:: max(1, len(pts) // 20000)])
    fill = _plane_heights(plane, sref.C, srays)
    # the local level: the mean over ~0.5 m of the confident heights less than 8 cm off
    # the plane (not a vehicle), where there are enough of them; the plane elsewhere
    ok = good & (np.abs(z - fill) < 0.08)
    gsd = sref.gsd_mm(float(np.median(z[ok]))) / 1000.0 if ok.any() else 0.02
    k = max(3, int(round(0.5 / gsd)) | 1)
    n = uniform_filter(ok.astype(float), k, mode="nearest")
    m = uniform_filter(np.where(ok, z - fill, 0.0), k, mode="nearest")
    with np.errstate(invalid="ignore", divide="ignore"):
        med = np.where(n > 0.25, fill + m / n, fill)
    big = zoom(med, (ref.shape[0] / hh, ref.shape[1] / ww), order=1, mode="nearest")
    out = np.empty(ref.shape)
    out[:big.shape[0], :big.shape[1]] = big[:ref.shape[0], :ref.shape[1]]
    if big.shape[0] < ref.shape[0]:
        out[big.shape[0]:] = out[big.shape[0] - 1]
    if big.shape[1] < ref.shape[1]:
        out[:, big.shape[1]:] = out[:, big.shape[1] - 1:big.shape[1]]
    return out, plane


def _guided_base(ref_cam, ref, cams, nimg, base_map, g, deltas, window, aggregate, best_of,
                 min_confidence, min_texture, sweeper):
    """The base heights per pixel from a sweep of the images shrunk ``g`` times each way
    over ``deltas`` around ``base_map``: its accepted heights' offsets from the base
    (none where it rejected a pixel: a vehicle, a blank patch), through a 5 x 5 median
    (an odd wrong winner does not steer the full-size sweep), interpolated bilinearly
    to every pixel of the image."""
    sref, sr, srays = _shrunk_view(ref_cam, ref, g)
    h, w = ref.shape
    sbase = _blocks(base_map, g).mean(axis=(1, 3))  # float64: heights in the world
    z, conf, _, texture = sweeper(sref, sr, srays, [scaled(c, g) for c in cams],
                                  [shrink(im, g) for im in nimg], sbase, deltas, window,
                                  aggregate, best_of)
    good = np.isfinite(z) & (conf >= min_confidence) & (texture >= min_texture)
    if good.sum() < 50:
        return base_map
    off = median_filter(np.where(good, z - sbase, 0.0), size=5, mode="nearest")
    ii, jj = np.meshgrid((np.arange(h) + 0.5) / g - 0.5, (np.arange(w) + 0.5) / g - 0.5,
                         indexing="ij")
    return base_map + map_coordinates(off, [ii, jj], order=1, mode="nearest")


def pixel_rays(cam, h: int, w: int) -> np.ndarray:
    """(h, w, 3) unit rays in the world through the centres of an image's pixels."""
    uu, vv = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    return np.ascontiguousarray(cam.rays(np.column_stack([uu.ravel(), vv.ravel()]))
                                .reshape(h, w, 3))


def _shrunk_view(cam, img, f: int):
    """(camera, grey image, pixel rays) of ``img`` shrunk ``f`` times each way."""
    small = shrink(img, f)
    sc = scaled(cam, f)
    return sc, small, pixel_rays(sc, *small.shape)


#: The coarse sweep runs on images shrunk by this factor each way.
COARSE_FACTOR = 4


def scaled(camera, f: int):
    """The camera of its image shrunk ``f`` times each way (block means)."""
    return replace(camera, width=camera.width // f, height=camera.height // f,
                   fx=camera.fx / f, fy=camera.fy / f, cx=camera.cx / f, cy=camera.cy / f)


def _blocks(a, f: int) -> np.ndarray:
    """``a`` (h, w, ...) as (h // f, f, w // f, f, ...) blocks of f x f pixels, the last
    rows and columns that do not fill a block dropped."""
    a = np.asarray(a)
    h, w = a.shape[0] // f * f, a.shape[1] // f * f
    return a[:h, :w].reshape(h // f, f, w // f, f, *a.shape[2:])


def shrink(img, f: int):
    return np.ascontiguousarray(_blocks(img, f).mean(axis=(1, 3)), dtype=np.float32)


def shrink_image(img, f: int) -> np.ndarray:
    """An image (h, w) or (h, w, c) shrunk ``f`` times each way by block means, the
    camera of which is :func:`scaled` (the last rows and columns that do not fill a
    block dropped); uint8 stays uint8 (rounded)."""
    a = np.asarray(img)
    if f == 1:
        return a
    m = _blocks(a, f).mean(axis=(1, 3))
    return np.round(m).astype(np.uint8) if a.dtype == np.uint8 else m.astype(np.float32)


def shrink_mask(mask, f: int) -> np.ndarray:
    """A bool mask shrunk like :func:`shrink_image`: a block is True where any of its
    pixels is (a vehicle's edge stays masked)."""
    m = np.asarray(mask, bool)
    return m if f == 1 else _blocks(m, f).any(axis=(1, 3))


def sweep_planes(ref_cam, ref, rays, cams, nimg, base, deltas, window, aggregate, best_of):
    h, w = ref.shape
    r = window // 2
    two = np.empty((2, h, w), np.float32)
    pair = np.stack([ref, ref * ref]).astype(np.float32)
    window_means(pair, r, two)
    mi, vi = two[0].copy(), two[1] - two[0] * two[0]
    best = np.full((h, w), -np.inf, np.float32)
    best_k = np.full((h, w), -1, np.int64)
    prev = np.full((h, w), np.nan, np.float32)
    minus = np.full((h, w), np.nan, np.float32)
    plus = np.full((h, w), np.nan, np.float32)
    tmp = np.empty((3, h, w), np.float32)
    inside = np.empty((h, w), np.bool_)
    scores = np.empty((len(cams), h, w), np.float32)
    combined = np.empty((1, h, w), np.float32)
    agg = np.empty((1, h, w), np.float32)
    C = np.asarray(ref_cam.C, float)
    base_arr = np.ascontiguousarray(base, dtype=np.float64)
    k_best = min(best_of, len(cams))
    for k, delta in enumerate(deltas):
        for q, (cam, img) in enumerate(zip(cams, nimg)):
            P = np.hstack([cam.R, cam.t[:, None]])
            _ncc_plane(rays, C, base_arr, float(delta), P, cam.k1, cam.k2, cam.cx, cam.cy,
                       cam.fx, cam.fy, img, ref, mi, vi, r, tmp, inside, scores[q])
        mean_of_best(scores, k_best, combined[0])
        if aggregate > 1:
            window_means(combined, aggregate // 2, agg)
        else:
            agg[:] = combined
        _track(agg[0], k, best, best_k, prev, minus, plus)
    return winner(best, best_k, minus, plus, deltas, base, vi)


#: Depth estimators by name (a learned model plugs in here with sweep's signature).
ESTIMATORS = {"plane-sweep": sweep}
