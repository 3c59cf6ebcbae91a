# SPDX-License-Identifier: BSD-3-Clause
"""The cracks of a run, from the points' intensity (or colour) on the lanes.

1. Whether the cloud can show cracks: its points' spacing on the lanes (one over the
   square root of the median points per m2 of the 1 m x 5 cm cells) is the pixel it can
   be imaged at, and a crack narrower than about a pixel does not show; coarser than
   ``cracks.max_gsd_m`` (a car-roof or mobile-mapping cloud, 1-5 cm; a drone cloud), the
   cracks are not measured, and the run says so and what width the points could resolve.
2. Where it can: the points are read again, those over the lanes bucketed into tiles of
   ``cracks.tile_m`` along the road, and each tile imaged at that pixel in the road frame
   (:func:`roadmetry.cracks.raster.point_image`: the mean intensity per pixel, holes
   between scan lines filled from the nearest pixel), the crack detector run on it
   (:func:`roadmetry.cracks.job.find_cracks`), and its mask counted on a mesh of
   ``cracks.cell_m`` cells fixed to the frame (:func:`roadmetry.cracks.mesh.mesh_cells`),
   from station 0 and from the lanes' right edge, so that lanes a whole number of cells
   wide are whole cells; a section's cracking ratio follows from the cells it covers,
   each by the share of it inside the section.
"""

from __future__ import annotations

import importlib.util
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from roadmetry.config import RoadmetryConfig
from roadmetry.cracks.job import find_cracks
from roadmetry.cracks.mesh import counted_share
from roadmetry.cracks.raster import point_image
from roadmetry.pipeline.survey import Survey, frame_chunks, gridded_z
from roadmetry.road.windows import WindowStore
from roadmetry.surface.lanes import LaneLayout
from roadmetry.surface.survey_grid import SurveyGrids, spec_of


@dataclass
class CrackSurvey:
    """The cracks of a survey on the frame's mesh.

    ``measured``: whether they could be (else ``reason`` says why); ``spacing_m``: the
    points' spacing on the lanes; ``gsd_m``: the pixel imaged at; ``source``: the
    points' ``intensity`` or ``colour``. Mesh: cells of ``cell_m`` from station 0 and
    offset ``t0_m``, counted cracked by ``one_share`` with one crack and ``more_share``
    with more; per cell the cracks in it (``branches``), its imaged area (m2) and crack
    length (m). ``lines``: the centre lines ((s, t) points, m) with their ``length_m``
    and ``width_mm``.
    """

    measured: bool
    reason: str = ""
    spacing_m: float = float("nan")
    gsd_m: float = float("nan")
    source: str = ""
    method: str = ""
    cell_m: float = 0.5
    one_share: float = 0.6
    more_share: float = 1.0
    t0_m: float = 0.0
    branches: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int64))
    area_m2: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    length_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    lines: list = field(default_factory=list)
    line_length_m: list = field(default_factory=list)
    line_width_mm: list = field(default_factory=list)

    def section(self, s0: float, s1: float, t0: float, t1: float) -> tuple[float, float]:
        """(cracking ratio %, crack length m) of the area s0..s1 x t0..t1: the mesh cells
        it covers, each by the share of it inside (NaN, NaN where not measured or not
        imaged)."""
        if not self.measured or self.branches.size == 0:
            return float("nan"), float("nan")
        c = self.cell_m
        ns, nt = self.branches.shape
        ws = _overlap(np.arange(ns) * c, c, s0, s1)
        wt = _overlap(self.t0_m + np.arange(nt) * c, c, t0, t1)
        w = ws[:, None] * wt[None, :]
        area = float((w * self.area_m2).sum())
        if area <= 0:
            return float("nan"), float("nan")
        return (100.0 * float((w * self.counted_share() * self.area_m2).sum()) / area,
                float((w * self.length_m).sum()))

    def counted_share(self) -> np.ndarray:
        """The share of each mesh cell the mesh rule counts cracked."""
        return counted_share(self.branches, self.one_share, self.more_share)

    def summary(self) -> dict:
        """What summary.json and the report say of the cracks."""
        out = {"measured": self.measured, "point_spacing_mm": _mm(self.spacing_m),
               "min_width_mm": _mm(self.spacing_m)}
        if self.measured:
            out |= {"pixel_mm": _mm(self.gsd_m), "source": self.source, "method": self.method,
                    "cracks": len(self.lines),
                    "length_m": round(float(np.sum(self.line_length_m)), 2),
                    "mesh_cell_m": self.cell_m}
        else:
            out["reason"] = self.reason
        return out


def _mm(v: float):
    return round(1000.0 * v, 2) if np.isfinite(v) else None


def _overlap(starts, width, a, b):
    """The share of each cell [start, start + width) inside [a, b)."""
    return np.clip((np.minimum(starts + width, b) - np.maximum(starts, a)) / width, 0, 1)


def point_spacing_m(grids: SurveyGrids, lanes: LaneLayout) -> float:
    """The points' spacing on the lanes: 1 / sqrt(median points per m2 of the filled 1 m
    cells between the outer lane edges); NaN without any."""
    t = grids.t_m
    spec = spec_of(grids.stations_m, t)
    count = np.asarray(grids.stats["count"], dtype=np.float64)
    lo = np.nanmin(lanes.edges_m, axis=1)
    hi = np.nanmax(lanes.edges_m, axis=1)
    inside = (t[None, :] >= lo[:, None]) & (t[None, :] <= hi[:, None])
    filled = count[inside & (count > 0)]
    if filled.size == 0:
        return float("nan")
    density = float(np.median(filled)) / (spec.cell_s_m * spec.cell_t_m)
    return 1.0 / np.sqrt(density)


def measure_cracks(survey: Survey, grids: SurveyGrids, lanes: LaneLayout,
                   config: RoadmetryConfig, *, scratch: Path, has_intensity: bool,
                   has_rgb: bool) -> CrackSurvey:
    """The survey's cracks (see the module docstring); ``scratch``: a folder for the tiles'
    points (removed after)."""
    cc = config.cracks
    spacing = point_spacing_m(grids, lanes)
    if not cc.measure:
        return CrackSurvey(False, "cracks.measure is off", spacing)
    if not (has_intensity or has_rgb):
        return CrackSurvey(False, "the points carry neither intensity nor colour", spacing)
    if not np.isfinite(spacing):
        return CrackSurvey(False, "no points on the lanes", spacing)
    # the pixel: the spacing to 0.1 mm (never under 1 mm)
    gsd = max(round(float(spacing) * 1e4) / 1e4, 1e-3)
    if gsd > cc.max_gsd_m + 1e-9:
        return CrackSurvey(False, f"the points lie {1000 * spacing:.1f} mm apart on the "
                           f"lanes; cracks narrower than about that do not show, and the "
                           f"detector needs {1000 * cc.max_gsd_m:.1f} mm or finer "
                           "(cracks.max_gsd_m): image the road, or give a denser cloud",
                           spacing)
    if cc.method == "unet" and importlib.util.find_spec("torch") is None:
        return CrackSurvey(False, "the U-Net needs torch (pip install 'roadmetry[gpu]'); or "
                           "--set cracks.method=ridge", spacing)
    # the mesh starts at the lanes' right edge (its median), so that lanes a whole number
    # of cells wide are whole cells, and reaches past wherever an edge runs further out
    right = np.nanmin(lanes.edges_m, axis=1)
    base = float(np.nanmedian(right))
    t0 = base - cc.cell_m * np.ceil((base - float(np.nanmin(right))) / cc.cell_m - 1e-9)
    hi = float(np.nanmax(lanes.edges_m))
    n_t = int(np.ceil((hi - t0) / cc.cell_m - 1e-9))
    length = survey.frame.length_m
    n_s = int(np.ceil(length / cc.cell_m))
    out = CrackSurvey(True, "", spacing, gsd, "intensity" if has_intensity else "colour",
                      cc.method, cc.cell_m, cc.one_crack_share, cc.more_cracks_share,
                      float(t0), np.zeros((n_s, n_t), np.int64),
                      np.zeros((n_s, n_t)), np.zeros((n_s, n_t)))
    store = WindowStore(window_m=cc.tile_m, scratch=scratch,
                        memory_points=config.run.memory_points)
    surface = _surface_height(grids)
    try:
        for chunk, s, t in frame_chunks(survey, config):
            keep = (t >= t0) & (t < t0 + n_t * cc.cell_m) & (s >= 0) & (s < length)
            # the pavement's points only: not a vehicle's roof, a kerb's top or a wall
            keep &= np.abs(gridded_z(chunk, grids) - surface(s, t)) <= cc.max_height_m
            if not keep.any():
                continue
            a = chunk.attrs
            value = a["intensity"] if has_intensity else \
                (np.asarray(a["red"], float) + a["green"] + a["blue"]) / 3.0
            store.add_points(s[keep], t[keep], chunk.z[keep],
                             intensity=np.asarray(value, np.float32)[keep])
        net = None
        if cc.method == "unet":
            from roadmetry.cracks import unet

            net = unet.load(cc.weights)
        for k, cols in store.windows():
            _tile(out, k, cols, cc, n_t, net)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return out


def _surface_height(grids: SurveyGrids):
    """A function of (s, t) giving the median height of the 1 m cell each point lies in
    (NaN outside the grid or in an empty cell)."""
    spec = spec_of(grids.stations_m, grids.t_m)
    z = grids.stats["z_median_m"]

    def at(ss, tt):
        i = np.floor((ss - spec.s0_m) / spec.cell_s_m).astype(np.int64)
        j = np.floor((tt - spec.t0_m) / spec.cell_t_m).astype(np.int64)
        ok = (i >= 0) & (i < z.shape[0]) & (j >= 0) & (j < z.shape[1])
        out = np.full(len(ss), np.nan)
        out[ok] = z[i[ok], j[ok]]
        return out
    return at


def _tile(out: CrackSurvey, k: int, cols: dict, cc, n_t: int, net) -> None:
    """Image tile ``k``, find its cracks and count them into ``out``'s mesh."""
    gsd, cell = out.gsd_m, cc.cell_m
    s0 = k * cc.tile_m
    per_tile = int(round(cc.tile_m / cell))
    c0 = k * per_tile
    c1 = min(c0 + per_tile, out.branches.shape[0])
    if c1 <= c0:
        return
    shape = (int(round(n_t * cell / gsd)), int(round((c1 - c0) * cell / gsd)))
    img = point_image(cols["s"], cols["t"], cols["intensity"], s0_m=s0, t0_m=out.t0_m,
                      gsd_m=gsd, shape=shape)
    # every imaged pixel of the mesh's cells (a section takes the cells it covers by the
    # share of each inside it)
    valid = np.isfinite(img.values)
    if valid.sum() < 100:
        return
    grey = img.grey()
    grey = np.where(np.isfinite(grey), grey, float(np.nanmedian(grey[valid])))
    cm = find_cracks(grey, gsd_m=gsd, cfg=cc, valid=valid, net=net)
    # rows run along t, columns along s: the mesh's (s, t) cells are its transposed ones
    cells = cm.cells
    n = c1 - c0
    out.branches[c0:c1] = cells.branches.T[:n, :n_t]
    out.area_m2[c0:c1] = cells.area_m2.T[:n, :n_t]
    out.length_m[c0:c1] = cells.length_m.T[:n, :n_t]
    for line, length, width in zip(cm.lines, cm.length_m, cm.width_mm):
        out.lines.append(np.column_stack([s0 + line[:, 0] * gsd, out.t0_m + line[:, 1] * gsd]))
        out.line_length_m.append(float(length))
        out.line_width_mm.append(float(width))
