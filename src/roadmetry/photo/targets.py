# SPDX-License-Identifier: BSD-3-Clause
"""Ground control targets found in the images: quartered black-and-white squares (two
opposite quarters black, two white), whose centre is the point surveyed.

Detection: around a pixel, the grey levels on a circle inside the target alternate
twice (black, white, black, white), each over a quarter turn, so their second circular
harmonic is large and, centred, the first and the fourth are nil (an edge or the end of a
marking has a large first harmonic; a line across the circle, bright over two short arcs,
a fourth as large as its second). The response at every pixel is the second harmonic's
amplitude less twice the first's and the fourth's,
summed over circles of 0.2 and 0.35 times the target's side (16 points each, read at whole
pixels off an image smoothed over 1 pixel): candidates are its local maxima of at least
``min_contrast`` grey levels whose circles are half bright and half dark. The centre is
first placed at the saddle point of a quadratic fitted to the image (smoothed over 2
pixels) within 4 pixels, then refined to a few hundredths of a pixel as the point about
which the target (a disc of 0.4 times its side) is most nearly point symmetric.

Identification (:func:`observe`): the ground control points are projected into every
image through poses that are roughly placed (the SfM model put on the images' GPS), the
nearest candidate within ``search_m`` of each projection taken (a candidate serving two
points in one image serves neither), each point triangulated from its observations (the
worst dropped until each lies within 1 pixel of the point the others give, or, with two,
both within 3 pixels of theirs), the model fitted onto the points
(a similarity), and the association repeated twice with the tightened projection (within
12 pixels).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter, map_coordinates, maximum_filter, spline_filter

from roadmetry.geometry import similarity
from roadmetry.photo.camera import triangulate

N_RING = 16
RADII = (0.2, 0.35)


def response(grey: np.ndarray, size_px: float) -> np.ndarray:
    """The target response at every pixel of ``grey`` (h, w) for targets ``size_px``
    pixels wide (see the module docstring); -inf where a circle leaves the image."""
    g = gaussian_filter(np.asarray(grey, np.float32), 1.0)
    h, w = g.shape
    out = np.zeros((h, w), np.float32)
    theta = 2 * np.pi * np.arange(N_RING) / N_RING
    rmax = int(np.ceil(RADII[-1] * size_px)) + 1
    if h <= 2 * rmax or w <= 2 * rmax:
        return np.full((h, w), -np.inf, np.float32)
    core = (slice(rmax, h - rmax), slice(rmax, w - rmax))
    for frac in RADII:
        rho = frac * size_px
        du = np.rint(rho * np.cos(theta)).astype(int)
        dv = np.rint(rho * np.sin(theta)).astype(int)
        ring = np.stack([g[rmax + dv[k]:h - rmax + dv[k], rmax + du[k]:w - rmax + du[k]]
                         for k in range(N_RING)])
        a1, a2, a4 = (np.abs(np.tensordot(np.exp(-1j * m * theta).astype(np.complex64), ring,
                                          axes=1)) for m in (1, 2, 4))
        # half the circle bright, half dark: a line or a spot across it is not a target
        bright = (ring > ring.mean(axis=0)).sum(axis=0)
        half = np.abs(bright - N_RING / 2) <= N_RING / 8
        out[core] += np.where(half, (2.0 / N_RING) * (a2 - 2 * (a1 + a4)), -np.inf)
    out[:rmax] = out[-rmax:] = -np.inf
    out[:, :rmax] = out[:, -rmax:] = -np.inf
    return out / len(RADII)


def candidates(grey: np.ndarray, size_px: float, *, min_contrast: float = 50.0,
               roi=None) -> np.ndarray:
    """Candidate target centres (k, 3): u, v (pixel coordinates, centres at .5) and the
    response, strongest first, one per ``size_px`` neighbourhood; ``roi`` (u0, v0, u1, v1)
    limits the search to part of the image."""
    g = np.asarray(grey, np.float32)
    u0 = v0 = 0
    if roi is not None:
        pad = int(np.ceil(RADII[-1] * size_px)) + 6
        u0 = max(0, int(roi[0]) - pad)
        v0 = max(0, int(roi[1]) - pad)
        u1 = min(g.shape[1], int(np.ceil(roi[2])) + pad)
        v1 = min(g.shape[0], int(np.ceil(roi[3])) + pad)
        if u1 - u0 < 8 or v1 - v0 < 8:
            return np.zeros((0, 3))
        g = g[v0:v1, u0:u1]
    r = response(g, size_px)
    peak = (r == maximum_filter(r, size=max(3, int(size_px // 2) | 1))) & (r >= min_contrast)
    vv, uu = np.nonzero(peak)
    order = np.argsort(-r[vv, uu])
    out = []
    for i in order:
        u, v = refine(g, uu[i], vv[i])
        u, v = symmetric_centre(g, u, v, 0.4 * size_px)
        out.append((u + u0, v + v0, float(r[vv[i], uu[i]])))
    return np.array(out, float).reshape(-1, 3)


def refine(grey: np.ndarray, col: int, row: int, half: int = 4) -> tuple[float, float]:
    """Sub-pixel centre near pixel (row, col): the saddle point of a quadratic fitted to
    the image smoothed over 2 pixels within ``half`` pixels; the pixel's centre where
    there is no saddle within 2 pixels."""
    h, w = grey.shape
    r0, r1 = max(0, row - half - 6), min(h, row + half + 7)
    c0, c1 = max(0, col - half - 6), min(w, col + half + 7)
    g = gaussian_filter(np.asarray(grey[r0:r1, c0:c1], float), 2.0)
    i, j = row - r0, col - c0
    if i - half < 0 or j - half < 0 or i + half >= g.shape[0] or j + half >= g.shape[1]:
        return col + 0.5, row + 0.5
    dy, dx = np.mgrid[-half:half + 1, -half:half + 1]
    z = g[i - half:i + half + 1, j - half:j + half + 1].ravel()
    x, y = dx.ravel().astype(float), dy.ravel().astype(float)
    A = np.column_stack([np.ones_like(x), x, y, x * x, x * y, y * y])
    a, b, c, d, e, f = np.linalg.lstsq(A, z, rcond=None)[0]
    H = np.array([[2 * d, e], [e, 2 * f]])
    if np.linalg.det(H) >= 0:  # not a saddle
        return col + 0.5, row + 0.5
    ox, oy = np.linalg.solve(H, [-b, -c])
    if abs(ox) > 2 or abs(oy) > 2:
        return col + 0.5, row + 0.5
    return col + 0.5 + float(ox), row + 0.5 + float(oy)


def symmetric_centre(grey: np.ndarray, u: float, v: float, radius_px: float,
                     iterations: int = 8) -> tuple[float, float]:
    """The centre (u, v) about which the image within ``radius_px`` is most nearly point
    symmetric (a quartered target is: each quarter faces its twin), by Gauss-Newton on
    the differences between the grey levels at c + d and c - d over the disc, read off
    the image smoothed over 1 pixel by cubic splines, with a shading that changes
    linearly across the disc (vignetting: I(c + d) = T(c + d) (1 + q.d)) solved for
    alongside; (u, v) itself where the disc leaves the image or the fit moves by more
    than 3 pixels."""
    h, w = grey.shape
    r = int(radius_px)
    if r < 3 or not (r + 2 <= u <= w - r - 2 and r + 2 <= v <= h - r - 2):
        return u, v
    # the disc and a margin, smoothed, and its gradient, each as cubic-spline coefficients
    # (read between pixels smoothly, so that Gauss-Newton's steps do not jump at them)
    i0, j0 = max(0, int(v) - r - 8), max(0, int(u) - r - 8)
    g = gaussian_filter(np.asarray(grey[i0:int(v) + r + 9, j0:int(u) + r + 9], float), 1.0)
    gy, gx = np.gradient(g)
    g, gx, gy = (spline_filter(a, order=3) for a in (g, gx, gy))
    u, v = u - j0, v - i0
    dy, dx = np.mgrid[-r:r + 1, -r:r + 1]
    keep = (dx * dx + dy * dy <= radius_px ** 2) & ((dy > 0) | ((dy == 0) & (dx > 0)))
    dx, dy = dx[keep].astype(float), dy[keep].astype(float)
    cu, cv = u - 0.5, v - 0.5  # array coordinates of the pixel-centre convention
    q = np.zeros(2)  # the shading's relative gradient (vignetting), per pixel
    for _ in range(iterations):
        a = np.vstack([cv + dy, cu + dx])
        b = np.vstack([cv - dy, cu - dx])
        ia, ib = (map_coordinates(g, x, order=3, prefilter=False) for x in (a, b))
        shade = q[0] * dx + q[1] * dy
        res = ia - ib - (ia + ib) * shade
        ja, jb = (np.column_stack([map_coordinates(gx, x, order=3, prefilter=False),
                                   map_coordinates(gy, x, order=3, prefilter=False)])
                  for x in (a, b))
        J = np.column_stack([(ja - jb) - (ja + jb) * shade[:, None],
                             -(ia + ib) * dx, -(ia + ib) * dy])
        step = np.linalg.lstsq(J, -res, rcond=None)[0]
        cu, cv = cu + step[0], cv + step[1]
        q = q + step[2:]
        if abs(cu + 0.5 - u) > 3 or abs(cv + 0.5 - v) > 3:
            return u + j0, v + i0
        if np.hypot(step[0], step[1]) < 1e-3:
            break
    return float(cu + 0.5 + j0), float(cv + 0.5 + i0)


def observe(cams, greys, gcps: dict, *, size_m: float, search_m: float = 2.0,
            min_contrast: float = 50.0, ground_z: float | None = None):
    """Observations (image name, GCP name, u, v) of the ground control ``gcps`` (name ->
    xyz) in the images (``greys``: grey arrays, in the order of ``cams``) through roughly
    placed cameras ``cams`` (see the module docstring), and the similarity (s, R, t) that
    carried ``cams`` onto the ground control (None when fewer than three points were
    found)."""
    names = list(gcps)
    P = np.array([gcps[n] for n in names])
    z = float(np.median(P[:, 2])) if ground_z is None else ground_z
    cache: dict[tuple[int, str], np.ndarray] = {}
    work = list(cams)
    total = (1.0, np.eye(3), np.zeros(3))
    obs: list[tuple[int, str, float, float]] = []
    for it in range(3):
        tol_px = None if it == 0 else 12.0
        obs = []
        for q, cam in enumerate(work):
            gsd = cam.gsd_mm(z) / 1000.0
            size_px = size_m / gsd
            uv, depth = cam.project(P)
            reach = (search_m / gsd) if tol_px is None else tol_px
            for k, n in enumerate(names):
                u, v = uv[k]
                if depth[k] <= 0 or not (-reach < u < cam.width + reach
                                         and -reach < v < cam.height + reach):
                    continue
                key = (q, n)
                if key not in cache:
                    # searched in the first round's wide window only
                    cache[key] = candidates(greys[q], size_px, min_contrast=min_contrast,
                                            roi=(u - reach, v - reach, u + reach, v + reach)) \
                        if it == 0 else np.zeros((0, 3))
                found = cache[key]
                if not len(found):
                    continue
                d = np.hypot(found[:, 0] - u, found[:, 1] - v)
                m = int(np.argmin(d))
                if d[m] <= reach:
                    obs.append((q, n, float(found[m, 0]), float(found[m, 1])))
        # one candidate serves one point per image
        seen: dict[tuple[int, float, float], int] = {}
        for o in obs:
            seen[(o[0], o[2], o[3])] = seen.get((o[0], o[2], o[3]), 0) + 1
        obs = [o for o in obs if seen[(o[0], o[2], o[3])] == 1]
        tri = {}
        for n in names:
            X, keep = consistent_point(work, [o for o in obs if o[1] == n])
            obs = [o for o in obs if o[1] != n or o in keep]
            if X is not None:
                tri[n] = X
        if len(tri) < 3:
            return [(cams[o[0]].name, o[1], o[2], o[3]) for o in obs], None
        s, R, t = similarity(np.array(list(tri.values())), np.array([gcps[n] for n in tri]))
        work = [c.with_pose(c.R @ R.T, s * R @ c.C + t) for c in work]
        s0, R0, t0 = total
        total = (s * s0, R @ R0, s * R @ t0 + t)
    return [(cams[o[0]].name, o[1], o[2], o[3]) for o in obs], total


def consistent_point(cams, mine, max_px: float = 3.0, loo_px: float = 1.0):
    """(point, observations): the point triangulated from the observations ``mine`` of
    one GCP, the worst dropped one by one (a candidate taken for the wrong target, a
    marking, a target half hidden) until every one lies within ``loo_px`` of the point
    triangulated from the others (three or more observations), or within ``max_px`` of
    the point from both (two); (None, []) under two. Judged against the others alone, a
    bad observation cannot pull the point towards itself: one 4.7 px off among four
    reprojects within 3 px of their common point, and moves it 10 cm in height. The
    errors do not depend on where the cameras are placed (a similarity of all of them
    moves the point with them)."""
    def err(X, o):
        return float(np.hypot(*(cams[o[0]].project(X[None])[0][0] - (o[2], o[3]))))

    def point(obs):
        return triangulate([cams[o[0]] for o in obs], [(o[2], o[3]) for o in obs])

    mine = list(mine)
    while len(mine) >= 2:
        X = point(mine)
        if len(mine) >= 3:
            e = [err(point(mine[:k] + mine[k + 1:]), o) for k, o in enumerate(mine)]
            limit = loo_px
        else:
            e = [err(X, o) for o in mine]
            limit = max_px
        worst = int(np.argmax(e))
        if e[worst] <= limit:
            return X, mine
        mine.pop(worst)
    return None, []
