# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry info``: what a point-cloud file holds."""

from __future__ import annotations

import typer

from roadmetry.cli.options import Cloud, Columns, Crs, Units, ZUnits, parse_columns, reported_errors


def info(cloud: Cloud, crs: Crs = None, units: Units = None, z_units: ZUnits = None,
         columns: Columns = None,
         scan: bool = typer.Option(True, "--scan/--header-only",
                                   help="read every point for the exact extent and density, "
                                   "or trust the header")):
    """Points, extent, CRS, units, dimensions and density of a cloud.

    Example: roadmetry info street.laz --crs EPSG:7415
    """
    from rich.console import Console
    from rich.table import Table

    from roadmetry.io import open_cloud
    from roadmetry.io.crs import crs_label
    from roadmetry.io.describe import describe

    with reported_errors():
        reader = open_cloud(cloud, crs=crs, units=units, z_units=z_units,
                            columns=parse_columns(columns))
        d = describe(reader, scan=scan)
    table = Table(title=str(cloud), show_header=False)
    table.add_row("format", d["format"] + (f" {d['version']}" if d.get("version") else ""))
    table.add_row("points", f"{d['points']:,}")
    table.add_row("CRS", crs_label(reader.info().crs))
    table.add_row("units", f"xy x{d['xy_unit_m']:g} m, z x{d['z_unit_m']:g} m")
    lo, hi = d["mins_m"], d["maxs_m"]
    table.add_row("extent (m)", f"x {lo[0]:.3f} .. {hi[0]:.3f}\ny {lo[1]:.3f} .. {hi[1]:.3f}\n"
                  f"z {lo[2]:.3f} .. {hi[2]:.3f}")
    fx, fz = d["xy_unit_m"], d["z_unit_m"]
    if fx != 1.0 or fz != 1.0:
        table.add_row("extent (file units)",
                      f"x {lo[0] / fx:.3f} .. {hi[0] / fx:.3f}\ny {lo[1] / fx:.3f} .. "
                      f"{hi[1] / fx:.3f}\nz {lo[2] / fz:.3f} .. {hi[2] / fz:.3f}")
    table.add_row("density", f"{d['density_per_m2']:.1f} points/m² over {d['area_m2']:.1f} m² "
                  "occupied (0.5 m cells)" if d.get("density_per_m2") else "n/a (use --scan)")
    table.add_row("dimensions", ", ".join(d["dimensions"]))
    Console().print(table)


def register(app: typer.Typer) -> None:
    app.command("info")(info)
