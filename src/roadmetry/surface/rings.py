# SPDX-License-Identifier: BSD-3-Clause
"""Per-laser height biases of a multi-beam LiDAR, estimated from the road (self-calibration).

A spinning sensor's lasers each carry their own elevation and range errors (a few
hundredths of a degree and about a centimetre on a calibrated unit, up to 0.2 deg and
3 cm on an uncalibrated one). On the road each laser draws a ring at about the same
distance from the sensor all round, so each laser's error shows as a height offset of its
points: 0.2 deg at 10 m is 35 mm. Driven along the road, the rings sweep it, and the
offsets leave bands along the direction of travel, deeper than the ruts being measured,
which one pass cannot average out.

The same ground is crossed by many lasers, within one pass (every laser whose ring is
wider than the cell's offset from the sensor) and between passes, so the offsets are
observable from the road itself. Per calibration cell ``i`` (``cell_s_m`` x ``cell_t_m``
in the road frame), laser ``j`` and pass ``k``, the mean height of the laser's points is
modelled as

    z_ijk = h_i + b_j + p_k + e,

``h`` the road in the cell, ``b`` the laser's bias, ``p`` the pass's height offset (its pose
error, which pass alignment also handles). The terms are found by alternating medians
(each cell's, then each laser's, then each pass's median residual), which leave out a
car's roof or a kerb's face that only some lasers see; cells whose lasers' means spread
over more than 0.5 m (a wall or a vehicle: the lasers meet it metres apart in height) and
cells seen by fewer than two lasers say nothing and are dropped. An offset common to all lasers cannot be told from
the road's height, so the biases are made to average zero over the points (the cloud stays
at its mean height). Each laser's bias is removed from its points before gridding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Points a (cell, laser, pass) needs to take part.
MIN_POINTS = 2


@dataclass
class RingSums:
    """Height sums and point counts per (calibration cell, laser, pass), accumulated chunk
    by chunk (:meth:`add`) and merged as they grow."""

    cell_s_m: float = 0.5
    cell_t_m: float = 0.25
    keys: np.ndarray | None = None  # (n, 3) int64: cell, laser, pass
    sums: np.ndarray | None = None
    counts: np.ndarray | None = None

    def add(self, s, t, z, ring, group=None) -> None:
        """Add points (road frame s, t, height z) of lasers ``ring`` and passes ``group``."""
        ring = np.asarray(ring, dtype=np.int64)
        group = np.zeros(len(ring), np.int64) if group is None else \
            np.asarray(group, dtype=np.int64)
        cs = np.floor(np.asarray(s) / self.cell_s_m).astype(np.int64)
        ct = np.floor(np.asarray(t) / self.cell_t_m).astype(np.int64)
        cell = cs * 100_003 + ct  # ct stays well inside +-50,000 (a frame of 10 km across)
        keys = np.column_stack([cell, ring, group])
        u, inv = _unique_rows(keys)
        sums = np.bincount(inv, weights=np.asarray(z, dtype=float), minlength=len(u))
        counts = np.bincount(inv, minlength=len(u)).astype(np.int64)
        if self.keys is None:
            self.keys, self.sums, self.counts = u, sums, counts
            return
        self.keys = np.vstack([self.keys, u])
        self.sums = np.concatenate([self.sums, sums])
        self.counts = np.concatenate([self.counts, counts])
        if len(self.keys) > 4 * len(u) + 1_000_000:
            self._merge()

    def _merge(self) -> None:
        u, inv = _unique_rows(self.keys)
        self.sums = np.bincount(inv, weights=self.sums, minlength=len(u))
        self.counts = np.bincount(inv, weights=self.counts, minlength=len(u)).astype(np.int64)
        self.keys = u

    def means(self):
        """(cell, laser, pass) keys, mean heights and counts, merged."""
        if self.keys is None:
            return np.zeros((0, 3), np.int64), np.zeros(0), np.zeros(0, np.int64)
        self._merge()
        return self.keys, self.sums / self.counts, self.counts


def _unique_rows(keys: np.ndarray):
    """The distinct rows of an (n, k) int64 array and each row's index among them, by one
    int64 key per row where the columns' ranges allow (many times faster than sorting
    rows)."""
    if not len(keys):
        return keys, np.zeros(0, np.int64)
    lo = keys.min(axis=0)
    span = keys.max(axis=0) - lo + 1
    if float(np.prod(span.astype(float))) >= 2.0 ** 62:
        u, inv = np.unique(keys, axis=0, return_inverse=True)
        return u, inv.ravel()
    flat = np.ravel_multi_index(tuple((keys - lo).T), tuple(span))
    uf, inv = np.unique(flat, return_inverse=True)
    return np.column_stack(np.unravel_index(uf, tuple(span))) + lo, inv.ravel()


@dataclass
class RingCalibration:
    """Each laser's height bias (m, to subtract from its points) and what it rests on."""

    lasers: np.ndarray  # laser ids
    bias_m: np.ndarray
    points: np.ndarray  # points of the laser in cells seen by two lasers or more
    cells: np.ndarray  # such cells the laser was seen in (once a pass)
    pass_ids: np.ndarray
    pass_offset_m: np.ndarray
    residual_m: float  # robust spread of the residuals e

    def table(self) -> np.ndarray:
        """A biased laser's id indexes this: bias per laser id (0 for ids not seen)."""
        out = np.zeros(int(self.lasers.max()) + 1 if len(self.lasers) else 1)
        out[self.lasers] = self.bias_m
        return out

    def of(self, ring) -> np.ndarray:
        """The bias of each point's laser."""
        table = self.table()
        ring = np.asarray(ring, dtype=np.int64)
        return np.where(ring < len(table), table[np.clip(ring, 0, len(table) - 1)], 0.0)


def _group_median(groups: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Median of ``values`` per group 0..n-1 (NaN for an empty group)."""
    order = np.lexsort((values, groups))
    g, v = groups[order], values[order]
    counts = np.bincount(g, minlength=n)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    out = np.full(n, np.nan)
    has = counts > 0
    lo = starts[has] + (counts[has] - 1) // 2
    hi = starts[has] + counts[has] // 2
    out[has] = 0.5 * (v[lo] + v[hi])
    return out


def ring_biases(keys: np.ndarray, means: np.ndarray, counts: np.ndarray, *,
                iterations: int = 20, tolerance_m: float = 1e-5,
                max_spread_m: float = 0.5) -> RingCalibration:
    """The lasers' biases and the passes' offsets from (cell, laser, pass) mean heights
    (:meth:`RingSums.means`); see the module docstring. Cells whose lasers' means spread
    over more than ``max_spread_m`` (a wall or a vehicle, not the road; an uncalibrated
    laser is off by 0.2 m at most at 60 m) are left out."""
    keep = counts >= MIN_POINTS
    keys, z, n = keys[keep], means[keep], counts[keep]
    cell_ids, cell = np.unique(keys[:, 0], return_inverse=True)
    cell = cell.ravel()
    # a wall, a pole or a car: the lasers see it at heights metres apart; only the road
    # (the lasers within ``max_spread_m`` of one another) says what a laser's bias is
    low = np.full(len(cell_ids), np.inf)
    high = np.full(len(cell_ids), -np.inf)
    np.minimum.at(low, cell, z)
    np.maximum.at(high, cell, z)
    flat = (high - low)[cell] <= max_spread_m
    keys, z, n = keys[flat], z[flat], n[flat]
    cell_ids, cell = np.unique(keys[:, 0], return_inverse=True)
    cell = cell.ravel()
    # cells seen by two lasers or more
    pairs, _ = _unique_rows(np.column_stack([cell, keys[:, 1]]))
    distinct = np.bincount(pairs[:, 0], minlength=len(cell_ids))
    ok = distinct[cell] >= 2
    keys, z, n, cell = keys[ok], z[ok], n[ok], cell[ok]
    if not len(z):
        empty = np.zeros(0)
        return RingCalibration(np.zeros(0, np.int64), empty, np.zeros(0, np.int64),
                               np.zeros(0, np.int64), np.zeros(0, np.int64), empty, float("nan"))
    lasers, laser = np.unique(keys[:, 1], return_inverse=True)
    passes, group = np.unique(keys[:, 2], return_inverse=True)
    laser, group = laser.ravel(), group.ravel()
    n_cells = int(cell.max()) + 1
    b = np.zeros(len(lasers))
    p = np.zeros(len(passes))
    h = np.zeros(n_cells)
    for _ in range(iterations):
        h = _group_median(cell, z - b[laser] - p[group], n_cells)
        b_new = _group_median(laser, z - h[cell] - p[group], len(lasers))
        b_new -= np.sum(b_new[laser] * n) / np.sum(n)  # average zero over the points
        p_new = _group_median(group, z - h[cell] - b_new[laser], len(passes))
        change = max(np.max(np.abs(b_new - b)), np.max(np.abs(p_new - p)))
        b, p = b_new, p_new
        if change < tolerance_m:
            break
    p -= np.sum(p[group] * n) / np.sum(n)  # and the passes' offsets too
    r = z - h[cell] - b[laser] - p[group]
    spread = float(1.4826 * np.median(np.abs(r - np.median(r))))
    points = np.bincount(laser, weights=n, minlength=len(lasers)).astype(np.int64)
    cells = np.bincount(laser, minlength=len(lasers))
    return RingCalibration(lasers, b, points, cells, passes, p, spread)
