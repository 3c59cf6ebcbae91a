# SPDX-License-Identifier: BSD-3-Clause
"""``run``: the method, step by step.

1. ingest and survey: raw scans are mapped first (:func:`roadmetry.scans.job.run_map`),
   a folder of drone images reconstructed first (:func:`roadmetry.photo.job.run_photo`);
   a point cloud is read as it is;
2. the path read and cleaned, the road frame built (:func:`~roadmetry.pipeline.survey.prepare`);
3. the points mapped into the frame and gridded by station window
   (:func:`~roadmetry.pipeline.survey.grid_survey`);
4. the passes aligned to one another (:func:`roadmetry.surface.align.align_grids`);
5. lanes, reference and deviation, deformation regions, profiles and sections
   (:func:`roadmetry.pipeline.analysis.analyse`);
6. the outputs: tables, profiles, rasters, the GeoPackage and the report.

Every stage's result is passed on in memory and returned in :class:`RunResult`; the
output folder appears whole or not at all.
"""

from __future__ import annotations

import json
import shutil
import time
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path

from roadmetry.cluster import cluster_client
from roadmetry.config import RoadmetryConfig, dump_config
from roadmetry.export import atomic_dir, check_output
from roadmetry.export import outputs as out
from roadmetry.export.grid import stored_grid
from roadmetry.export.view import RunView, crs_of, recorded_frame
from roadmetry.io import CloudReader
from roadmetry.photo.images import is_image_folder
from roadmetry.photo.job import run_photo
from roadmetry.pipeline.analysis import Analysis, analyse
from roadmetry.pipeline.cracking import measure_cracks
from roadmetry.pipeline.survey import (
    Survey,
    grid_survey,
    input_files,
    open_survey_cloud,
    prepare,
    survey_summary,
    write_point_deviation,
    write_reference,
)
from roadmetry.report.html import export_run
from roadmetry.scans import is_scan_input
from roadmetry.scans.job import run_map
from roadmetry.surface.align import align_grids, alignment_summary
from roadmetry.surface.survey_grid import SurveyGrids


@dataclass
class RunInputs:
    """What a survey is given.

    ``source``: a point cloud (a file, or a :class:`~roadmetry.io.CloudReader`), raw scans
    (a ROS bag, a pcap, a folder of scans: mapped first) or a folder of drone images
    (reconstructed first). ``path``: a trajectory or centreline file, or a
    :class:`~roadmetry.road.path.RoadPath` in metres (None: the map's trajectory, the
    reconstruction's path, or a centreline derived from the points); ``path_format``,
    ``timestamps`` and ``columns`` say how to read the path and a text cloud.
    Raw scans: ``gnss`` and ``imu`` files, the bag's ``topic``, Ouster ``meta``, Velodyne
    ``model``. Images: camera ``poses``, ground control ``gcps``, the survey ``crs``,
    vehicle ``masks`` (a folder) or a ``detector`` (``yolo:MODEL.pt``).
    """

    source: object
    path: object = None
    path_format: str | None = None
    timestamps: object = None
    columns: dict | None = None
    gnss: tuple = ()
    imu: tuple = ()
    topic: str | None = None
    meta: object = None
    model: str | None = None
    poses: object = None
    gcps: object = None
    crs: str | None = None
    masks: object = None
    detector: str | None = None

    @property
    def kind(self) -> str:
        """``cloud``, ``scans`` or ``images``."""
        if isinstance(self.source, CloudReader):
            return "cloud"
        if is_image_folder(self.source):
            return "images"
        return "scans" if is_scan_input(self.source) else "cloud"


@dataclass
class RunResult:
    """What a run wrote (name -> path) and its summary (``summary.json``), with every
    stage's result: the survey (cloud, path, frame), the grids in memory and the analysis
    (None for a grid-only run)."""

    outputs: dict[str, Path] = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    survey: Survey | None = None
    grids: SurveyGrids | None = None
    analysis: Analysis | None = None


def run(inputs, config: RoadmetryConfig, *, out_dir, overwrite: bool = False, progress=None,
        with_summary: bool = True, analysis: bool = True, client=None,
        window_progress=None) -> RunResult:
    """Run the method on a survey into ``out_dir`` (see the module docstring).

    ``inputs``: :class:`RunInputs`, or what its ``source`` takes. ``progress``: a function
    of the number of points returning a context manager that yields the function to call
    with each chunk's count (e.g. a progress bar); ``window_progress``: called with (station
    windows gridded, windows in all) after each window. ``analysis`` false: frame and grid only;
    ``with_summary`` false: without path.csv and summary.json (``roadmetry grid``).
    ``client``: a :class:`distributed.Client` whose workers grid the station windows;
    without one, ``run.workers`` starts a local cluster for the run and ``run.scheduler``
    (or ``DASK_SCHEDULER_ADDRESS``) connects to an existing one
    (:func:`roadmetry.cluster.cluster_client`); else everything runs in this process.
    Raw scans and images are mapped or reconstructed beside ``out_dir`` first and kept in
    it as ``map/`` or ``photo/``.

    Examples
    --------
    See docs/api.md, which runs it on a simulated survey.
    """
    inputs = inputs if isinstance(inputs, RunInputs) else RunInputs(inputs)
    out_dir = Path(out_dir)
    with cluster_client(workers=config.run.workers, scheduler=config.run.scheduler,
                        client=client) as dask_client:
        return _run(inputs, config, out_dir, overwrite=overwrite, progress=progress,
                    with_summary=with_summary, analysis=analysis, client=dask_client,
                    window_progress=window_progress)


def _run(inputs: RunInputs, config: RoadmetryConfig, out_dir: Path, *, overwrite, progress,
         with_summary, analysis, client, window_progress=None) -> RunResult:
    cloud, path, front, kept_as = acquire(inputs, config, out_dir, overwrite=overwrite,
                                          client=client)
    result = None
    try:
        reader = open_survey_cloud(cloud, config, columns=inputs.columns)
        bar = progress(reader.info().point_count) if progress is not None else nullcontext()
        with bar as advance:
            result = run_survey(reader, path, out_dir, config, overwrite=overwrite,
                                path_format=inputs.path_format, timestamps=inputs.timestamps,
                                progress=advance, with_summary=with_summary,
                                analysis=analysis, client=client,
                                window_progress=window_progress)
    finally:
        if front is not None:  # into the finished output; a failed run keeps none
            if result is not None and not (out_dir / kept_as).exists():
                shutil.move(str(front), str(out_dir / kept_as))
            else:
                shutil.rmtree(front, ignore_errors=True)
    return result


def acquire(inputs: RunInputs, config: RoadmetryConfig, out_dir: Path, *, overwrite: bool,
            client=None):
    """The point cloud and path of a survey: raw scans mapped and images reconstructed
    into a folder beside ``out_dir`` (``.<name>.map`` or ``.<name>.photo``), which the
    finished run takes in. Returns (cloud, path, that folder or None, its name in the
    run)."""
    kind = inputs.kind
    if kind == "cloud":
        return inputs.source, inputs.path, None, None
    check_output(out_dir, overwrite=overwrite, inputs=(inputs.source,))
    if kind == "images":
        where = out_dir.parent / f".{out_dir.name}.photo"
        run_photo(inputs.source, where, config, poses=inputs.poses, gcps=inputs.gcps,
                  crs=inputs.crs, masks=inputs.masks, detector=inputs.detector,
                  overwrite=True, client=client)
        return where / "cloud.laz", inputs.path or where / "path.csv", where, "photo"
    where = out_dir.parent / f".{out_dir.name}.map"
    run_map([inputs.source], where, config, gnss=inputs.gnss or (), imu=inputs.imu or (),
            topic=inputs.topic, meta=inputs.meta, model=inputs.model, overwrite=True)
    return where / "ground.laz", inputs.path or where / "trajectory.tum", where, "map"


def run_survey(cloud, path, out_dir, config: RoadmetryConfig, *, overwrite: bool = False,
               path_format=None, timestamps=None, columns=None, progress=None,
               with_summary: bool = True, analysis: bool = True, client=None,
               window_progress=None) -> RunResult:
    """Steps 2-6 on a point cloud (a file or a reader) and its path (see :func:`run`)."""
    check_output(out_dir, overwrite=overwrite, inputs=input_files(cloud, path))
    t0 = time.perf_counter()
    survey = prepare(cloud, path, config, path_format=path_format, timestamps=timestamps,
                     columns=columns)
    t_prepare = time.perf_counter() - t0
    out_dir = Path(out_dir)
    extra: list[str] = []
    with atomic_dir(out_dir, overwrite=overwrite) as tmp:
        grids, stats = grid_survey(survey, tmp, config, progress, profile_grid=analysis,
                                   client=client, window_progress=window_progress)
        result = RunResult({}, survey_summary(survey) | stats, survey, grids)
        (tmp / "config.yaml").write_text(dump_config(config), encoding="utf-8")
        if analysis:
            extra = measure(result, config, tmp, t0=t0, t_prepare=t_prepare)
        if with_summary:
            write_reference(survey, tmp / "path.csv")
            (tmp / "summary.json").write_text(json.dumps(result.summary, indent=2),
                                              encoding="utf-8")
        rc = config.report
        if analysis and with_summary and (rc.geopackage or rc.html):
            tw = time.perf_counter()
            extra += export_run(memory_view(result, dump_config(config)), tmp,
                                geopackage=rc.geopackage, report=rc.html,
                                map_cell_m=rc.map_cell_m)
            with open(tmp / "log.txt", "a", encoding="utf-8") as fh:
                fh.write(f"{'geopackage and report (after total)':<35s}"
                         f"{time.perf_counter() - tw:9.2f} s\n")
    pass_ids = stats["pass_ids"]
    names = ["grid.tif", "grid.csv", "config.yaml"] + \
        (["path.csv", "summary.json"] if with_summary else []) + extra + \
        [f"grid_pass_{p}.tif" for p in pass_ids] + (["grid_passes.csv"] if pass_ids else []) + \
        (["ring_calibration.csv"] if "ring_calibration" in stats else [])
    result.outputs = {n: out_dir / n for n in names}
    return result


def measure(result: RunResult, config: RoadmetryConfig, folder: Path, *, t0: float,
            t_prepare: float) -> list[str]:
    """Steps 4-6 on the gridded survey in ``result``: passes aligned, the analysis, its
    files and ``log.txt`` written into ``folder``; ``result`` takes the aligned grids, the
    analysis and their summary. Returns the names written."""
    survey, stats = result.survey, result.summary
    timers: dict[str, float] = {}
    tick = time.perf_counter()
    grids = align_grids(result.grids, config.align)
    if grids.alignment:
        timers["pass alignment"] = time.perf_counter() - tick
    has_intensity, has_rgb = "intensity_mean" in grids.stats, "red_mean" in grids.stats

    def cracks(lanes):
        return measure_cracks(survey, grids, lanes, config, scratch=folder / ".cracks",
                              has_intensity=has_intensity, has_rgb=has_rgb)

    found = analyse(grids, config, timers=timers, cracks=cracks,
                    survey_passes=max(len(survey.path.passes), len(stats["pass_ids"])))
    tw = time.perf_counter()
    written = write_measures(found, grids, survey, folder)
    timers["write"] = time.perf_counter() - tw
    if config.run.point_deviation:
        tw = time.perf_counter()
        write_point_deviation(survey, grids, found.deviation.reference_m,
                              found.deviation_stations_m, config, folder / "points.laz")
        written.append("points.laz")
        timers["point deviation"] = time.perf_counter() - tw
    result.grids, result.analysis = grids, found
    result.summary |= analysis_summary(found, grids) | profile_summary(config, found) | \
        {"seconds_analysis": {k: round(v, 3) for k, v in timers.items()}}
    log = [f"prepare (read header, path, frame)  {t_prepare:9.2f} s",
           f"read, frame, bucket               {stats['seconds_read_frame_bucket']:9.2f} s",
           f"grid and write grids              {stats['seconds_grid_write']:9.2f} s"]
    log += [f"{k:<35s}{v:9.2f} s" for k, v in timers.items()]
    log.append(f"{'total':<35s}{time.perf_counter() - t0:9.2f} s")
    (folder / "log.txt").write_text("\n".join(log) + "\n", encoding="utf-8")
    return written + ["log.txt", "profile_grid.tif"] + \
        [f"profile_grid_pass_{p}.tif" for p in stats["pass_ids"]]


def write_measures(found: Analysis, grids: SurveyGrids, survey: Survey,
                   folder: Path) -> list[str]:
    """The analysis's files (:mod:`roadmetry.export.outputs`); returns their names."""
    written = []
    for name, table in measure_tables(found, grids).items():
        if table is not None:
            out.write_table(folder / name, table)
            written.append(name)
    if found.longitudinal.tracks:
        written += out.write_erds(found.longitudinal, found.lanes.n_lanes, folder)
    for name, feats in measure_features(found, grids, survey).items():
        out.write_features(folder / name, feats, survey.info.crs)
        written.append(name)
    for name, grid in frame_rasters(found, grids).items():
        out.write_raster(folder / name, grid)
        written.append(name)
    return written


def measure_tables(found: Analysis, grids: SurveyGrids) -> dict:
    """The analysis's tables by file name, each (header, rows) or None where the run has
    none, in the order they are written."""
    s, t = grids.stations_m, grids.t_m
    return {"pass_alignment.csv": out.alignment_table(grids.alignment)
            if grids.alignment else None,
            "sections.csv": out.sections_table(found.sections),
            "section_profiles.csv": out.section_profiles_table(found.sections),
            "section_profiles_passes.csv": out.section_passes_table(found.sections, t),
            "transverse_profiles.csv": out.transverse_table(found.transverse, s, t),
            "longitudinal_profiles.csv": out.longitudinal_table(found.longitudinal,
                                                                found.lanes.n_lanes),
            "lanes.csv": out.lanes_table(found.lanes, s),
            "deformation_regions.csv": out.regions_table(found.regions),
            "cracks.csv": out.crack_table(found.cracks) if _cracked(found) else None}


def _cracked(found: Analysis) -> bool:
    return found.cracks is not None and found.cracks.measured


def measure_features(found: Analysis, grids: SurveyGrids, survey: Survey) -> dict:
    """The markings and deformation regions on the map, by GeoJSON file name."""
    world = out.world_coordinates(survey.frame, survey.info.xy_unit_m)
    return {"markings.geojson": out.marking_features(found.lanes, grids.stations_m, world),
            "deformation_regions.geojson": out.region_features(found.regions, world)} | \
        ({"cracks.geojson": out.crack_features(found.cracks, world)} if _cracked(found)
         else {})


def frame_rasters(found: Analysis, grids: SurveyGrids) -> dict:
    """The road-frame rasters of the analysis by file name."""
    rasters = out.frame_rasters(grids, found.deviation_stations_m,
                                found.deviation.reference_m, found.deviation.deviation_m)
    if _cracked(found):
        rasters["cracking.tif"] = out.cracking_raster(found.cracks)
    return rasters


def memory_view(result: RunResult, config_text: str) -> RunView:
    """The run in ``result`` as the GeoPackage and the report take it, from memory: its
    tables, features and rasters built by the same functions that write its files, the
    summary as summary.json holds it and the frame as path.csv records it."""
    survey, grids, found = result.survey, result.grids, result.analysis
    unit = survey.info.xy_unit_m
    summary = json.loads(json.dumps(result.summary))
    view = RunView(summary, recorded_frame(survey.frame, unit), unit, crs_of(summary),
                   config_text, survey.reader.path)
    for name in measure_tables(found, grids):
        view.tables[name] = lambda name=name: _rows(measure_tables(found, grids)[name])
    for name in measure_features(found, grids, survey):
        view.features[name] = lambda name=name: measure_features(found, grids, survey)[name]
    for name in frame_rasters(found, grids):
        view.rasters[name] = lambda name=name: stored_grid(frame_rasters(found, grids)[name])
    return view


def _rows(table):
    return None if table is None else out.as_dicts(table)


def profile_summary(config: RoadmetryConfig, found: Analysis) -> dict:
    """How the longitudinal profiles were taken and their noise measured (``passes`` or
    ``beside`` the line), for summary.json and the report."""
    pc = config.profiles
    return {"profiles": {"footprint_m": pc.footprint_m, "dx_m": pc.longitudinal_dx_m,
                         "noise_measured": found.longitudinal.noise_source,
                         "iri_noise_correction": pc.iri_noise_correction,
                         "iri_noise_share": pc.iri_noise_share}}


def analysis_summary(found: Analysis, grids: SurveyGrids) -> dict:
    """What summary.json says of the analysis: pass alignment, lanes and markings,
    counts."""
    lanes = found.lanes
    summary = {"pass_alignment": alignment_summary(grids.alignment)} if grids.alignment \
        else {}
    return summary | {"lanes": lanes.n_lanes, "lanes_source": lanes.source,
                      "markings": [{"kind": m.kind, "mean_t_m": round(m.mean_t_m, 3),
                                    "coverage": round(m.coverage, 3)}
                                   for m in lanes.markings],
                      "deformation_regions": len(found.regions),
                      "sections": len(found.sections.rows)} | \
        ({"cracks": found.cracks.summary()} if found.cracks is not None else {})

