# SPDX-License-Identifier: BSD-3-Clause
"""The survey's first steps: the cloud opened, the path read and cleaned (or a
centreline derived), the road frame built, the points mapped into it chunk by chunk,
bucketed into station windows and gridded window by window (:func:`grid_survey`); and the
points written back with their station and offset (:func:`frame_to_las`,
:func:`write_point_deviation`)."""

from __future__ import annotations

import logging
import os
import shutil
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numba
import numpy as np

from roadmetry import __version__
from roadmetry.checks import grid_fits
from roadmetry.cluster import ordered_results
from roadmetry.config import RoadmetryConfig, dump_config
from roadmetry.errors import ConfigError, CRSError, InputError, PathError
from roadmetry.export import atomic_file, check_output
from roadmetry.export.grid import GridOutputs, GridTiffWriter
from roadmetry.export.las import STANDARD, FrameLasWriter
from roadmetry.export.outputs import write_table
from roadmetry.export.view import path_table
from roadmetry.io import CloudReader, iter_points, open_cloud
from roadmetry.io.crs import crs_label, crs_units_m, same_crs
from roadmetry.road.centreline import derive_centreline, occupancy
from roadmetry.road.frame import RoadFrame, frame_for
from roadmetry.road.path import CleanPath, RoadPath, assign_passes, clean_path, read_path
from roadmetry.road.windows import (
    WindowStore,
    is_url,
    map_windows,
    publish_window,
    read_window,
    remove_shared,
    remove_window,
)
from roadmetry.surface.deviation import reference_at
from roadmetry.surface.grid import ATTR_STATS, Z_STATS, GridSpec, SurfaceGrid, grid_points
from roadmetry.surface.rings import RingCalibration, RingSums, ring_biases
from roadmetry.surface.survey_grid import PROFILE_STATS, GridAssembler, SurveyGrids

log = logging.getLogger(__name__)


@dataclass
class Survey:
    """What the first steps establish: the cloud, its header, the cleaned path and the frame."""

    reader: CloudReader
    info: object
    path: CleanPath
    reference: RoadPath  # metres
    frame: RoadFrame


@dataclass
class FrameOutput:
    """What :func:`frame_to_las` wrote (name -> path) and its summary."""

    outputs: dict[str, Path] = field(default_factory=dict)
    summary: dict = field(default_factory=dict)


# --------------------------------------------------------------------------- steps


def open_survey_cloud(cloud, config: RoadmetryConfig, *, columns=None) -> CloudReader:
    """A reader for a file, or the reader given (e.g. an in-memory ArrayReader)."""
    if isinstance(cloud, CloudReader):
        return cloud
    r = config.read
    return open_cloud(cloud, crs=r.crs, units=r.units, z_units=r.z_units, columns=columns)


def load_path(path_file, info, config: RoadmetryConfig, *, path_format=None, timestamps=None,
              reader: CloudReader | None = None) -> CleanPath:
    """Read and clean the path, in metres; derive a centreline when no path file is given.

    ``path_file`` may also be a :class:`~roadmetry.road.path.RoadPath` already in metres.
    """
    if path_file is None:
        raw = derive_path(reader, config)
    elif isinstance(path_file, RoadPath):
        raw = path_file
    else:
        raw = read_path(path_file, fmt=path_format, timestamps=timestamps)
        if raw.crs is not None and info.crs is not None and not same_crs(raw.crs, info.crs):
            raise CRSError(f"{path_file}: the path is in {crs_label(raw.crs)} but the cloud in "
                           f"{crs_label(info.crs)}; reproject the path to the cloud's CRS "
                           f"(e.g. ogr2ogr -t_srs {crs_label(info.crs)})")
        factor = crs_units_m(raw.crs)[0] if raw.crs is not None else info.xy_unit_m
        raw = raw.scaled(factor)
    p = config.path
    return clean_path(raw, min_spacing_m=p.min_pose_spacing_m,
                      reversal_angle_deg=p.reversal_angle_deg, turn_length_m=p.turn_length_m,
                      gap_distance_m=p.gap_distance_m, gap_time_s=p.gap_time_s,
                      min_pass_length_m=p.min_pass_length_m)


def derive_path(reader: CloudReader, config: RoadmetryConfig) -> RoadPath:
    """A centreline from the points' occupancy (one pass over the cloud)."""

    c = config.centreline
    keys, counts, origin = [], [], None
    for chunk in iter_points(reader, chunk_points=config.read.chunk_points,
                             drop_invalid=config.read.drop_invalid):
        if origin is None:  # one grid for every chunk
            origin = (np.floor(chunk.x.min()), np.floor(chunk.y.min()))
        k, n = occupancy(chunk.x, chunk.y, cell_m=c.cell_m, origin=origin)
        keys.append(k)
        counts.append(n)
    uniq, inv = np.unique(np.vstack(keys), axis=0, return_inverse=True)
    total = np.bincount(inv.ravel(), weights=np.concatenate(counts)).astype(np.int64)
    line = derive_centreline(uniq, total, origin=origin, cell_m=c.cell_m,
                             min_points_per_cell=c.min_points_per_cell, step_m=c.step_m,
                             max_other_fraction=c.max_other_fraction)
    return replace(line, source=f"derived from {reader.path}")


def build_frame(reference: RoadPath, config: RoadmetryConfig) -> RoadFrame:
    """The road frame along ``reference`` with the configured frame settings."""
    return frame_for(reference, config.frame)


def check_overlap(info, frame: RoadFrame, source) -> None:
    """Refuse a path whose corridor misses the cloud's extent (header bounds)."""
    if info.mins is None:
        return
    W = frame.half_width_m
    lo = frame.nodes.min(axis=0) - W
    hi = frame.nodes.max(axis=0) + W
    if hi[0] < info.mins[0] or lo[0] > info.maxs[0] or hi[1] < info.mins[1] or \
            lo[1] > info.maxs[1]:
        raise PathError(
            f"{source}: the path does not overlap the cloud (path x {lo[0]:.1f}..{hi[0]:.1f}, "
            f"y {lo[1]:.1f}..{hi[1]:.1f} m; cloud x {info.mins[0]:.1f}..{info.maxs[0]:.1f}, "
            f"y {info.mins[1]:.1f}..{info.maxs[1]:.1f} m); check that both use the same CRS "
            "and units")


def prepare(cloud, path_file, config: RoadmetryConfig, *, path_format=None, timestamps=None,
            columns=None) -> Survey:
    """Open the cloud, read and clean the path, build the frame; all checks before work."""
    reader = open_survey_cloud(cloud, config, columns=columns)
    info = reader.info()
    if info.point_count == 0:
        raise InputError(f"{reader.path}: the cloud holds no points; give a non-empty cloud")
    cleaned = load_path(path_file, info, config, path_format=path_format,
                        timestamps=timestamps, reader=reader)
    k = config.path.reference_pass
    if k >= len(cleaned.passes):
        raise ConfigError(f"path.reference_pass = {k}, but the path has {len(cleaned.passes)} "
                          "pass(es)")
    reference = cleaned.passes[k]
    frame = build_frame(reference, config)
    check_overlap(info, frame, reference.source or path_file or reader.path)
    return Survey(reader, info, cleaned, reference, frame)


def pass_ids(chunk, survey: Survey, source: str) -> np.ndarray:
    """Each point's pass: from the trajectory's passes by time, or from point_source_id."""
    n = len(chunk)
    passes = survey.path.passes
    timed = len(passes) > 1 and all(p.time_s is not None for p in passes)
    if source in ("auto", "trajectory") and timed and "gps_time" in chunk.attrs:
        return assign_passes(chunk.attrs["gps_time"], passes).astype(np.int32)
    if source == "trajectory":
        raise PathError("grid.pass_source = trajectory needs a timed path with several passes "
                        "and points with gps_time")
    if source in ("auto", "point_source_id") and "point_source_id" in chunk.attrs:
        return chunk.attrs["point_source_id"]
    return np.zeros(n, dtype=np.int32)


def frame_chunks(survey: Survey, config: RoadmetryConfig, progress=None, timers=None):
    """Yield (chunk inside the frame, s, t) for every chunk of the cloud.

    ``timers`` (a dict), when given, accumulates the wall and CPU seconds (all threads)
    spent in the frame step.
    """
    total = inside = 0
    for chunk in iter_points(survey.reader, chunk_points=config.read.chunk_points,
                             drop_invalid=config.read.drop_invalid):
        tf, cf = time.perf_counter(), time.process_time()
        s, t, ok = survey.frame.to_road(chunk.x, chunk.y)
        n_in = int(ok.sum())
        if 0 < n_in < len(chunk):
            chunk, s, t = chunk.select(ok), s[ok], t[ok]
        if timers is not None:
            _tick(timers, "frame", tf, cf)
        total += len(ok)
        inside += n_in
        if progress is not None:
            progress(len(ok))
        if n_in:
            yield chunk, s, t
    if inside == 0:
        raise PathError(f"{survey.reader.path}: none of its {total} points lies within "
                        f"{survey.frame.half_width_m:g} m of the path; check that path and cloud "
                        "use the same CRS and units, or widen frame.half_width_m")


# --------------------------------------------------------------------------- jobs


def _tick(timers: dict, name: str, wall0: float, cpu0: float) -> None:
    timers[name] = timers.get(name, 0.0) + time.perf_counter() - wall0
    timers["cpu_" + name] = timers.get("cpu_" + name, 0.0) + time.process_time() - cpu0


def input_files(*items):
    """The input files among clouds, readers and paths (to protect them from outputs)."""
    return tuple(i.path if isinstance(i, CloudReader) else i for i in items
                 if isinstance(i, (str, Path, CloudReader)))


def bucket_survey(survey: Survey, store: WindowStore, config: RoadmetryConfig, progress=None,
                  timers=None) -> dict:
    """Map every chunk into the frame and add it to the window store.

    Returns which attributes the points carry, the pass ids seen (per-pass grids only) and,
    where the points carry their laser (``ring``) and ``grid.ring_calibration`` is on, the
    lasers' height biases (:mod:`roadmetry.surface.rings`; else None).
    """
    kept = {"has_rgb": None, "has_intensity": None, "passes": set(), "rings": None}
    per_pass = config.grid.per_pass is not False  # None (auto): decided once the passes are known
    sums = None
    length = survey.frame.length_m
    covered = np.zeros(max(1, int(np.ceil(length))), dtype=bool)  # metres of path with points
    for chunk, s, t in frame_chunks(survey, config, progress, timers):
        a = chunk.attrs
        inside = (s >= 0) & (s < length)
        covered[np.floor(s[inside]).astype(np.int64)] = True
        if kept["has_rgb"] is None:
            kept["has_rgb"] = all(c in a for c in ("red", "green", "blue"))
            kept["has_intensity"] = "intensity" in a
            if config.grid.ring_calibration and "ring" in a:
                sums = RingSums(*config.grid.ring_cell_m)
        passes = pass_ids(chunk, survey, config.grid.pass_source) if per_pass else None
        if per_pass:
            kept["passes"].update(np.unique(passes).tolist())
        tb, cb = time.perf_counter(), time.process_time()
        rgb = kept["has_rgb"]
        if sums is not None:
            sums.add(s, t, chunk.z, a["ring"], passes)
        store.add_points(s, t, chunk.z,
                         intensity=a.get("intensity") if kept["has_intensity"] else None,
                         red=a.get("red") if rgb else None, green=a.get("green") if rgb else None,
                         blue=a.get("blue") if rgb else None, ring=a.get("ring") if sums else None,
                         **{"pass": passes})
        if timers is not None:
            _tick(timers, "bucket", tb, cb)
    share = float(covered.mean())
    kept["path_covered_pct"] = round(100 * share, 1)
    if share < config.path.min_cloud_coverage:
        raise PathError(
            f"{survey.reference.source or '--path'}: the cloud covers {covered.sum()} of the "
            f"path's {length:.0f} m ({100 * share:.0f} %); the path and the cloud are not of one "
            "survey, or the path runs far past it: trim the path to the surveyed road (or "
            f"--set path.min_cloud_coverage=0 to run on the {100 * share:.0f} %)")
    kept["passes"] = sorted(p for p in kept["passes"] if p >= 0)
    if config.grid.per_pass is None and len(kept["passes"]) < 2:
        kept["passes"] = []
    if sums is not None:
        cal = ring_biases(*sums.means())
        kept["rings"] = cal if len(cal.lasers) >= 2 else None
    return kept


def grid_window(cols: dict, spec: GridSpec, *, has_rgb: bool, has_intensity: bool,
                passes: list[int], fine: GridSpec | None = None,
                rings: RingCalibration | None = None):
    """The grid of one station window, and of each pass in it (``passes`` empty: none);
    with ``fine``, also the fine profile grid (:data:`PROFILE_STATS`) as a third, and
    that of each pass as a fourth. With ``rings``, each point's laser bias is taken out of
    its height first."""
    if rings is not None and "ring" in cols:
        cols = cols | {"z": cols["z"] - rings.of(cols["ring"])}
    rgb = np.column_stack([cols["red"], cols["green"], cols["blue"]]) if has_rgb else None
    inten = cols["intensity"] if has_intensity else None
    whole = grid_points(cols["s"], cols["t"], cols["z"], spec=spec, intensity=inten, rgb=rgb)[0]
    per_pass = []
    if passes:
        rank = np.searchsorted(passes, cols["pass"])
        rank = np.where(np.isin(cols["pass"], passes), rank, -1)
        per_pass = grid_points(cols["s"], cols["t"], cols["z"], spec=spec, intensity=inten,
                               rgb=rgb, group=rank, n_groups=len(passes))
    if fine is None:
        return whole, per_pass

    def profile(g):
        return SurfaceGrid(g.spec, {k: g.stats[k] for k in PROFILE_STATS})

    g = grid_points(cols["s"], cols["t"], cols["z"], spec=fine)[0]
    fine_pass = []
    if passes:  # each pass's fine grid too: the passes are aligned before they are combined
        fine_pass = [profile(f) for f in grid_points(cols["s"], cols["t"], cols["z"],
                                                     spec=fine, group=rank,
                                                     n_groups=len(passes))]
    return whole, per_pass, profile(g), fine_pass


@dataclass
class GridLayout:
    """The survey's grids: the 1 m grid (``spec``, statistics ``names``, ``step`` of its
    columns a station window) and the fine profile grid (``fine``, ``fine_step``; None
    and 0 without)."""

    spec: GridSpec
    names: tuple[str, ...]
    step: int
    fine: GridSpec | None = None
    fine_step: int = 0

    def window(self, k: int):
        """Window ``k``'s 1 m and fine specs; None where it lies outside the grid."""
        spec = self.spec
        i0 = min(max(k * self.step, 0), spec.n_s)
        i1 = min(max(k * self.step + self.step, 0), spec.n_s)
        if i1 <= i0:  # stations before 0 or beyond the end: outside the grid
            return None
        sub = None
        if self.fine is not None:
            f0 = min(max(k * self.fine_step, 0), self.fine.n_s)
            sub = self.fine.columns(f0, min(f0 + self.fine_step, self.fine.n_s))
        return spec.columns(i0, i1), sub


def grid_layout(survey: Survey, config: RoadmetryConfig, kept: dict, *,
                profile_grid: bool) -> GridLayout:
    """The grids' cells over the frame, and their statistics (intensity and colour where
    the points carry them)."""
    g = config.grid
    spec = GridSpec.for_road(0.0, survey.frame.length_m, survey.frame.half_width_m,
                             cell_s_m=g.cell_s_m, cell_t_m=g.cell_t_m)
    names = Z_STATS + (("intensity_mean",) if kept["has_intensity"] else ()) + \
        (ATTR_STATS[1:] if kept["has_rgb"] else ())
    step = int(round(config.run.window_m / g.cell_s_m))
    if not profile_grid:
        return GridLayout(spec, names, step)
    dx = config.profiles.longitudinal_dx_m
    fine = GridSpec.for_road(0.0, survey.frame.length_m, survey.frame.half_width_m,
                             cell_s_m=dx, cell_t_m=g.cell_t_m)
    fine_step = int(round(config.run.window_m / dx))
    if abs(config.run.window_m / dx - fine_step) > 1e-6:
        raise ConfigError(f"run.window_m ({config.run.window_m}) must be a whole multiple of "
                          f"profiles.longitudinal_dx_m ({dx})")
    return GridLayout(spec, names, step, fine, fine_step)


class GridFiles:
    """grid.tif and grid.csv, each pass's grid_pass_<id>.tif and grid_passes.csv, and with
    a fine grid profile_grid.tif and each pass's profile_grid_pass_<id>.tif; written window
    by window, closed together."""

    def __init__(self, folder: Path, layout: GridLayout, passes):
        self.grids = GridOutputs(folder, layout.spec, layout.names, passes)
        self.fine = [] if layout.fine is None else \
            [GridTiffWriter(folder / "profile_grid.tif", layout.fine, PROFILE_STATS)] + \
            [GridTiffWriter(folder / f"profile_grid_pass_{p}.tif", layout.fine, PROFILE_STATS,
                            tags={"PASS": str(p)}) for p in passes]

    def write(self, grids) -> None:
        self.grids.write(grids[0], grids[1])
        if self.fine:
            for w, g in zip(self.fine, [grids[2], *grids[3]]):
                w.write(g)

    def close(self) -> None:
        self.grids.close()
        for w in self.fine:
            w.close()


def grid_window_files(files, z_ref_m: float, specs, *, has_rgb, has_intensity, passes,
                      rings, threads: int = 1):
    """A Dask task: one station window's grids from its spilled columns (``files``, on a
    folder every worker reads), as :func:`grid_survey` grids it in one process."""
    if threads:
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    cols = read_window(files, z_ref_m)
    return grid_window(cols, specs[0], has_rgb=has_rgb, has_intensity=has_intensity,
                       passes=passes, fine=specs[1], rings=rings)


def _windows_on_cluster(client, store: WindowStore, layout, kept, threads: int,
                        shared: str | None = None):
    """The windows' grids as tasks on ``client``, in station order (see
    :func:`grid_window_files`); each window's files are removed once its grids are in.
    ``shared``: an fsspec URL the windows are copied to for the workers (else they read
    the store's scratch folder)."""
    store.spill_all()
    token = os.urandom(6).hex()
    jobs = []
    for k in store.window_keys:
        files = store.window_files(k)
        specs = layout.window(k)
        if specs is None:
            remove_window(files)
            continue
        if shared is not None:
            files = publish_window(files, shared)
        fut = client.submit(grid_window_files, files, store.z_ref_m, specs,
                            has_rgb=kept["has_rgb"], has_intensity=kept["has_intensity"],
                            passes=kept["passes"], rings=kept["rings"], threads=threads,
                            key=f"roadmetry-grid-window-{k}-{token}", pure=False)
        jobs.append((files, fut))
    for (files, _), grids in zip(jobs, ordered_results(f for _, f in jobs)):
        remove_window(files)
        yield grids, 0.0


def grid_survey(survey: Survey, out_dir: Path, config: RoadmetryConfig, progress=None, *,
                profile_grid: bool = False, client=None,
                window_progress=None) -> tuple[SurveyGrids | None, dict]:
    """Map, bucket and grid the cloud; write grid.tif, grid.csv (and per-pass grids; with
    ``profile_grid`` the fine grid of the longitudinal profiles, profile_grid.tif).

    With ``client`` (a :class:`distributed.Client`) the station windows are gridded as
    Dask tasks: the windows are spilled to ``run.scratch`` (default: the output's own
    temporary folder), which every worker must read (a folder on a shared filesystem, or
    an fsspec URL such as ``s3://bucket/scratch``, to which each window is copied), and
    each task returns its window's grids; the grids are assembled here in station order,
    so the outputs are those of one process. ``window_progress(done, total)`` after each
    window's grids are in.

    Returns the grids in memory (with ``profile_grid``; else None) and the counts and
    timings of the steps (``summary.json``).
    """
    if config.run.threads:
        numba.set_num_threads(config.run.threads)
    g = config.grid
    n_s = survey.frame.length_m / g.cell_s_m
    n_t = 2 * survey.frame.half_width_m / g.cell_t_m
    fine = survey.frame.length_m / config.profiles.longitudinal_dx_m if profile_grid else 0
    grid_fits((n_s + fine) * n_t, cell_s_m=g.cell_s_m, cell_t_m=g.cell_t_m,
              shape=(max(n_s, fine), n_t))
    t0 = time.perf_counter()
    scratch, shared = out_dir / ".windows", None
    if client is not None and config.run.scratch is not None:
        place = f"roadmetry-{os.getpid()}-{os.urandom(4).hex()}"
        if is_url(config.run.scratch):  # spilled here, copied there for the workers
            shared = f"{config.run.scratch.rstrip('/')}/{place}"
        else:
            scratch = Path(config.run.scratch) / place
    store = WindowStore(window_m=config.run.window_m, scratch=scratch,
                        memory_points=config.run.memory_points)
    timers: dict[str, float] = {}
    kept = bucket_survey(survey, store, config, progress, timers)
    t_read_frame = time.perf_counter() - t0
    layout = grid_layout(survey, config, kept, profile_grid=profile_grid)

    def one_window(item):
        k, cols = item
        specs = layout.window(k)
        if specs is None:
            return None
        c0 = time.thread_time()
        grids = grid_window(cols, specs[0], has_rgb=kept["has_rgb"],
                            has_intensity=kept["has_intensity"], passes=kept["passes"],
                            fine=specs[1], rings=kept["rings"])
        return grids, time.thread_time() - c0

    cpu_grid = t_write = 0.0
    t_windows = time.perf_counter()
    files = GridFiles(out_dir, layout, kept["passes"])
    memory = GridAssembler(layout.spec, layout.names, kept["passes"], layout.fine) \
        if profile_grid else None
    n_windows = sum(layout.window(k) is not None for k in store.window_keys)
    results = _windows_on_cluster(client, store, layout, kept, config.run.threads or 1,
                                  shared) if client is not None else \
        map_windows(one_window, store.windows(), workers=config.run.threads or os.cpu_count()
                    or 1)
    try:
        done = 0
        for result in results:
            if result is not None:
                done += 1
                if window_progress is not None:
                    window_progress(done, n_windows)
                grids, seconds = result
                cpu_grid += seconds
                tw = time.perf_counter()
                files.write(grids)
                if memory is not None:
                    memory.write(*grids)
                t_write += time.perf_counter() - tw
    finally:
        tw = time.perf_counter()
        files.close()
        t_write += time.perf_counter() - tw
        if client is not None:  # the spilled windows, all read by now
            shutil.rmtree(scratch, ignore_errors=True)
            if shared is not None:
                remove_shared(shared)
    if kept["rings"] is not None:
        write_ring_calibration(kept["rings"], out_dir / "ring_calibration.csv")
    spec = layout.spec
    stats = {"points_in_frame": store.total, "points_spilled": store.spilled,
             "cells_filled": files.grids.cells, "cells_total": spec.n_s * spec.n_t,
             "path_covered_pct": kept["path_covered_pct"],
             "grid_shape": [spec.n_s, spec.n_t], "pass_ids": kept["passes"],
             "seconds_read_frame_bucket": round(t_read_frame, 3),
             "seconds_frame": round(timers.get("frame", 0.0), 3),
             "seconds_bucket": round(timers.get("bucket", 0.0), 3),
             "seconds_grid_write": round(time.perf_counter() - t_windows, 3),
             "seconds_write": round(t_write, 3),
             "cpu_seconds_frame": round(timers.get("cpu_frame", 0.0), 3),
             "cpu_seconds_bucket": round(timers.get("cpu_bucket", 0.0), 3),
             "cpu_seconds_grid": round(cpu_grid, 3),
             "seconds_total": round(time.perf_counter() - t0, 3)}
    if kept["rings"] is not None:
        cal = kept["rings"]
        stats["ring_calibration"] = {
            "lasers": len(cal.lasers), "max_abs_bias_mm": round(1000 * float(
                np.max(np.abs(cal.bias_m))), 2),
            "rms_bias_mm": round(1000 * float(np.sqrt(np.mean(cal.bias_m ** 2))), 2),
            "residual_mm": round(1000 * cal.residual_m, 2)}
    grids = memory.grids() if memory is not None else None
    if grids is not None:
        grids = replace(grids, rings=kept["rings"])
    return grids, stats


def write_ring_calibration(cal: RingCalibration, path: Path) -> None:
    """ring_calibration.csv: each laser's height bias (mm, taken out of its points) and the
    points and cells it was estimated from."""
    with atomic_file(path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        fh.write("ring,bias_mm,points,cells\n")
        for r, b, n, c in zip(cal.lasers, cal.bias_m, cal.points, cal.cells):
            fh.write(f"{int(r)},{1000 * b:.2f},{int(n)},{int(c)}\n")


def write_reference(survey: Survey, path: Path) -> None:
    """The frame's nodes: station and world coordinates in the survey CRS's units."""
    write_table(path, path_table(survey.frame, survey.info.xy_unit_m))


def survey_summary(survey: Survey) -> dict:
    info = survey.info
    p = survey.path
    return {
        "software": f"roadmetry {__version__}",
        "cloud": str(info.path), "format": info.format, "points": info.point_count,
        "crs": crs_label(info.crs),
        "crs_wkt": info.crs.to_wkt() if info.crs is not None else None,
        "xy_unit_m": info.xy_unit_m, "z_unit_m": info.z_unit_m,
        "path": survey.reference.source, "path_kind": survey.reference.kind,
        "path_poses": p.input_poses, "poses_dropped": p.dropped_poses,
        "passes": len(p.passes),
        "pass_lengths_m": [round(x.length_m, 2) for x in p.passes],
        "gaps": [[{"station_m": round(g.station_m, 2), "distance_m": round(g.distance_m, 2),
                   "duration_s": g.duration_s} for g in gaps] for gaps in p.gaps],
        "frame_length_m": round(survey.frame.length_m, 3),
        "half_width_m": survey.frame.half_width_m,
    }


def frame_to_las(cloud, path_file, out, config: RoadmetryConfig, *, overwrite: bool = False,
                 path_format=None, timestamps=None, columns=None, progress=None) -> FrameOutput:
    """Points inside the frame, written to LAS/LAZ with station_m and offset_m dimensions."""
    check_output(out, overwrite=overwrite, inputs=input_files(cloud, path_file))
    survey = prepare(cloud, path_file, config, path_format=path_format, timestamps=timestamps,
                     columns=columns)
    config_out = Path(str(out) + ".config.yaml")
    check_output(config_out, overwrite=overwrite)
    with atomic_file(out, overwrite=overwrite) as tmp, \
            atomic_file(config_out, overwrite=overwrite) as tmp_config:
        written = write_frame_points(survey, config, tmp, progress=progress,
                                     compress=str(out).lower().endswith(".laz"))
        tmp_config.write_text(dump_config(config), encoding="utf-8")
    return FrameOutput({"points": Path(out), "config": config_out},
                     survey_summary(survey) | {"points_in_frame": written})


def write_frame_points(survey: Survey, config: RoadmetryConfig, path, *, compress: bool,
                       progress=None, add=None) -> int:
    """Every point in the frame to LAS/LAZ ``path``, in the input's CRS and units, with
    ``station_m`` and ``offset_m``; ``add(chunk, s, t)`` may put more attributes on each
    chunk first (they become extra dimensions). Returns the points written."""
    info = survey.info
    writer = None
    written = 0
    try:
        for chunk, s, t in frame_chunks(survey, config, progress):
            if add is not None:
                add(chunk, s, t)
            if writer is None:
                extra = {k: v.dtype for k, v in chunk.attrs.items()
                         if k not in STANDARD and k != "scan_angle"}
                lo = np.floor(np.array([chunk.x.min() / info.xy_unit_m,
                                        chunk.y.min() / info.xy_unit_m, 0.0]))
                writer = FrameLasWriter(path, crs=info.crs, xy_unit_m=info.xy_unit_m,
                                        z_unit_m=info.z_unit_m,
                                        has_rgb=all(c in chunk.attrs for c in
                                                    ("red", "green", "blue")),
                                        extra=extra, offsets=lo, compress=compress)
            writer.write(chunk, s, t)
            written += len(chunk)
    finally:
        if writer is not None:
            writer.close()
    return written


def gridded_z(chunk, grids: SurveyGrids) -> np.ndarray:
    """A chunk's heights as they were gridded: less each point's laser bias where the
    lasers were calibrated (``grids.rings``)."""
    if grids.rings is not None and "ring" in chunk.attrs:
        return chunk.z - grids.rings.of(chunk.attrs["ring"])
    return chunk.z


def write_point_deviation(survey: Survey, grids: SurveyGrids, reference_m, stations_m,
                          config: RoadmetryConfig, path) -> int:
    """Every point in the frame with station_m, offset_m and deviation_m (z minus the
    reference ``reference_m`` at ``stations_m`` x the grids' offsets, bilinear; NaN off the
    lanes), in the input's CRS and units. With the passes aligned, each point is first
    moved by its pass's correction."""
    ref = reference_at(reference_m, stations_m, grids.t_m)  # built once, used for every chunk
    corr = grids.alignment

    def add(chunk, s, t):
        z = gridded_z(chunk, grids)
        if corr:  # a point of an aligned pass: moved as its pass's grids were
            pid = pass_ids(chunk, survey, config.grid.pass_source)
            t = np.array(t, dtype=float)
            z = np.array(z, dtype=float)
            for p, c in corr.items():
                m = pid == p
                if m.any():
                    dt, dz, roll = c.at(s[m])
                    t[m] = t[m] - dt
                    z[m] = z[m] - dz - roll * t[m]
        chunk.attrs["deviation_m"] = z - ref(s, t)

    return write_frame_points(survey, config, path, compress=True, add=add)
