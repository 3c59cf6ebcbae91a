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
    Set,
    Timestamps,
    Topic,
    Units,
    ZUnits,
    build_config,
    parse_columns,
    parse_lanes,
    point_progress,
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
                detector: Detector = None):
        from roadmetry.pipeline.survey import open_survey_cloud, run
        from roadmetry.scans import is_scan_input

        with reported_errors():
            cfg = build_config(config, set_, **{
                "read.crs": crs, "read.units": units, "read.z_units": z_units,
                "read.drop_invalid": drop_invalid or None, "frame.half_width_m": half_width,
                "grid.cell_s_m": cell_s, "grid.cell_t_m": cell_t, "grid.per_pass": per_pass,
                "lanes.fixed_edges_m": parse_lanes(lanes)})
            mapped, kept_as = None, "map"
            if is_image_folder(cloud):
                mapped, kept_as = photo_first(cloud, output, cfg, poses=poses, gcp=gcp,
                                              crs=crs, masks=masks, detector=detector,
                                              overwrite=overwrite), "photo"
                survey, path = mapped / "cloud.laz", path or mapped / "path.csv"
            elif is_scan_input(cloud):
                mapped = map_first(cloud, output, cfg, gnss=gnss, imu=imu, topic=topic, meta=meta,
                                   model=model, overwrite=overwrite)
                survey, path = mapped / "ground.laz", path or mapped / "trajectory.tum"
            else:
                survey = cloud
            result = None
            try:
                reader = open_survey_cloud(survey, cfg, columns=parse_columns(columns))
                with point_progress(reader.info().point_count, label) as advance:
                    result = run(reader, path, output, cfg, overwrite=overwrite,
                                 path_format=path_format, timestamps=timestamps,
                                 progress=advance, with_summary=with_summary,
                                 analysis=analysis)
            finally:
                if mapped is not None:  # into the finished output; a failed run keeps none
                    import shutil

                    if result is not None and not (output / kept_as).exists():
                        shutil.move(str(mapped), str(output / kept_as))
                    else:
                        shutil.rmtree(mapped, ignore_errors=True)
        render(cloud, output, result)

    command.__doc__ = doc
    return command


def map_first(scans, output: Path, cfg, **kwargs) -> Path:
    """Map raw scans beside ``output`` (``.<name>.map``); the caller moves the folder into
    the finished output as ``map/``."""
    from roadmetry.export import check_output
    from roadmetry.scans.job import run_map

    check_output(output, overwrite=kwargs["overwrite"], inputs=(scans,))
    where = output.parent / f".{output.name}.map"
    run_map([scans], where, cfg, gnss=kwargs.get("gnss") or (), imu=kwargs.get("imu") or (),
            topic=kwargs.get("topic"),
            meta=kwargs.get("meta"), model=kwargs.get("model"), overwrite=True)
    return where


def is_image_folder(path) -> bool:
    """A folder holding images (and no point clouds or scans): a drone survey."""
    from roadmetry.photo.images import IMAGE_SUFFIXES

    p = Path(path)
    if not p.is_dir():
        return False
    return sum(1 for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES) >= 2


def photo_first(images, output: Path, cfg, *, poses, gcp, crs, masks=None, detector=None,
                overwrite) -> Path:
    """Reconstruct drone images beside ``output`` (``.<name>.photo``); the caller moves the
    folder into the finished output as ``photo/``."""
    from roadmetry.export import check_output
    from roadmetry.photo.job import run_photo

    check_output(output, overwrite=overwrite, inputs=(images,))
    where = output.parent / f".{output.name}.photo"
    run_photo(images, where, cfg, poses=poses, gcps=gcp, crs=crs, masks=masks,
              detector=detector, overwrite=True)
    return where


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
