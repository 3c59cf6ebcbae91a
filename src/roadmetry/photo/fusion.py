# SPDX-License-Identifier: BSD-3-Clause
"""Depth maps to one cloud: cross-view height consistency, then one point per cell.

Each depth map's pixels become world points (its ray cut at its height). A point is kept
where at least ``min_views`` of the other maps that see it (it projects inside them; all
of them where fewer see it) found a height within ``tolerance_m`` at that pixel: a match
that holds across views is the pavement; a vehicle that moved between exposures, a
reflection or a wrong winner does not agree with its neighbours. The kept points are then pooled per
``resolution_m`` cell in plan (de-duplication): one point per cell at the mean of its
points' positions, heights and colours, each weighted by the sharpness of its match
(the curvature of the photo-consistency at the winning surface: a wide baseline and a
crisp texture give a sharp peak and a precise height, a short baseline a flat one);
the cell's count is kept as the number of views and pixels behind it.
"""

from __future__ import annotations

import numba
import numpy as np


def map_points(dm, image=None):
    """World points (n, 3), their pixels (n, 2), colours (n, 3) and fusion weights (n,)
    of a depth map."""
    cam = dm.camera
    h, w = dm.z.shape
    vv, uu = np.nonzero(np.isfinite(dm.z))
    d = cam.rays(np.column_stack([uu + 0.5, vv + 0.5]))
    z = dm.z[vv, uu].astype(float)
    lam = (z - cam.C[2]) / d[:, 2]
    X = cam.C + lam[:, None] * d
    rgb = np.asarray(image)[vv, uu, :3] if image is not None and np.ndim(image) == 3 \
        else np.zeros((len(z), 3), np.uint8)
    return X, np.column_stack([uu, vv]), rgb, dm.weight()[vv, uu].astype(float)


@numba.njit(parallel=True, cache=True)
def _agree(X, P, fx, fy, cx, cy, k1, k2, zmap, tol, count, seen):
    n = X.shape[0]
    h, w = zmap.shape
    for i in numba.prange(n):
        xc = P[0, 0] * X[i, 0] + P[0, 1] * X[i, 1] + P[0, 2] * X[i, 2] + P[0, 3]
        yc = P[1, 0] * X[i, 0] + P[1, 1] * X[i, 1] + P[1, 2] * X[i, 2] + P[1, 3]
        zc = P[2, 0] * X[i, 0] + P[2, 1] * X[i, 1] + P[2, 2] * X[i, 2] + P[2, 3]
        if zc <= 0:
            continue
        x, y = xc / zc, yc / zc
        if k1 != 0.0 or k2 != 0.0:
            r2 = x * x + y * y
            f = 1 + k1 * r2 + k2 * r2 * r2
            x, y = x * f, y * f
        u = int(np.floor(fx * x + cx))
        v = int(np.floor(fy * y + cy))
        if u < 0 or v < 0 or u >= w or v >= h:
            continue
        seen[i] += 1
        zj = zmap[v, u]
        if zj == zj and abs(zj - X[i, 2]) <= tol:
            count[i] += 1


def consistent(points, others, *, tolerance_m: float = 0.01):
    """(agreeing views, views that see each point) of world points against depth maps."""
    count = np.zeros(len(points), np.int64)
    seen = np.zeros(len(points), np.int64)
    X = np.ascontiguousarray(points, dtype=np.float64)
    for dm in others:
        c = dm.camera
        P = np.hstack([c.R, c.t[:, None]])
        _agree(X, P, c.fx, c.fy, c.cx, c.cy, c.k1, c.k2, dm.z, tolerance_m, count, seen)
    return count, seen


class CellPool:
    """Weighted running sums per plan cell of ``resolution_m`` (x, y, z, r, g, b, weight,
    count)."""

    def __init__(self, resolution_m: float):
        self.res = float(resolution_m)
        self.keys: list[np.ndarray] = []
        self.sums: list[np.ndarray] = []
        self.origin = None

    def add(self, X, rgb, weight=None):
        if len(X) == 0:
            return
        w = np.ones(len(X)) if weight is None else np.asarray(weight, float)
        if self.origin is None:
            self.origin = np.floor(X[0, :2] / self.res) * self.res - 1e5 * self.res
        ij = np.floor((X[:, :2] - self.origin) / self.res).astype(np.int64)
        key = ij[:, 0] * 10_000_000 + ij[:, 1]
        vals = np.column_stack([(X - np.r_[self.origin, 0.0]) * w[:, None],
                                rgb.astype(float) * w[:, None], w, np.ones(len(X))])
        self._reduce(key, vals)
        if sum(len(k) for k in self.keys) > 20_000_000:
            self._compact()

    def _reduce(self, key, vals):
        u, inv = np.unique(key, return_inverse=True)
        out = np.zeros((len(u), vals.shape[1]))
        np.add.at(out, inv, vals)
        self.keys.append(u)
        self.sums.append(out)

    def _compact(self):
        key, vals = np.concatenate(self.keys), np.concatenate(self.sums)
        self.keys, self.sums = [], []
        self._reduce(key, vals)

    def points(self):
        """(xyz (n, 3), rgb (n, 3) uint8, count (n,)) of the pooled cells."""
        if not self.keys:
            return np.zeros((0, 3)), np.zeros((0, 3), np.uint8), np.zeros(0, np.int64)
        self._compact()
        s = self.sums[0]
        w, n = s[:, 6], s[:, 7]
        good = w > 0
        s, w, n = s[good], w[good], n[good]
        xyz = s[:, :3] / w[:, None] + np.r_[self.origin, 0.0]
        rgb = np.clip(s[:, 3:6] / w[:, None], 0, 255).round().astype(np.uint8)
        return xyz, rgb, n.astype(np.int64)
