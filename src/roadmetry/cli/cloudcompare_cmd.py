# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry compare-clouds``: one cloud against another (the drone study's Tables 3-4)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from roadmetry.cli.options import Crs, Overwrite, reported_errors


def compare_clouds(a: Annotated[Path, typer.Argument(help="the cloud compared",
                                                     show_default=False)],
                   b: Annotated[Path, typer.Argument(help="the reference cloud",
                                                     show_default=False)],
                   output: Annotated[Path, typer.Option("--output", "-o",
                                                        help="folder to write")],
                   no_icp: Annotated[bool, typer.Option(
                       "--no-icp", help="the clouds are in one frame already: no "
                       "registration")] = False,
                   max_points: Annotated[int, typer.Option(
                       "--max-points", min=10, help="ICP: points of A it registers (a seeded "
                       "subsample)")]
                   = 50_000,
                   area: Annotated[Optional[str], typer.Option(
                       "--area", help="density over this box: x0,y0,x1,y1 in the clouds' "
                       "CRS (default: over the 10 cm cells each cloud covers)")] = None,
                   seed: Annotated[int, typer.Option("--seed", help="ICP's subsampling")] = 0,
                   crs: Crs = None, overwrite: Overwrite = False):
    """Register A onto B by ICP, then the distances of A's points to B (to the nearest
    point, and signed to B's local plane: mean, std, histogram) and both clouds' densities
    per cm2.

    Writes OUTPUT/compare_clouds.json and distance_histogram.csv.

    Example: roadmetry compare-clouds out/photo/cloud.laz reference.laz -o out/c2c
    """
    from rich.console import Console
    from rich.table import Table

    from roadmetry.errors import ConfigError
    from roadmetry.network.cloudcompare import compare_clouds as run

    with reported_errors():
        box = None
        if area is not None:
            try:
                box = tuple(float(v) for v in area.split(","))
            except ValueError:
                box = ()
            if len(box) != 4:
                raise ConfigError(f"--area {area!r}: give four numbers x0,y0,x1,y1")
        res = run(a, b, output, register=not no_icp, max_points=max_points, area=box,
                  seed=seed, crs=crs, overwrite=overwrite)
    table = Table(title=f"roadmetry compare-clouds -> {output}")
    for col in ("distance", "mean mm", "std mm", "median mm", "p95 mm", "points"):
        table.add_column(col)
    for name, label in (("c2c", "to nearest point"), ("c2plane", "to local plane, signed")):
        s = res[name]
        table.add_row(label, f"{1000 * s['mean_m']:.2f}", f"{1000 * s['std_m']:.2f}",
                      f"{1000 * s['median_m']:.2f}", f"{1000 * s['p95_m']:.2f}",
                      f"{s['points']:,}")
    console = Console()
    console.print(table)
    if "icp" in res:
        i = res["icp"]
        state = "" if i["converged"] else " (not converged: the clouds may slide along a " \
            "flat road)"
        console.print(f"ICP: {i['iterations']} iterations{state}, shift "
                      f"{', '.join(f'{1000 * v:.1f}' for v in i['shift_m'])} mm, rotation "
                      f"{i['rotation_deg']:.4f} deg, RMS {1000 * i['rms_m']:.2f} mm")
    console.print(f"density: A {res['density_a']['points_per_cm2']:.2f}/cm2, B "
                  f"{res['density_b']['points_per_cm2']:.2f}/cm2")


def register(app: typer.Typer) -> None:
    app.command("compare-clouds")(compare_clouds)
