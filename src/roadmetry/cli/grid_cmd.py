# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry grid``: the surface grid in the road frame (GeoTIFF + CSV).

``roadmetry run`` takes the same options (see :func:`survey_command`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Callable

import typer

from roadmetry.cli.options import (
    CellS,
    CellT,
    Cloud,
    Columns,
    ConfigFile,
    Crs,
    Detector,
    DropInvalid,
    Gcp,
    Gnss,
    HalfWidth,
    ImuOpt,
    Lanes,
    Masks,
    Meta,
    Model,
    Overwrite,
    PathFormat,
    PathOpt,
    PerPass,
    Poses,
    RunProgress,
    Scheduler,
    Set,
    Timestamps,
    Topic,
    Units,
    Workers,
    ZUnits,
    build_config,
    parse_columns,
    parse_lanes,
    reported_errors,
)


def survey_command(doc: str, *, with_summary: bool, render: Callable, label: str,
                   analysis: bool = False):
    """A command over a survey (cloud + path -> output folder) with the grid's options."""

    def command(cloud: Cloud,
                output: Annotated[Path, typer.Option("--output", "-o", help="output folder")],
                path: PathOpt = None, path_format: PathFormat = None,
                timestamps: Timestamps = None, crs: Crs = None, units: Units = None,
                z_units: ZUnits = None, columns: Columns = None, half_width: HalfWidth = None,
                cell_s: CellS = None, cell_t: CellT = None, per_pass: PerPass = None,
                config: ConfigFile = None, set_: Set = None, overwrite: Overwrite = False,
                drop_invalid: DropInvalid = False, lanes: Lanes = None, gnss: Gnss = None,
                imu: ImuOpt = None, topic: Topic = None, meta: Meta = None, model: Model = None,
                poses: Poses = None, gcp: Gcp = None, masks: Masks = None,
                detector: Detector = None, workers: Workers = None,
                scheduler: Scheduler = None):
        import logging

        from roadmetry.pipeline import RunInputs, run

        with reported_errors():
            cfg = build_config(config, set_, **{
                "read.crs": crs, "read.units": units, "read.z_units": z_units,
                "read.drop_invalid": drop_invalid or None, "frame.half_width_m": half_width,
                "grid.cell_s_m": cell_s, "grid.cell_t_m": cell_t, "grid.per_pass": per_pass,
                "lanes.fixed_edges_m": parse_lanes(lanes), "run.workers": workers,
                "run.scheduler": scheduler})
            inputs = RunInputs(cloud, path, path_format=path_format, timestamps=timestamps,
                               columns=parse_columns(columns), gnss=gnss or (), imu=imu or (),
                               topic=topic, meta=meta, model=model, poses=poses, gcps=gcp,
                               crs=crs, masks=masks, detector=detector)
            if workers is not None or scheduler is not None:
                # the cluster's dashboard address, as roadmetry.cluster logs it
                cluster_log = logging.getLogger("roadmetry.cluster")
                if cluster_log.getEffectiveLevel() > logging.INFO and \
                        logging.getLogger("roadmetry").getEffectiveLevel() <= logging.WARNING:
                    cluster_log.setLevel(logging.INFO)
            with RunProgress(label) as bars:
                result = run(inputs, cfg, out_dir=output, overwrite=overwrite,
                             progress=bars.points, window_progress=bars.windows,
                             with_summary=with_summary, analysis=analysis)
        render(cloud, output, result)

    command.__doc__ = doc
    return command


def _render(cloud, output, result) -> None:
    s = result.summary
    typer.echo(f"{s['cells_filled']:,} cells filled of {s['cells_total']:,} -> {output}")


grid = survey_command(
    """Grid the road surface: count, mean, median, std, min, max of z per cell.

    Writes OUTPUT/grid.tif (road frame, a band per statistic), OUTPUT/grid.csv and
    OUTPUT/config.yaml.

    Example: roadmetry grid street.laz --path centreline.geojson -o out/grid --cell-t 0.05
    """, with_summary=False, render=_render, label="grid")


def register(app: typer.Typer) -> None:
    app.command("grid")(grid)
