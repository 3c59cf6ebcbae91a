# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry compare``: our survey against a reference survey."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from roadmetry.cli.options import Overwrite, reported_errors


def compare(ours: Annotated[Path, typer.Argument(help="a finished `roadmetry run` folder",
                                                 show_default=False)],
            reference: Annotated[Path, typer.Argument(help="reference transverse profiles: "
                                                      "CSV of station_m, offset_m, height_mm",
                                                      show_default=False)],
            output: Annotated[Path, typer.Option("--output", "-o", help="folder to write "
                                                 "(OURS/compare puts it in the report)")],
            max_shift: Annotated[float, typer.Option("--max-shift", help="largest station "
                                                     "offset searched, m")] = 5.0,
            profile: Annotated[Optional[Path], typer.Option(
                "--profile", help="a reference longitudinal profile (ERD or text) to rate "
                "against ours")] = None,
            lane: Annotated[int, typer.Option("--lane", help="our lane of --profile")] = 1,
            track: Annotated[str, typer.Option("--track", help="our wheel path of --profile: "
                                               "right or left")] = "right",
            overwrite: Overwrite = False):
    """Heights of the reference against ours (Pearson r, RMSE, bias, y = r x) after the
    station offset between the surveys is found; with --profile, the cross-correlation
    agreement of the longitudinal profiles in the IRI waveband.

    Example: roadmetry compare out/street vehicle_profiles.csv -o out/street/compare
    """
    from rich.console import Console

    from roadmetry.errors import ConfigError
    from roadmetry.export import atomic_dir, check_output
    from roadmetry.network.compare import (
        compare_transverse,
        longitudinal_pair,
        profile_agreement,
        read_our_profiles,
        read_reference_profiles,
        write_comparison,
    )

    with reported_errors():
        if track not in ("right", "left"):
            raise ConfigError(f"--track {track!r}: use right or left")
        check_output(output, overwrite=overwrite, inputs=[reference] +
                     ([profile] if profile else []))
        ours_p = read_our_profiles(ours)
        ref = read_reference_profiles(reference)
        ds, pairs, overall, per = compare_transverse(ours_p, ref, max_shift_m=max_shift)
        longi = None
        if profile is not None:
            from roadmetry.io.profile import read_profile, wheel_paths

            erd = ours / f"longitudinal_lane{lane}.erd"
            if not erd.exists():
                raise ConfigError(f"{erd}: no such lane in the run; choose --lane from its "
                                  "longitudinal_lane<k>.erd files")
            mine = read_profile(erd)
            left, right = wheel_paths(mine)
            other = read_profile(profile)
            a, b, start = longitudinal_pair((mine.distance_m,
                                             left if track == "left" else right),
                                            (other.distance_m, other.tracks[0]), mine.dx_m)
            longi = profile_agreement(a, b, mine.dx_m) | {"start_m": start,
                                                          "length_m": len(a) * mine.dx_m,
                                                          "lane": lane, "track": track}
        with atomic_dir(output, overwrite=overwrite) as tmp:
            write_comparison(tmp, ds, pairs, overall, per, longitudinal=longi)
    c = Console()
    c.print(f"station offset {ds:+.2f} m; {overall['n']} heights: r {overall['pearson_r']:.3f}, "
            f"RMSE {overall['rmse_mm']:.2f} mm, bias {overall['bias_mm']:+.2f} mm, "
            f"y = {overall['slope']:.3f} x")
    if longi:
        c.print(f"longitudinal agreement {longi['rating']:.3f} (correlation "
                f"{longi['correlation']:.3f}, std ratio {longi['std_ratio']:.3f}, lag "
                f"{longi['lag_m']:+.2f} m)")


def register(app: typer.Typer) -> None:
    app.command("compare")(compare)
