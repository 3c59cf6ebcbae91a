# SPDX-License-Identifier: BSD-3-Clause
"""A centreline derived from the points, for a cloud of one road corridor without a path.

Method: the points' occupancy on a grid of ``cell_m`` cells; the largest connected
piece; geodesic (within-the-road) distance from one end, found as the cell
furthest from any cell; the centroid of each level set of that distance, every
``step_m``, gives the line. A second piece of road larger than
``max_other_fraction`` of the first, or a level set that splits into branches (a
junction), makes the cloud ambiguous: the caller is told to give a path.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from roadmetry.errors import PathError
from roadmetry.road.path import RoadPath


def occupancy(x, y, *, cell_m: float, origin=None):
    """Cell keys (ix, iy) and point counts of the occupied cells."""
    if origin is None:
        origin = (np.floor(np.min(x) / cell_m) * cell_m, np.floor(np.min(y) / cell_m) * cell_m)
    ij = np.column_stack([np.floor((x - origin[0]) / cell_m), np.floor((y - origin[1]) / cell_m)])
    keys, counts = np.unique(ij.astype(np.int64), axis=0, return_counts=True)
    return keys, counts


def derive_centreline(cells: np.ndarray, counts: np.ndarray, *, origin, cell_m: float = 1.0,
                      min_points_per_cell: int = 3, step_m: float = 2.0,
                      max_other_fraction: float = 0.1) -> RoadPath:
    """The centreline of the corridor covered by occupied cells.

    Parameters
    ----------
    cells : (n, 2) int array of cell indices (ix, iy); counts : (n,) points per cell
    origin : (x0, y0) of cell (0, 0), metres
    """
    cells = cells[counts >= min_points_per_cell]
    if len(cells) < 4:
        raise PathError("too few points to derive a centreline; give --path")
    lo = cells.min(axis=0)
    shape = tuple(cells.max(axis=0) - lo + 1)
    occ = np.zeros(shape, dtype=bool)
    occ[cells[:, 0] - lo[0], cells[:, 1] - lo[1]] = True
    occ = ndimage.binary_closing(occ, structure=np.ones((3, 3)), border_value=0) | occ
    labels, n = ndimage.label(occ, structure=np.ones((3, 3)))
    sizes = np.bincount(labels.ravel())[1:]
    order = np.argsort(sizes)[::-1]
    if n > 1 and sizes[order[1]] > max_other_fraction * sizes[order[0]]:
        raise PathError(f"the cloud holds {n} separate pieces of road (largest {sizes[order[0]]} "
                        f"and {sizes[order[1]]} cells of {cell_m:g} m), so no single centreline "
                        "follows from it; give --path (a trajectory or a digitised centreline)")
    comp = labels == order[0] + 1
    ii, jj = np.nonzero(comp)
    index = -np.ones(shape, dtype=np.int64)
    index[ii, jj] = np.arange(len(ii))
    rows, cols, weights = [], [], []
    pad = np.pad(index, 1, constant_values=-1)
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        a = pad[1:-1, 1:-1]
        b = pad[1 + di:shape[0] + 1 + di, 1 + dj:shape[1] + 1 + dj]
        ok = (a >= 0) & (b >= 0)
        rows.append(a[ok])
        cols.append(b[ok])
        weights.append(np.full(ok.sum(), np.hypot(di, dj)))
    r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
    graph = coo_matrix((np.concatenate([w, w]), (np.concatenate([r, c]), np.concatenate([c, r]))),
                       shape=(len(ii), len(ii))).tocsr()
    d0 = dijkstra(graph, indices=0)
    end_a = int(np.argmax(np.where(np.isfinite(d0), d0, -1)))
    dist = dijkstra(graph, indices=end_a) * cell_m
    levels = np.floor(dist / step_m).astype(np.int64)
    xy = np.column_stack([(ii + lo[0] + 0.5) * cell_m + origin[0],
                          (jj + lo[1] + 0.5) * cell_m + origin[1]])
    line = []
    branched = 0
    for level in range(levels.max() + 1):
        sel = levels == level
        if not sel.any():
            continue
        sub = np.zeros(shape, dtype=bool)
        sub[ii[sel], jj[sel]] = True
        sub_labels, k = ndimage.label(sub, structure=np.ones((3, 3)))
        big = np.bincount(sub_labels.ravel())[1:]
        if k > 1 and np.sort(big)[-2] >= 3:
            branched += 1
            if branched >= 2:
                where = xy[sel].mean(axis=0)
                raise PathError(f"the road branches near ({where[0]:.1f}, {where[1]:.1f}): the "
                                "cloud is not a single corridor; give --path (a trajectory or "
                                "a digitised centreline)")
        else:
            branched = 0
        line.append(xy[sel].mean(axis=0))
    line = np.asarray(line)
    # Within a road width of either end the level sets fan out from the end's corner
    # cell: drop those centroids and extend the line straight to the ends instead.
    width = comp.sum() * cell_m ** 2 / max(dist.max(), cell_m)
    trim = int(np.ceil(width / step_m))
    if len(line) > 2 * trim + 2:
        core = line[trim:len(line) - trim]
        reach = trim * step_m + step_m / 2
        head = core[0] - reach * _unit(core[min(2, len(core) - 1)] - core[0])
        tail = core[-1] + reach * _unit(core[-1] - core[max(-3, -len(core))])
        line = np.vstack([head, core, tail])
    if len(line) < 2:
        raise PathError("the cloud is too short to derive a centreline; give --path")
    if len(line) >= 5:  # light smoothing of the level-set centroids, ends kept
        smooth = line.copy()
        smooth[1:-1] = (line[:-2] + line[1:-1] + line[2:]) / 3.0
        line = smooth
    return RoadPath(line, kind="centreline", source="derived from the points")


def _unit(v):
    n = np.hypot(v[0], v[1])
    return v / n if n > 0 else v
