# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry rut``: rut depth and cross slope of transverse profiles."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from roadmetry.cli.options import Overwrite, reported_errors


def rut(profile: Annotated[Path, typer.Argument(help="CSV of transverse profiles: offset and "
                                                "height columns, optionally a station column "
                                                "(e.g. a run's grid.csv)", show_default=False)],
        lane: Annotated[list[str], typer.Option("--lane", help="lane limits T0:T1 in m "
                                                "(repeatable)")],
        method: Annotated[str, typer.Option("--method", help="wire, straightedge, r48 "
                                            "(5-point), 3point or mlit")] = "wire",
        straightedge: Annotated[float, typer.Option("--straightedge",
                                                    help="straightedge length, m")] = 1.8,
        height_units: Annotated[str, typer.Option("--height-units",
                                                  help="m or mm")] = "m",
        output: Annotated[Optional[Path], typer.Option("--output", "-o",
                                                       help="CSV to write")] = None,
        overwrite: Overwrite = False):
    """Rut depth per lane and wheel path, and cross slope.

    Methods: wire (taut wire, AASHTO R 87), straightedge (--straightedge long),
    r48 (5-point bar: lane edges, quarter points, middle), 3point (3 sensors per half
    lane) and mlit (the Japanese survey-vehicle rut depth of the MCI: the deeper
    wheel path below the crests). Width, area and heave come with wire only.

    Columns are found by name: offset (t_m, t, offset), height (z_m, z, z_mean_m, height)
    and, for several profiles, station (s_m, s, station).

    Example: roadmetry rut out/demo/grid.csv --lane -1.75:1.75 --lane 1.75:5.25 -o rut.csv
    """
    import numpy as np
    from rich.console import Console
    from rich.table import Table

    from roadmetry.checks import interval
    from roadmetry.errors import InputError
    from roadmetry.export import atomic_file, check_output
    from roadmetry.io.profile import read_transverse_csv
    from roadmetry.measures.rutting import RUT_TABLE_COLUMNS, rut_method, rut_table

    with reported_errors():
        rut_method(method, straightedge_m=straightedge)  # refused before any work
        lanes = [interval("--lane", item) for item in lane]
        if output is not None:
            check_output(output, overwrite=overwrite, inputs=(profile,))
        stations, t, z = read_transverse_csv(profile, height_units=height_units)
        out = rut_table(stations, t, z, lanes, method=method, straightedge_m=straightedge)
        if not len(out):
            raise InputError(f"{profile}: no lane holds 3 or more valid heights; check --lane")
        if output is not None:
            with atomic_file(output, overwrite=overwrite) as tmp:
                np.savetxt(tmp, out, delimiter=",", header=",".join(RUT_TABLE_COLUMNS),
                           comments="", fmt="%.4f")
    view = Table(title=f"rut depth ({method}) of {profile}: {len(out)} lane profiles")
    for name in ("s_m", "lane", "rut_mm", "rut_low_mm", "rut_high_mm", "cross_slope_pct"):
        view.add_column(name, justify="right")
    for r in out[:20]:
        view.add_row(f"{r[0]:.1f}", f"{r[1]:g}:{r[2]:g}", f"{r[5]:.1f}", f"{r[3]:.1f}",
                     f"{r[4]:.1f}", f"{r[12]:.2f}")
    Console().print(view)
    if len(out) > 20:
        typer.echo(f"... {len(out) - 20} more rows" + (f" in {output}" if output else ""))


def register(app: typer.Typer) -> None:
    app.command("rut")(rut)
