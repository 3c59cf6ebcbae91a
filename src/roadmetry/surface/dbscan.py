# SPDX-License-Identifier: BSD-3-Clause
"""DBSCAN accelerated by a hash grid of cells ``eps`` wide.

The same labels as :class:`sklearn.cluster.DBSCAN` with the Euclidean metric on the
same input: a point is a core point when at least ``min_samples`` points (itself
included) lie within ``eps``; clusters are numbered in the order of their lowest-index
core point; a border point (within ``eps`` of a core point, not core itself) takes the
first cluster, in that order, that reaches it; the rest is noise (-1).

Neighbours are searched only in the 3^d cells around a point's own (d = 2 or 3), so
the work is proportional to the number of neighbour pairs, not to n^2; the counting
pass runs in parallel.
"""

from __future__ import annotations

import numba
import numpy as np


def dbscan(points, eps: float, min_samples: int = 5) -> np.ndarray:
    """Cluster labels (int64, -1 for noise) of ``points`` (n, 2) or (n, 3).

    >>> dbscan(np.array([[0.0, 0], [0.1, 0], [0.2, 0], [5, 5]]), 0.15, 2).tolist()
    [0, 0, 0, -1]
    """
    p = np.ascontiguousarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError("points must be an (n, 2) or (n, 3) array")
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    n = len(p)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    lo = p.min(axis=0)
    dims = np.floor((p.max(axis=0) - lo) / eps).astype(np.int64) + 3
    key = _keys(p, lo, eps, dims)
    order = np.argsort(key, kind="stable")
    sorted_keys = key[order]
    uniq, start, cell_of = np.unique(sorted_keys, return_index=True, return_inverse=True)
    end = np.append(start[1:], n)
    near = _neighbour_cells(uniq, dims)
    ps = p[order]  # points in cell order: neighbours are contiguous in memory
    counts = _count(ps, cell_of, start, end, near, eps * eps)
    core = counts >= min_samples
    labels_sorted = _expand(ps, order, cell_of, start, end, near, eps * eps, core)
    labels = np.empty(n, dtype=np.int64)
    labels[order] = labels_sorted
    return labels


@numba.njit(parallel=True, cache=True)
def _keys(p, lo, eps, dims):
    key = np.empty(p.shape[0], dtype=np.int64)
    for i in numba.prange(p.shape[0]):
        cx = np.int64(np.floor((p[i, 0] - lo[0]) / eps)) + 1
        cy = np.int64(np.floor((p[i, 1] - lo[1]) / eps)) + 1
        cz = np.int64(np.floor((p[i, 2] - lo[2]) / eps)) + 1
        key[i] = (cx * dims[1] + cy) * dims[2] + cz
    return key


@numba.njit(parallel=True, cache=True)
def _neighbour_cells(uniq, dims):
    """For every occupied cell, the occupied cell at each of its 27 offsets (-1: none):
    per offset, the shifted keys are merged with the sorted keys in one linear walk."""
    n = uniq.shape[0]
    out = np.full((n, 27), -1, dtype=np.int64)
    for m in numba.prange(27):
        a, b, d = m // 9 - 1, (m // 3) % 3 - 1, m % 3 - 1
        off = (a * dims[1] + b) * dims[2] + d
        j = 0
        for c in range(n):
            k = uniq[c] + off
            while j < n and uniq[j] < k:
                j += 1
            if j == n:
                break
            if uniq[j] == k:
                out[c, m] = j
    return out


@numba.njit(parallel=True, cache=True)
def _count(ps, cell_of, start, end, near, eps2):
    n = ps.shape[0]
    counts = np.zeros(n, dtype=np.int64)
    for i in numba.prange(n):
        c = 0
        x, y, z = ps[i, 0], ps[i, 1], ps[i, 2]
        for m in range(27):
            cj = near[cell_of[i], m]
            if cj < 0:
                continue
            for j in range(start[cj], end[cj]):
                dx = x - ps[j, 0]
                dy = y - ps[j, 1]
                dz = z - ps[j, 2]
                if dx * dx + dy * dy + dz * dz <= eps2:
                    c += 1
        counts[i] = c
    return counts


@numba.njit(cache=True)
def _expand(ps, order, cell_of, start, end, near, eps2, core):
    # visit seeds in the caller's index order (as scikit-learn does), work in cell order
    n = ps.shape[0]
    labels = np.full(n, -1, dtype=np.int64)
    rank = np.empty(n, dtype=np.int64)  # cell-order position of each original index
    for ii in range(n):
        rank[order[ii]] = ii
    stack = np.empty(n, dtype=np.int64)
    label = 0
    for original in range(n):
        i0 = rank[original]
        if labels[i0] != -1 or not core[i0]:
            continue
        top = 0
        stack[top] = i0
        top += 1
        labels[i0] = label
        while top > 0:
            top -= 1
            i = stack[top]
            if not core[i]:
                continue
            x, y, z = ps[i, 0], ps[i, 1], ps[i, 2]
            for m in range(27):
                cj = near[cell_of[i], m]
                if cj < 0:
                    continue
                for j in range(start[cj], end[cj]):
                    if labels[j] != -1:
                        continue
                    dx = x - ps[j, 0]
                    dy = y - ps[j, 1]
                    dz = z - ps[j, 2]
                    if dx * dx + dy * dy + dz * dz <= eps2:
                        labels[j] = label
                        stack[top] = j
                        top += 1
        label += 1
    return labels


def height_weight(x, y, z) -> float:
    """The drone study's weight w of the height (eq. 15): the smallest w >= 1 for which
    the variance of w z is not less than the horizontal variance (var x + var y)."""
    vz = float(np.var(z))
    vh = float(np.var(x) + np.var(y))
    if vz <= 0:
        return 1.0
    return float(max(1.0, np.sqrt(vh / vz)))
