# SPDX-License-Identifier: BSD-3-Clause
"""Rigid and similarity transforms and plan cells, shared by the LiDAR mapper, the
photogrammetry and the cloud comparison."""

from __future__ import annotations

import numpy as np


def umeyama(src: np.ndarray, dst: np.ndarray, *, scale: bool = True):
    """The similarity (s, R, t) minimising |dst - (s R src + t)|^2 (Umeyama 1991), in 3D or
    in plan (points (n, 2))."""
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - mu_s, dst - mu_d
    cov = b.T @ a / len(src)
    u, d, vt = np.linalg.svd(cov)
    sign = np.eye(len(d))
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[-1, -1] = -1
    rot = u @ sign @ vt
    s = float(np.trace(np.diag(d) @ sign) / a.var(axis=0).sum()) if scale else 1.0
    return s, rot, mu_d - s * rot @ mu_s


def similarity(src, dst):
    """(s, R, t) with dst ~ s R src + t (Umeyama, least squares)."""
    return umeyama(np.asarray(src, float), np.asarray(dst, float), scale=True)


def turn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``a`` to ``b`` (Rodrigues)."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


def cell_keys(xy: np.ndarray, cell: float) -> np.ndarray:
    """One integer per ``cell``-square cell of the points (x, y)."""
    ij = np.floor(xy / cell).astype(np.int64)
    ij -= ij.min(axis=0)
    return ij[:, 0] * (ij[:, 1].max() + 1) + ij[:, 1]
