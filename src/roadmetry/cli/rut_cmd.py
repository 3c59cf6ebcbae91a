# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry rut``: rut depth and cross slope of transverse profiles."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from roadmetry.cli.options import Overwrite, reported_errors

_T = ("t_m", "t", "offset", "offset_m")
_Z = ("z_m", "z", "z_mean_m", "height", "height_m", "elevation")
_S = ("s_m", "s", "station", "station_m")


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

    from roadmetry.errors import ConfigError, InputError
    from roadmetry.export import atomic_file, check_output
    from roadmetry.io.crs import unit_factor
    from roadmetry.measures.rutting import (
        cross_slope_pct,
        five_point_rut,
        straightedge_rut,
        three_point_rut,
        wire_rut,
    )

    methods = {"wire": wire_rut, "mlit": wire_rut, "r48": five_point_rut,
               "3point": three_point_rut,
               "straightedge": lambda t, z, lane: straightedge_rut(t, z, lane,
                                                                   length_m=straightedge)}

    with reported_errors():
        if method not in methods:
            raise ConfigError(f"--method {method!r}: use wire, straightedge, r48, 3point or "
                              "mlit")
        lanes = []
        for item in lane:
            a, sep, b = item.partition(":")
            try:
                lanes.append((float(a), float(b)))
            except ValueError:
                raise ConfigError(f"--lane {item!r}: write T0:T1 in metres, e.g. -1.75:1.75"
                                  ) from None
        if output is not None:
            check_output(output, overwrite=overwrite, inputs=(profile,))
        if not profile.exists():
            raise InputError(f"{profile}: no such profile file; check the path")
        header = profile.read_text(encoding="utf-8").splitlines()[0].split(",")
        names = [h.strip().lower() for h in header]

        def column(options, what):
            for o in options:
                if o in names:
                    return names.index(o)
            if what == "station":
                return None
            raise InputError(f"{profile}: no {what} column (one of {', '.join(options)})")

        ti, zi, si = column(_T, "offset"), column(_Z, "height"), column(_S, "station")
        table = np.loadtxt(profile, delimiter=",", skiprows=1, ndmin=2)
        stations = table[:, si] if si is not None else np.zeros(len(table))
        z_all = table[:, zi] * unit_factor(height_units)
        rows = []
        for s in np.unique(stations):
            sel = stations == s
            for t0, t1 in lanes:
                try:
                    r = methods[method](table[sel, ti], z_all[sel], (t0, t1))
                    slope = cross_slope_pct(table[sel, ti], z_all[sel], (t0, t1))
                except InputError:
                    continue  # too few heights in this lane at this station
                rows.append([s, t0, t1, r.low.depth_mm, r.high.depth_mm, r.depth_mm,
                             r.low.width_m, r.high.width_m, r.low.area_mm_m, r.high.area_mm_m,
                             r.low.heave_mm, r.high.heave_mm, slope])
        if not rows:
            raise InputError(f"{profile}: no lane holds 3 or more valid heights; check --lane")
        cols = ["s_m", "lane_t0_m", "lane_t1_m", "rut_low_mm", "rut_high_mm", "rut_mm",
                "width_low_m", "width_high_m", "area_low_mm_m", "area_high_mm_m",
                "heave_low_mm", "heave_high_mm", "cross_slope_pct"]
        out = np.array(rows)
        if output is not None:
            with atomic_file(output, overwrite=overwrite) as tmp:
                np.savetxt(tmp, out, delimiter=",", header=",".join(cols), comments="",
                           fmt="%.4f")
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
