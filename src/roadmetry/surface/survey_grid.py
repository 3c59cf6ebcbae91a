# SPDX-License-Identifier: BSD-3-Clause
"""The survey's grids in memory: the 1 m grid of every statistic, each pass's, and the
fine grid the longitudinal profiles and the deviation map are taken from (25 cm along the
road), each pass's too.

Windows of the survey are gridded one at a time (:mod:`roadmetry.road.windows`) and put in
place by :class:`GridAssembler`. The grids hold their values at the precision of the
GeoTIFFs that carry them (float32; counts whole), so that a run's measures are those of its
grid files and :func:`roadmetry.export.grid.read_grid_tiff` reads the same grids back.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from roadmetry.surface.grid import GridSpec, SurfaceGrid

#: What the fine grid keeps of each cell: the deviation map takes its medians, the
#: longitudinal profiles its robust means (or medians, ``profiles.cell_height``).
PROFILE_STATS = ("count", "z_median_m", "z_robust_m")


@dataclass
class SurveyGrids:
    """The grids the measures are taken from (stations along axis 0, offsets along axis 1).

    ``stats``: the 1 m grid's statistics by name; ``passes``: pass id -> its statistics;
    ``fine_*``: the fine grid's median, robust mean and count, and its stations;
    ``fine_passes``: pass id -> (count, median, robust mean or None) on the fine grid;
    ``alignment``: pass id -> :class:`roadmetry.surface.align.PassCorrection` once the
    passes are aligned (empty before); ``rings``: the lasers' height biases
    (:class:`roadmetry.surface.rings.RingCalibration`) taken out of the points before they
    were gridded, or None.
    """

    stats: dict
    stations_m: np.ndarray
    t_m: np.ndarray
    passes: dict = field(default_factory=dict)
    fine_z: np.ndarray | None = None
    fine_stations_m: np.ndarray | None = None
    fine_passes: dict = field(default_factory=dict)
    alignment: dict = field(default_factory=dict)
    fine_robust: np.ndarray | None = None
    fine_count: np.ndarray | None = None
    rings: object = None


def centres(spec: GridSpec) -> tuple[np.ndarray, np.ndarray]:
    """The stations and offsets of a spec's cell centres.

    >>> s, t = centres(GridSpec(0.0, 1.0, 3, -1.0, 0.5, 4))
    >>> s.tolist(), t.tolist()
    ([0.5, 1.5, 2.5], [-0.75, -0.25, 0.25, 0.75])
    """
    return (spec.s0_m + (np.arange(spec.n_s) + 0.5) * spec.cell_s_m,
            spec.t0_m + (np.arange(spec.n_t) + 0.5) * spec.cell_t_m)


def spec_of(s, t) -> GridSpec:
    """The GridSpec whose cell centres are ``s`` x ``t`` (the inverse of :func:`centres`)."""
    return GridSpec(float(s[0] - (s[1] - s[0]) / 2), float(s[1] - s[0]), len(s),
                    float(t[0] - (t[1] - t[0]) / 2), float(t[1] - t[0]), len(t))


class GridLayer:
    """One road-length grid filled window by window, at float32 (counts as int32)."""

    def __init__(self, spec: GridSpec, names: tuple[str, ...]):
        self.spec = spec
        self.names = names
        self._bands = {n: np.zeros((spec.n_s, spec.n_t), np.int32) if n == "count" else
                       np.full((spec.n_s, spec.n_t), np.nan, np.float32) for n in names}

    def write(self, grid: SurfaceGrid) -> None:
        col0 = int(round((grid.spec.s0_m - self.spec.s0_m) / self.spec.cell_s_m))
        rows = slice(col0, col0 + grid.spec.n_s)
        for name in self.names:
            band = grid.stats[name]
            if name == "count":
                self._bands[name][rows] = np.where(band > 0, band, 0).astype(np.int32)
            else:
                self._bands[name][rows] = band.astype(np.float32)

    def stats(self) -> dict[str, np.ndarray]:
        """The statistics as the analysis takes them: float64 (counts int32)."""
        return {n: b if n == "count" else b.astype(np.float64) for n, b in self._bands.items()}


class GridAssembler:
    """The survey's grids put together from its windows' grids: the 1 m grid (``spec``,
    statistics ``names``), each pass's, and with ``fine`` the fine grid and each pass's."""

    def __init__(self, spec: GridSpec, names: tuple[str, ...], passes=(),
                 fine: GridSpec | None = None):
        self.passes = list(passes)
        self.whole = GridLayer(spec, names)
        self.per_pass = [GridLayer(spec, names) for _ in self.passes]
        self.fine = GridLayer(fine, PROFILE_STATS) if fine is not None else None
        self.fine_pass = [GridLayer(fine, PROFILE_STATS) for _ in self.passes] \
            if fine is not None else []

    def write(self, whole: SurfaceGrid, per_pass=(), fine: SurfaceGrid | None = None,
              fine_pass=()) -> None:
        self.whole.write(whole)
        for layer, g in zip(self.per_pass, per_pass):
            layer.write(g)
        if self.fine is not None and fine is not None:
            self.fine.write(fine)
            for layer, g in zip(self.fine_pass, fine_pass):
                layer.write(g)

    def grids(self) -> SurveyGrids:
        s, t = centres(self.whole.spec)
        out = SurveyGrids(self.whole.stats(), s, t)
        for p, layer in zip(self.passes, self.per_pass):
            out.passes[p] = layer.stats()
        if self.fine is not None:
            f = self.fine.stats()
            out.fine_z, out.fine_robust, out.fine_count = \
                f["z_median_m"], f["z_robust_m"], f["count"]
            out.fine_stations_m = centres(self.fine.spec)[0]
            for p, layer in zip(self.passes, self.fine_pass):
                fp = layer.stats()
                out.fine_passes[p] = (fp["count"], fp["z_median_m"], fp["z_robust_m"])
        return out
