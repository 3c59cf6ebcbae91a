# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry report``: the GeoPackage, map rasters and HTML report of a finished run."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from roadmetry.cli.options import Overwrite, reported_errors


def report(folder: Annotated[Path, typer.Argument(help="a finished `roadmetry run` folder",
                                                  show_default=False)],
           map_cell: Annotated[float, typer.Option("--map-cell", help="cell of the rasters "
                                                   "in the survey's CRS, m")] = 0.25,
           overwrite: Overwrite = False):
    """Render survey.gpkg, height_map.tif, deviation_map.tif, density_map.tif (and
    cracking_map.tif where the cracks were measured), report.html and figures/*.png again
    from the run's outputs.

    Example: roadmetry report out/demo --overwrite
    """
    from rich.console import Console

    from roadmetry.export.view import open_run
    from roadmetry.report.html import export_run

    with reported_errors():
        written = export_run(open_run(folder), folder, map_cell_m=map_cell, overwrite=overwrite)
    Console().print(f"wrote {len(written)} files into {folder}: " + ", ".join(written))


def register(app: typer.Typer) -> None:
    app.command("report")(report)
