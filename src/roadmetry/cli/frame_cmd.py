# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry frame``: points with their station and offset, as LAS/LAZ."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from roadmetry.cli.options import (
    Cloud,
    Columns,
    ConfigFile,
    Crs,
    DropInvalid,
    HalfWidth,
    Overwrite,
    PathFormat,
    PathOpt,
    Set,
    Timestamps,
    Units,
    ZUnits,
    build_config,
    parse_columns,
    point_progress,
    reported_errors,
)


def frame(cloud: Cloud,
          output: Annotated[Path, typer.Option("--output", "-o", help="output .laz or .las")],
          path: PathOpt = None, path_format: PathFormat = None, timestamps: Timestamps = None,
          crs: Crs = None, units: Units = None, z_units: ZUnits = None, columns: Columns = None,
          half_width: HalfWidth = None, config: ConfigFile = None, set_: Set = None,
          overwrite: Overwrite = False, drop_invalid: DropInvalid = False):
    """Map every point to the road frame: station s and offset t (left +) as extra dimensions.

    Points further than the half-width from the path, or beyond its ends, are left out.

    Example: roadmetry frame street.laz --path centreline.geojson -o street_frame.laz
    """
    from roadmetry.pipeline.survey import frame_to_las, open_survey_cloud

    with reported_errors():
        cfg = build_config(config, set_, **{"read.crs": crs, "read.units": units,
                                            "read.z_units": z_units,
                                            "read.drop_invalid": drop_invalid or None,
                                            "frame.half_width_m": half_width})
        reader = open_survey_cloud(cloud, cfg, columns=parse_columns(columns))
        with point_progress(reader.info().point_count, "frame") as advance:
            result = frame_to_las(reader, path, output, cfg, overwrite=overwrite,
                                  path_format=path_format, timestamps=timestamps,
                                  progress=advance)
    typer.echo(f"{result.summary['points_in_frame']:,} of {result.summary['points']:,} points in "
               f"the frame ({result.summary['frame_length_m']:.1f} m of road) -> {output}")


def register(app: typer.Typer) -> None:
    app.command("frame")(frame)
