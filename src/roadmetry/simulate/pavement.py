# SPDX-License-Identifier: BSD-3-Clause
"""Pavement images with cracks and their pixel-exact truth: what a drone orthophoto or a
downward camera sees of a road patch, seeded.

:func:`render_pavement` draws a patch of the road frame (station s along, offset t across)
at a ground sampling distance: an asphalt texture (:data:`TEXTURES`: a dense mix, an open
coarse mix, a worn ravelled surface, a new dark surface; aggregate grains over
multi-scale noise), the cracks (:class:`roadmetry.simulate.surface.Crack` polylines, as
the simulator's surfaces hold them) each as a dark line whose width wanders between 1 and
10 mm along it, with jitter and short branches, sealed cracks lighter and wider, then the
distractors a crack detector must not take for cracks (lane markings and their wear, oil
stains, patches, sawn joints, manholes, soft shadows of vehicles and trees) and the
lighting (gain, a gradient). Returns the image and masks: ``cracks`` (the pixels whose
centre lies within a crack's width, at least the pixel its centre line crosses) and
``distractors`` (the pixels of each distractor).

>>> img = render_pavement([], s_m=(0, 0.5), t_m=(0, 0.5), gsd_m=0.005, seed=1)
>>> img.image.shape, bool(img.cracks.any())
((100, 100), False)
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy import ndimage

#: Asphalt textures: base grey, grain density (per cm2), grain size (mm), noise amplitude.
TEXTURES = {
    "dense": (0.42, 6.0, 2.0, 0.045),
    "coarse": (0.46, 3.0, 4.5, 0.07),
    "worn": (0.52, 4.0, 3.0, 0.09),
    "new": (0.25, 6.0, 2.0, 0.03),
}


@dataclass
class PavementImage:
    """A rendered patch: ``image`` (grey, 0-1, row 0 at the patch's largest offset t),
    ``cracks`` and ``distractors`` (bool masks), and the patch's frame: the s of column 0's
    left edge, the t of row 0's top edge, the pixel size."""

    image: np.ndarray
    cracks: np.ndarray
    distractors: np.ndarray
    s0_m: float
    t1_m: float
    gsd_m: float
    sealed: np.ndarray | None = None

    def to_pixel(self, s, t):
        """(column, row) of road-frame points (fractional; pixel centres at .5)."""
        return (np.asarray(s) - self.s0_m) / self.gsd_m, (self.t1_m - np.asarray(t)) / self.gsd_m


def _noise(rng, shape, px_m: float, scales_m=(0.003, 0.01, 0.04, 0.2)) -> np.ndarray:
    """Multi-scale noise, unit standard deviation."""
    out = np.zeros(shape)
    for k, sc in enumerate(scales_m):
        f = ndimage.gaussian_filter(rng.normal(0, 1, shape), max(sc / px_m, 0.5))
        out += f / (f.std() + 1e-12) / (1.6 ** k)
    return out / out.std()


def _texture(rng, shape, gsd_m: float, kind: str) -> np.ndarray:
    grey, density, grain_mm, amp = TEXTURES[kind]
    img = grey + amp * _noise(rng, shape, gsd_m)
    # aggregate grains: small bright and dark stones
    n = rng.poisson(density * shape[0] * shape[1] * (gsd_m * 100) ** 2)
    rows, cols = rng.integers(0, shape[0], n), rng.integers(0, shape[1], n)
    grains = np.zeros(shape)
    np.add.at(grains, (rows, cols), rng.normal(0, 1, n))
    img += 0.6 * amp * ndimage.gaussian_filter(grains, max(0.5 * grain_mm / 1000 / gsd_m,
                                                           0.5)) * \
        max(grain_mm / 1000 / gsd_m, 1.0)
    if kind == "worn":  # ravelling: dark pits where stones came out
        pits = ndimage.gaussian_filter(rng.random(shape), 1.5 / max(gsd_m * 1000, 1)) > 0.52
        img[pits] -= 0.12
    return img


@numba.njit(cache=True)
def _stamp(h, w, xs, ys, radii, shade, out_mask, out_cover, out_shade):
    """Discs of ``radii`` (px) at (xs, ys): the mask of pixel centres inside a disc (and
    the pixel each centre falls in), the coverage of each pixel (antialiased), the shade."""
    for k in range(xs.size):
        x, y, r = xs[k], ys[k], radii[k]
        c0 = max(0, int(np.floor(x - r - 1)))
        c1 = min(w - 1, int(np.ceil(x + r + 1)))
        r0 = max(0, int(np.floor(y - r - 1)))
        r1 = min(h - 1, int(np.ceil(y + r + 1)))
        ci, ri = int(np.floor(x)), int(np.floor(y))
        if 0 <= ci < w and 0 <= ri < h:
            out_mask[ri, ci] = True
        for i in range(r0, r1 + 1):
            for j in range(c0, c1 + 1):
                d = np.hypot(j + 0.5 - x, i + 0.5 - y)
                cover = min(1.0, max(0.0, r - d + 0.5))
                if d <= r:
                    out_mask[i, j] = True
                if cover > out_cover[i, j]:
                    out_cover[i, j] = cover
                    out_shade[i, j] = shade[k]


def _crack_points(rng, points, gsd_m: float, width_mm: float):
    """A crack's centre line every half pixel, jittered, with its width (m) wandering
    between 1 and 10 mm."""
    p = np.asarray(points, dtype=float)
    seg = np.hypot(*np.diff(p, axis=0).T)
    along = np.r_[0.0, np.cumsum(seg)]
    if along[-1] <= 0:
        return np.zeros((0, 2)), np.zeros(0)
    u = np.arange(0.0, along[-1], gsd_m / 2)
    s = np.interp(u, along, p[:, 0])
    t = np.interp(u, along, p[:, 1])
    # meander across the line: 1-3 mm over a few centimetres
    d = np.gradient(np.column_stack([s, t]), axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True) + 1e-12
    wob = _smooth_walk(rng, u.size, 0.03 / (gsd_m / 2)) * 0.002
    s, t = s - wob * d[:, 1], t + wob * d[:, 0]
    w = width_mm * (1.0 + 0.45 * _smooth_walk(rng, u.size, 0.05 / (gsd_m / 2)))
    return np.column_stack([s, t]), np.clip(w, 1.0, 10.0) / 1000


def _smooth_walk(rng, n: int, corr: float) -> np.ndarray:
    if n == 0:
        return np.zeros(0)
    v = ndimage.gaussian_filter1d(rng.normal(0, 1, n + 8), max(corr, 1.0), mode="nearest")
    v = v[4:4 + n]
    return (v - v.mean()) / (v.std() + 1e-12)


def _branches(rng, pts, widths, gsd_m: float, rate_per_m: float):
    """Short side cracks leaving a crack at random places (10-60 mm long, thinner)."""
    out = []
    if len(pts) < 4:
        return out
    length = len(pts) * gsd_m / 2
    for _ in range(rng.poisson(rate_per_m * length)):
        k = rng.integers(1, len(pts) - 1)
        d = pts[min(k + 1, len(pts) - 1)] - pts[k - 1]
        ang = np.arctan2(d[1], d[0]) + rng.choice([-1, 1]) * rng.uniform(0.5, 1.2)
        L = rng.uniform(0.01, 0.06)
        end = pts[k] + L * np.array([np.cos(ang), np.sin(ang)])
        out.append(((tuple(pts[k]), tuple(end)), max(1.0, 0.6 * widths[k] * 1000)))
    return out


@dataclass(frozen=True)
class PatchCrack:
    """A crack of a patch: (s, t) points (m) and a width (mm)."""

    points: tuple
    width_mm: float


def patch_cracks(rng, *, s_m, t_m, longitudinal: int = 2, transverse: int = 2,
                 alligator: int = 0, mesh_m: float = 0.15) -> list[PatchCrack]:
    """Cracks for a patch: wandering longitudinal and transverse cracks across it (1-10 mm
    wide) and alligator meshes (jittered cells of ``mesh_m``, 0.4-1 m a side)."""
    s0, s1 = map(float, s_m)
    t0, t1 = map(float, t_m)
    out = []

    def wander(a, b, n, jitter):
        f = np.linspace(0, 1, n)[:, None]
        p = a + (b - a) * f
        d = (b - a) / np.linalg.norm(b - a)
        off = np.cumsum(rng.normal(0, jitter, n))
        off -= np.linspace(off[0], off[-1], n)
        return tuple(map(tuple, p + off[:, None] * np.array([-d[1], d[0]])))

    for _ in range(longitudinal):
        t = rng.uniform(t0, t1)
        a = np.array([rng.uniform(s0 - 0.2, s0 + 0.3 * (s1 - s0)), t])
        b = np.array([rng.uniform(s0 + 0.6 * (s1 - s0), s1 + 0.2), t + rng.normal(0, 0.1)])
        out.append(PatchCrack(wander(a, b, 30, 0.008), float(rng.uniform(1.5, 8))))
    for _ in range(transverse):
        s = rng.uniform(s0, s1)
        a = np.array([s, rng.uniform(t0 - 0.2, t0 + 0.3 * (t1 - t0))])
        b = np.array([s + rng.normal(0, 0.1), rng.uniform(t0 + 0.6 * (t1 - t0), t1 + 0.2)])
        out.append(PatchCrack(wander(a, b, 25, 0.006), float(rng.uniform(1.5, 10))))
    for _ in range(alligator):
        cs, ct = rng.uniform(s0, s1), rng.uniform(t0, t1)
        ns, nt = int(rng.uniform(0.4, 1.0) / mesh_m) + 1, int(rng.uniform(0.4, 1.0) / mesh_m) + 1
        jit = rng.normal(0, 0.2 * mesh_m, (ns, nt, 2))
        nodes = np.stack(np.meshgrid(cs + mesh_m * np.arange(ns), ct + mesh_m * np.arange(nt),
                                     indexing="ij"), axis=-1) + jit
        for i in range(ns):
            out.append(PatchCrack(tuple(map(tuple, nodes[i])), float(rng.uniform(1, 4))))
        for j in range(nt):
            out.append(PatchCrack(tuple(map(tuple, nodes[:, j])), float(rng.uniform(1, 4))))
    return out


def render_pavement(cracks, *, s_m, t_m, gsd_m: float = 0.002, seed: int = 0,
                    texture: str = "dense", light=(1.0, 0.0), sealed_share: float = 0.2,
                    markings=(), stains: int = 0, patches: int = 0, joints: int = 0,
                    manholes: int = 0, shadows: int = 0, branches_per_m: float = 6.0,
                    darkness: float = 0.55) -> PavementImage:
    """The patch s in ``s_m``, t in ``t_m`` (m) at ``gsd_m`` per pixel (see the module's
    text). ``cracks``: objects with ``points`` ((s, t) m) and ``width_mm``; ``light``:
    (gain, gradient across the patch); ``markings``: (t_right, t_left) stripes of paint
    (m); ``stains``, ``patches``, ``joints``, ``manholes``, ``shadows``: how many of each;
    ``sealed_share``: the share of cracks sealed; ``darkness``: how much of the surface's
    brightness an open crack takes."""
    rng = np.random.default_rng(seed)
    s0, s1 = map(float, s_m)
    t0, t1 = map(float, t_m)
    w = int(round((s1 - s0) / gsd_m))
    h = int(round((t1 - t0) / gsd_m))
    img = _texture(rng, (h, w), gsd_m, texture)
    distract = np.zeros((h, w), bool)
    frame = PavementImage(img, np.zeros((h, w), bool), distract, s0, t1, gsd_m)
    rows, cols = np.mgrid[0:h, 0:w]
    ss = s0 + (cols + 0.5) * gsd_m
    tt = t1 - (rows + 0.5) * gsd_m

    # patches (before the cracks: a crack may run into one) and sawn joints
    for _ in range(patches):
        a, b = rng.uniform(s0, s1, 2), rng.uniform(t0, t1, 2)
        m = (ss >= a.min()) & (ss <= a.max()) & (tt >= b.min()) & (tt <= b.max())
        sub = _texture(rng, (h, w), gsd_m, rng.choice([k for k in TEXTURES if k != texture]))
        img[m] = sub[m]
        distract |= m
    for _ in range(joints):  # straight, even, across the patch
        s_j = rng.uniform(s0 + 0.1 * (s1 - s0), s1 - 0.1 * (s1 - s0))
        m = np.abs(ss - s_j) <= rng.uniform(0.003, 0.005)
        img[m] *= 0.55
        distract |= ndimage.binary_dilation(m, iterations=1)

    # paint (a crack runs through it)
    for tr, tl in markings:
        m = (tt >= tr) & (tt <= tl)
        wear = ndimage.gaussian_filter(rng.random((h, w)), 2.0) < 0.47
        paint = m & ~wear
        img[paint] = 0.85 + 0.05 * rng.normal(0, 1, paint.sum())
        distract |= m

    # cracks
    mask = np.zeros((h, w), bool)
    sealed = np.zeros((h, w), bool)
    cover = np.zeros((h, w))
    shade = np.zeros((h, w))
    for c in cracks:
        is_sealed = rng.random() < sealed_share
        pts, widths = _crack_points(rng, c.points, gsd_m, float(getattr(c, "width_mm", 4.0)))
        if not len(pts):
            continue
        pieces = [(pts, widths)]
        for line, wmm in _branches(rng, pts, widths, gsd_m, 0 if is_sealed else
                                   branches_per_m):
            pieces.append(_crack_points(rng, line, gsd_m, wmm))
        for p, wd in pieces:
            x, y = frame.to_pixel(p[:, 0], p[:, 1])
            r = (wd * (2.5 if is_sealed else 1.0)) / 2 / gsd_m
            dark = np.full(x.size, 0.45 * darkness if is_sealed else darkness)
            m = np.zeros((h, w), bool)
            _stamp(h, w, x, y, r, dark, m, cover, shade)
            mask |= m
            if is_sealed:
                sealed |= m
    img *= 1.0 - cover * shade

    # stains, manholes, shadows
    for _ in range(stains):
        cs, ct = rng.uniform(s0, s1), rng.uniform(t0, t1)
        r = rng.uniform(0.03, 0.15)
        blob = ndimage.gaussian_filter(((ss - cs) ** 2 + (tt - ct) ** 2 < r ** 2) * 1.0,
                                       0.01 / gsd_m)
        img *= 1 - 0.35 * blob
        distract |= blob > 0.2
    for _ in range(manholes):
        cs, ct = rng.uniform(s0, s1), rng.uniform(t0, t1)
        rr = np.hypot(ss - cs, tt - ct)
        lid = rr < 0.3
        img[lid] = 0.3 + 0.05 * np.sin(ss[lid] * 400) * np.sin(tt[lid] * 400)
        ring = (rr >= 0.3) & (rr < 0.32)
        img[ring] = 0.2
        distract |= rr < 0.34
    for _ in range(shadows):
        cs, ct = rng.uniform(s0, s1), rng.uniform(t0, t1)
        if rng.random() < 0.5:  # a vehicle's: a soft-edged box
            m = (np.abs(ss - cs) < rng.uniform(0.2, 1.0)) & (np.abs(tt - ct) <
                                                            rng.uniform(0.2, 0.6))
        else:  # a tree's: a lobed blob
            m = ndimage.gaussian_filter(rng.random((h, w)), 0.05 / gsd_m) > 0.5 + \
                0.3 * ((ss - cs) ** 2 + (tt - ct) ** 2 > 0.1)
        soft = ndimage.gaussian_filter(m * 1.0, 0.01 / gsd_m)
        img *= 1 - 0.5 * soft
        distract |= soft > 0.05
    gain, grad = light
    img = img * gain * (1 + grad * (cols / max(w - 1, 1) - 0.5))
    img = np.clip(img + rng.normal(0, 0.01, img.shape), 0, 1).astype(np.float32)
    return PavementImage(img, mask, distract & ~mask, s0, t1, gsd_m, sealed)


def pavement_cloud(cracks, *, s_m, t_m, spacing_m: float = 0.002, seed: int = 0,
                   noise_m: float = 0.0005, **render):
    """A dense cloud of a road patch whose intensity shows its cracks, as a line-scanning
    pavement sensor or a terrestrial scanner records one: points on a grid ``spacing_m``
    apart, each jittered within its cell, with the grey of :func:`render_pavement` (drawn
    at ``spacing_m`` with ``render``'s arguments) at its place (bilinear) as a 16-bit
    intensity, and heights of a level road with ``noise_m`` of noise, the cracks' grooves
    taken out (``depth_mm`` of each, V-shaped across their width). Returns the columns
    (``s``, ``t``, ``z``, ``intensity``) and the rendered patch, whose masks are the
    truth."""
    img = render_pavement(cracks, s_m=s_m, t_m=t_m, gsd_m=spacing_m, seed=seed, **render)
    rng = np.random.default_rng([seed, 7])
    h, w = img.image.shape
    cols, rows = np.meshgrid(np.arange(w), np.arange(h))
    x = cols.ravel() + rng.uniform(0, 1, h * w)   # pixel units, from the patch's corner
    y = rows.ravel() + rng.uniform(0, 1, h * w)
    grey = ndimage.map_coordinates(img.image, [y - 0.5, x - 0.5], order=1, mode="nearest")
    s = img.s0_m + x * spacing_m
    t = img.t1_m - y * spacing_m
    z = rng.normal(0.0, noise_m, s.size)
    for c in cracks:
        if hasattr(c, "height"):
            z += c.height(s, t)
    inten = np.clip(grey * 65535, 0, 65535).astype(np.uint16)
    return {"s": s, "t": t, "z": z, "intensity": inten}, img
