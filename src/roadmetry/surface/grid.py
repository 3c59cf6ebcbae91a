# SPDX-License-Identifier: BSD-3-Clause
"""The surface grid: cells of ds x dt in the road frame with statistics of z.

The car-roof study divides the straightened map into 1 m (along) x 5 cm (across)
cells and takes the mean height of each; here every cell also gets the count,
median, standard deviation (population, ddof = 0), minimum and maximum of z, and
the mean intensity and colour of its points. Empty cells are NaN, never 0. Cells
are aligned to station 0 and to offset -W, so grids of separate station windows
fit together column for column.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np

from roadmetry.errors import ConfigError

#: Statistics of z per cell, in the order of the GeoTIFF bands.
Z_STATS = ("count", "z_mean_m", "z_median_m", "z_std_m", "z_min_m", "z_max_m", "z_robust_m")
#: A cell's robust mean keeps the heights within this many robust standard deviations
#: (1.4826 x the median absolute deviation) of its median.
ROBUST_CLIP = 5.0
#: Mean attributes per cell (when the points carry them).
ATTR_STATS = ("intensity_mean", "red_mean", "green_mean", "blue_mean")


@dataclass(frozen=True)
class GridSpec:
    """Cell layout: column i covers s in [s0 + i ds, s0 + (i+1) ds), row j t in [t0 + j dt, ...)."""

    s0_m: float
    cell_s_m: float
    n_s: int
    t0_m: float
    cell_t_m: float
    n_t: int

    @classmethod
    def for_road(cls, s_min_m: float, s_max_m: float, half_width_m: float, *,
                 cell_s_m: float = 1.0, cell_t_m: float = 0.05) -> "GridSpec":
        """Cells covering stations [s_min, s_max] (both ends included) and offsets [-W, W),
        aligned to s = 0.

        >>> GridSpec.for_road(0.0, 9.5, 1.0, cell_s_m=1.0, cell_t_m=0.5)
        GridSpec(s0_m=0.0, cell_s_m=1.0, n_s=10, t0_m=-1.0, cell_t_m=0.5, n_t=4)
        """
        if cell_s_m <= 0 or cell_t_m <= 0:
            raise ConfigError(f"grid cell sizes must be positive (cell_s_m={cell_s_m}, "
                              f"cell_t_m={cell_t_m})")
        i0 = int(np.floor(s_min_m / cell_s_m + 1e-9))
        i1 = max(int(np.floor(s_max_m / cell_s_m)) + 1, i0 + 1)
        n_t = int(np.ceil(2 * half_width_m / cell_t_m - 1e-9))
        return cls(i0 * cell_s_m, cell_s_m, i1 - i0, -half_width_m, cell_t_m, n_t)

    def columns(self, i0: int, i1: int) -> "GridSpec":
        """The spec of columns i0..i1-1."""
        return GridSpec(self.s0_m + i0 * self.cell_s_m, self.cell_s_m, i1 - i0, self.t0_m,
                        self.cell_t_m, self.n_t)

    @property
    def s_centres_m(self) -> np.ndarray:
        return self.s0_m + (np.arange(self.n_s) + 0.5) * self.cell_s_m

    @property
    def t_centres_m(self) -> np.ndarray:
        return self.t0_m + (np.arange(self.n_t) + 0.5) * self.cell_t_m

    def cell_index(self, s, t) -> np.ndarray:
        """Flat index ``i_s * n_t + i_t`` of each point's cell; -1 outside the grid."""
        s = np.ascontiguousarray(s, dtype=np.float64)
        t = np.ascontiguousarray(t, dtype=np.float64)
        layout = (self.s0_m, self.cell_s_m, self.n_s, self.t0_m, self.cell_t_m, self.n_t, 1)
        return _cells(s, t, layout)


@dataclass(frozen=True)
class SurfaceGrid:
    """Per-cell statistics, each an (n_s, n_t) array (station along axis 0)."""

    spec: GridSpec
    stats: dict[str, np.ndarray] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.stats[name]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.stats)


def grid_points(s, t, z, *, spec: GridSpec, intensity=None, rgb=None,
                group=None, n_groups: int = 1) -> list[SurfaceGrid]:
    """Cell statistics of points (s, t, z), one :class:`SurfaceGrid` per group.

    Parameters
    ----------
    s, t, z : (n,) arrays, metres
    spec : GridSpec
    intensity : (n,) array, optional
    rgb : (n, 3) array, optional
    group : (n,) int array, optional
        A group number 0..n_groups-1 per point (e.g. the pass); points with a
        negative group are left out. Without it all points form group 0.

    Examples
    --------
    >>> spec = GridSpec.for_road(0, 1.9, 0.1, cell_s_m=1.0, cell_t_m=0.1)
    >>> g = grid_points(np.array([0.2, 0.4, 0.6, 1.5]), np.array([0.05, 0.05, 0.02, -0.05]),
    ...                 np.array([1.0, 2.0, 6.0, 3.0]), spec=spec)[0]
    >>> g["count"].tolist(), g["z_median_m"][0].tolist()
    ([[0, 3], [1, 0]], [nan, 2.0])
    """
    group = np.zeros(0, np.int64) if group is None else np.asarray(group, dtype=np.int64)
    layout = (spec.s0_m, spec.cell_s_m, spec.n_s, spec.t0_m, spec.cell_t_m, spec.n_t, n_groups)
    empty = np.zeros(0)
    inten = empty if intensity is None else np.ascontiguousarray(intensity)
    names = ["intensity_mean"] if intensity is not None else []
    if rgb is not None:
        rgb = np.asarray(rgb)
        r, g_, b = (np.ascontiguousarray(rgb[:, k]) for k in range(3))
        names += ["red_mean", "green_mean", "blue_mean"]
    else:
        r = g_ = b = empty
    count, zstats, amean = _cell_stats(np.ascontiguousarray(s), np.ascontiguousarray(t), group,
                                       layout, np.ascontiguousarray(z), inten, r, g_, b)
    shape = (n_groups, spec.n_s, spec.n_t)
    out = []
    for g in range(n_groups):
        stats = {"count": count.reshape(shape)[g]}
        for k, name in enumerate(Z_STATS[1:]):
            stats[name] = zstats[k].reshape(shape)[g]
        for k, name in enumerate(names):
            stats[name] = amean[k].reshape(shape)[g]
        out.append(SurfaceGrid(spec, stats))
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _cell_of(p, s, t, group, layout):
    # Flat cell index of point p (group * cells + i_s * n_t + i_t), -1 outside the grid.
    s0, ds, ns, t0, dt, nt, n_groups = layout
    i = np.floor((s[p] - s0) / ds)
    j = np.floor((t[p] - t0) / dt)
    g = group[p] if group.shape[0] > 0 else 0
    if i >= 0 and i < ns and j >= 0 and j < nt and g >= 0 and g < n_groups:
        return (g * ns + int(i)) * nt + int(j)
    return -1


@numba.njit(cache=True)
def _cells(s, t, layout):
    no_group = np.zeros(0, dtype=np.int64)
    out = np.empty(s.shape[0], dtype=np.int64)
    for p in range(s.shape[0]):
        out[p] = _cell_of(p, s, t, no_group, layout)
    return out


@numba.njit(cache=True, nogil=True)
def _sort_small(buf, k):
    # Insertion sort: the cells hold tens of points, where it beats a general sort.
    for a in range(1, k):
        v = buf[a]
        b = a - 1
        while b >= 0 and buf[b] > v:
            buf[b + 1] = buf[b]
            b -= 1
        buf[b + 1] = v


@numba.njit(cache=True, nogil=True)
def _robust_mean(run, k, med, total):
    # The mean of the k sorted values of run within ROBUST_CLIP robust standard deviations
    # of their median med (total: their sum). The deviations from the median below and
    # above the middle are two ascending runs: merging them up to the middle gives the
    # median absolute deviation in O(k), and the values kept are a contiguous range.
    i = k // 2 - 1
    j = k // 2
    prev = 0.0
    cur = 0.0
    for _ in range(k // 2 + 1):
        if i >= 0 and (j >= k or med - run[i] <= run[j] - med):
            d = med - run[i]
            i -= 1
        else:
            d = run[j] - med
            j += 1
        prev = cur
        cur = d
    mad = cur if k % 2 == 1 else 0.5 * (prev + cur)
    limit = ROBUST_CLIP * 1.4826 * mad
    a = 0
    while med - run[a] > limit:
        a += 1
    b = k - 1
    while run[b] - med > limit:
        b -= 1
    if a == 0 and b == k - 1:
        return total / k
    acc = 0.0
    for q in range(a, b + 1):
        acc += run[q]
    return acc / (b - a + 1)


@numba.njit(cache=True, nogil=True)
def _cell_stats(s, t, group, layout, z, inten, red, green, blue):
    # Counting sort of z (and the attributes) by cell, then each cell's statistics from its
    # contiguous run. The cell index is computed once and kept for the second pass (8 bytes
    # a point; the divisions cost more than reading it back).
    n = s.shape[0]
    n_groups = layout[2] * layout[5] * layout[6]
    na = (1 if inten.shape[0] > 0 else 0) + (3 if red.shape[0] > 0 else 0)
    count = np.zeros(n_groups, dtype=np.int32)
    cell = np.empty(n, dtype=np.int64)
    for p in range(n):
        c = _cell_of(p, s, t, group, layout)
        cell[p] = c
        if c >= 0:
            count[c] += 1
    start = np.zeros(n_groups + 1, dtype=np.int64)
    for g in range(n_groups):
        start[g + 1] = start[g] + count[g]
    total_in = start[n_groups]
    zsort = np.empty(total_in, dtype=np.float64)
    asort = np.empty((na, total_in), dtype=np.float64)
    # start[c + 1] serves as cell c's fill pointer; afterwards it is shifted back.
    for g in range(n_groups, 0, -1):
        start[g] = start[g - 1]
    for p in range(n):
        c = cell[p]
        if c >= 0:
            q = start[c + 1]
            zsort[q] = z[p]
            a = 0
            if inten.shape[0] > 0:
                asort[a, q] = inten[p]
                a += 1
            if red.shape[0] > 0:
                asort[a, q] = red[p]
                asort[a + 1, q] = green[p]
                asort[a + 2, q] = blue[p]
            start[c + 1] += 1
    zs = np.empty((6, n_groups))
    am = np.empty((na, n_groups))
    for g in range(n_groups):
        k = count[g]
        if k == 0:
            for r in range(6):
                zs[r, g] = np.nan
            for a in range(na):
                am[a, g] = np.nan
            continue
        b = start[g]
        if k == 1:  # sparse grids (fine cells) are mostly single points
            v = zsort[b]
            zs[0, g] = v
            zs[1, g] = v
            zs[2, g] = 0.0
            zs[3, g] = v
            zs[4, g] = v
            zs[5, g] = v
            for a in range(na):
                am[a, g] = asort[a, b]
            continue
        run = zsort[b:b + k]
        total = 0.0
        lo = np.inf
        hi = -np.inf
        for q in range(k):
            v = run[q]
            total += v
            lo = min(lo, v)
            hi = max(hi, v)
        mean = total / k
        var = 0.0
        for q in range(k):
            d = run[q] - mean
            var += d * d
        if k <= 48:
            _sort_small(run, k)
        else:
            run.sort()
        med = run[k // 2] if k % 2 == 1 else 0.5 * (run[k // 2 - 1] + run[k // 2])
        zs[0, g] = mean
        zs[1, g] = med
        zs[2, g] = np.sqrt(var / k)
        zs[3, g] = lo
        zs[4, g] = hi
        # two heights are always within the clip of their median: their mean
        zs[5, g] = mean if k == 2 else _robust_mean(run, k, med, total)
        for a in range(na):
            acc = 0.0
            for q in range(k):
                acc += asort[a, b + q]
            am[a, g] = acc / k
    return count, zs, am
