# SPDX-License-Identifier: BSD-3-Clause
"""Crack length, cracked area and the cracking ratio of a crack mask by the mesh rule.

The MCI's cracking ratio C counts cracks on a mesh of 0.5 m x 0.5 m cells: a cell with
one crack counts as 60 % of its area cracked, a cell with two or more as 100 % (practice,
as ../shared/standards/README.md records it; the public sources do not state the rule,
so the cell, the two shares and what counts as a crack are settings, an assumption). A
"crack" in a cell here is a branch of the mask's centre lines (its skeleton, junctions
taken out) at least ``min_branch_m`` long inside the cell: a single crack crossing the
cell is one, a branching crack or an alligator mesh two or more.

>>> import numpy as np
>>> m = np.zeros((250, 250), bool); m[125, :] = True     # one crack across a 0.5 m cell
>>> r = mesh_ratio(m, gsd_m=0.002)
>>> r.ratio_pct, round(r.length_m, 3)
(60.0, 0.5)
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np


@numba.njit(cache=True)
def _thin(img):
    """Guo and Hall's parallel thinning (1989, algorithm A1) of a bool image: its
    one-pixel, 8-connected centre lines (it keeps the two-pixel diagonal lines that
    Zhang and Suen's erases)."""
    a = img.copy()
    h, w = a.shape
    changed = True
    while changed:
        changed = False
        for step in range(2):
            remove = []
            for i in range(1, h - 1):
                for j in range(1, w - 1):
                    if not a[i, j]:
                        continue
                    p2, p3, p4 = a[i - 1, j], a[i - 1, j + 1], a[i, j + 1]
                    p5, p6, p7 = a[i + 1, j + 1], a[i + 1, j], a[i + 1, j - 1]
                    p8, p9 = a[i, j - 1], a[i - 1, j - 1]
                    c = (int((not p2) and (p3 or p4)) + int((not p4) and (p5 or p6)) +
                         int((not p6) and (p7 or p8)) + int((not p8) and (p9 or p2)))
                    n1 = int(p9 or p2) + int(p3 or p4) + int(p5 or p6) + int(p7 or p8)
                    n2 = int(p2 or p3) + int(p4 or p5) + int(p6 or p7) + int(p8 or p9)
                    n = min(n1, n2)
                    if step == 0:
                        m = (p6 or p7 or (not p9)) and p8
                    else:
                        m = (p2 or p3 or (not p5)) and p4
                    if c == 1 and 2 <= n <= 3 and not m:
                        remove.append((i, j))
            for i, j in remove:
                a[i, j] = False
            if len(remove):
                changed = True
    return a


def skeleton(mask: np.ndarray) -> np.ndarray:
    """The centre lines of a crack mask (one pixel wide), by Guo-Hall thinning."""
    m = np.zeros((mask.shape[0] + 2, mask.shape[1] + 2), np.bool_)
    m[1:-1, 1:-1] = mask
    return _thin(m)[1:-1, 1:-1]


@numba.njit(cache=True)
def _neighbours(sk, i, j):
    """How many of the 8 pixels around (i, j) are set."""
    h, w = sk.shape
    n = 0
    for di in range(-1, 2):
        for dj in range(-1, 2):
            if (di or dj) and 0 <= i + di < h and 0 <= j + dj < w and sk[i + di, j + dj]:
                n += 1
    return n


@numba.njit(cache=True)
def _length_px(sk):
    """Length of centre lines in pixels: each 4-neighbour link 1, each diagonal sqrt(2)
    (a diagonal link beside a 4-neighbour path not counted twice), half a pixel past each
    end."""
    h, w = sk.shape
    total = 0.0
    for i in range(h):
        for j in range(w):
            if not sk[i, j]:
                continue
            n = _neighbours(sk, i, j)
            if n <= 1:  # an end reaches to its pixel's edge: half a pixel (a dot: one)
                total += 0.5 if n == 1 else 1.0
            if j + 1 < w and sk[i, j + 1]:
                total += 1.0
            if i + 1 < h and sk[i + 1, j]:
                total += 1.0
            if i + 1 < h and j + 1 < w and sk[i + 1, j + 1] and not sk[i, j + 1] and \
                    not sk[i + 1, j]:
                total += np.sqrt(2.0)
            if i + 1 < h and j - 1 >= 0 and sk[i + 1, j - 1] and not sk[i, j - 1] and \
                    not sk[i + 1, j]:
                total += np.sqrt(2.0)
    return total


@numba.njit(cache=True)
def _cell_branches(sk, cell_px, min_px):
    """Per mesh cell: how many branches of the skeleton (junction pixels, those with three
    or more neighbours, removed) at least ``min_px`` pixels long lie in it."""
    h, w = sk.shape
    nr, nc = (h + cell_px - 1) // cell_px, (w + cell_px - 1) // cell_px
    out = np.zeros((nr, nc), np.int64)
    junction = np.zeros_like(sk)
    for i in range(h):
        for j in range(w):
            if sk[i, j]:
                junction[i, j] = _neighbours(sk, i, j) >= 3
    seen = np.zeros_like(sk)
    stack = np.empty((h * w, 2), np.int64)
    for ci in range(nr):
        for cj in range(nc):
            r0, r1 = ci * cell_px, min(h, (ci + 1) * cell_px)
            c0, c1 = cj * cell_px, min(w, (cj + 1) * cell_px)
            for i in range(r0, r1):
                for j in range(c0, c1):
                    if not sk[i, j] or junction[i, j] or seen[i, j]:
                        continue
                    top = 0
                    stack[0, 0], stack[0, 1] = i, j
                    top = 1
                    seen[i, j] = True
                    size = 0
                    while top:
                        top -= 1
                        a, b = stack[top, 0], stack[top, 1]
                        size += 1
                        for di in range(-1, 2):
                            for dj in range(-1, 2):
                                y, x = a + di, b + dj
                                if r0 <= y < r1 and c0 <= x < c1 and sk[y, x] and \
                                        not junction[y, x] and not seen[y, x]:
                                    seen[y, x] = True
                                    stack[top, 0], stack[top, 1] = y, x
                                    top += 1
                    if size >= min_px:
                        out[ci, cj] += 1
    return out


@dataclass(frozen=True)
class MeshRatio:
    """The cracking of an area: ratio (%) by the mesh rule, cracked area (m2), crack
    length (m), the area counted (m2), and the cells with one / two or more cracks."""

    ratio_pct: float
    cracked_m2: float
    length_m: float
    area_m2: float
    one_crack_cells: int
    more_crack_cells: int


def counted_share(branches: np.ndarray, one_share: float = 0.6,
                  more_share: float = 1.0) -> np.ndarray:
    """The share of each mesh cell the mesh rule counts cracked, from the cracks in it."""
    return np.where(branches >= 2, more_share, np.where(branches == 1, one_share, 0.0))


@dataclass(frozen=True)
class MeshCells:
    """Per mesh cell of a crack mask: the cracks in it (branches of the centre lines at
    least ``min_branch_m`` long inside it), its valid area (m2) and the centre lines'
    length inside it (m); and the centre lines' whole length (m)."""

    branches: np.ndarray
    area_m2: np.ndarray
    length_m: np.ndarray
    total_length_m: float

    def counted_share(self, one_share: float = 0.6, more_share: float = 1.0) -> np.ndarray:
        """The share of each cell the mesh rule counts cracked."""
        return counted_share(self.branches, one_share, more_share)

    def ratio(self, one_share: float = 0.6, more_share: float = 1.0) -> MeshRatio:
        """The cracking of the cells together (:class:`MeshRatio`)."""
        area = float(self.area_m2.sum())
        cracked = float((self.counted_share(one_share, more_share) * self.area_m2).sum())
        return MeshRatio(100.0 * cracked / area if area else float("nan"), cracked,
                         self.total_length_m, area, int((self.branches == 1).sum()),
                         int((self.branches >= 2).sum()))


def mesh_cells(mask: np.ndarray, *, gsd_m: float, valid: np.ndarray | None = None,
               cell_m: float = 0.5, min_branch_m: float = 0.05) -> MeshCells:
    """The mesh cells of a crack ``mask`` (bool, ``gsd_m`` per pixel; its row 0 and column 0
    start a cell) over the ``valid`` pixels (default all): see :class:`MeshCells`."""
    mask = np.asarray(mask, bool)
    valid = np.ones_like(mask) if valid is None else np.asarray(valid, bool)
    sk = skeleton(mask & valid)
    cell_px = max(1, int(round(cell_m / gsd_m)))
    branches = _cell_branches(sk, cell_px, max(1, int(round(min_branch_m / gsd_m))))
    h, w = mask.shape
    nr, nc = branches.shape
    pad = np.zeros((nr * cell_px, nc * cell_px), bool)
    pad[:h, :w] = valid
    area = pad.reshape(nr, cell_px, nc, cell_px).sum(axis=(1, 3)) * gsd_m ** 2
    length = np.zeros((nr, nc))
    for i, j in zip(*np.nonzero(branches)):
        length[i, j] = _length_px(np.ascontiguousarray(
            sk[i * cell_px:(i + 1) * cell_px, j * cell_px:(j + 1) * cell_px])) * gsd_m
    return MeshCells(branches, area, length, float(_length_px(sk) * gsd_m))


def mesh_ratio(mask: np.ndarray, *, gsd_m: float, valid: np.ndarray | None = None,
               cell_m: float = 0.5, one_share: float = 0.6, more_share: float = 1.0,
               min_branch_m: float = 0.05) -> MeshRatio:
    """The cracking of a crack ``mask`` (bool, ``gsd_m`` per pixel; its row 0 and column 0
    start a mesh cell) over the ``valid`` pixels (default all): each ``cell_m`` cell
    counts ``one_share`` of its area with one crack, ``more_share`` with two or more (see
    the module's text)."""
    return mesh_cells(mask, gsd_m=gsd_m, valid=valid, cell_m=cell_m,
                      min_branch_m=min_branch_m).ratio(one_share, more_share)
