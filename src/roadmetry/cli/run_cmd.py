# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry run``: the main job on a survey."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from roadmetry.cli.frame_cmd import _count
from roadmetry.cli.grid_cmd import grid_options
from roadmetry.cli.options import (CellS, CellT, Cloud, Columns, ConfigFile, Crs, DropInvalid,
                                   HalfWidth, Overwrite, PathFormat, PathOpt, PerPass, Set,
                                   Timestamps, Units, ZUnits, build_config, parse_columns,
                                   point_progress, reported_errors)


def run(cloud: Cloud,
        output: Annotated[Path, typer.Option("--output", "-o", help="output folder")],
        path: PathOpt = None, path_format: PathFormat = None, timestamps: Timestamps = None,
        crs: Crs = None, units: Units = None, z_units: ZUnits = None, columns: Columns = None,
        half_width: HalfWidth = None, cell_s: CellS = None, cell_t: CellT = None,
        per_pass: PerPass = None, config: ConfigFile = None, set_: Set = None,
        overwrite: Overwrite = False, drop_invalid: DropInvalid = False):
    """Run the pipeline on a survey: road frame, surface grid and a summary.

    Writes into OUTPUT: grid.tif, grid.csv, path.csv (the frame's reference line),
    summary.json and config.yaml (the resolved configuration).

    Example: roadmetry run street.laz --path centreline.geojson --crs EPSG:7415 -o out/street
    """
    from rich.console import Console
    from rich.table import Table

    from roadmetry.pipeline import run as run_pipeline

    with reported_errors():
        cfg = build_config(config, set_, **grid_options(crs, units, z_units, drop_invalid,
                                                        half_width, cell_s, cell_t, per_pass))
        with point_progress(_count(cloud, cfg, columns), "run") as advance:
            result = run_pipeline(cloud, path, output, cfg, overwrite=overwrite,
                                  path_format=path_format, timestamps=timestamps,
                                  columns=parse_columns(columns), progress=advance)
    s = result.summary
    table = Table(title=f"roadmetry run: {cloud}", show_header=False)
    table.add_row("points", f"{s['points']:,} read, {s['points_in_frame']:,} within "
                  f"{s['half_width_m']:g} m of the path")
    table.add_row("path", f"{s['path_kind']} {s['path']}: {s['passes']} pass(es), "
                  f"{s['frame_length_m']:.1f} m")
    table.add_row("grid", f"{s['grid_shape'][0]} x {s['grid_shape'][1]} cells, "
                  f"{s['cells_filled']:,} filled")
    table.add_row("time", f"{s['seconds_total']:.1f} s")
    table.add_row("outputs", "\n".join(str(p) for p in result.outputs.values()))
    Console().print(table)


def register(app: typer.Typer) -> None:
    app.command("run")(run)
