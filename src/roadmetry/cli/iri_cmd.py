# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry iri``: the International Roughness Index of a longitudinal profile."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from roadmetry.cli.options import Overwrite, reported_errors


def iri(profile: Annotated[Path, typer.Argument(help="profile file: distance, elevation "
                                                "[, right elevation]; an ERD's tracks by "
                                                "their names (left, right)", show_default=False)],
        segment: Annotated[str, typer.Option("--segment", help="segment length: metres "
                                             "(100, 20, 10) or miles as 0.1mi")] = "100",
        units: Annotated[str, typer.Option("--units", help="m/km or in/mi")] = "m/km",
        dx: Annotated[float, typer.Option("--dx", help="sample interval for irregular "
                                          "profiles, m")] = 0.25,
        height_units: Annotated[str, typer.Option("--height-units", help="elevation units: "
                                                  "m, mm, ft")] = "m",
        distance_units: Annotated[str, typer.Option("--distance-units",
                                                    help="distance units: m, ft")] = "m",
        origin: Annotated[Optional[float], typer.Option(
            "--origin", help="distance where segments start counting, m (default: the "
            "first sample's; 0 for a run's ERD: its sections start at station 0)")] = None,
        output: Annotated[Optional[Path], typer.Option("--output", "-o",
                                                       help="CSV to write")] = None,
        overwrite: Overwrite = False):
    """IRI per segment (ASTM E1926, Golden Car at 80 km/h), MRI and HRI for two tracks.

    Irregularly spaced profiles are resampled every --dx by linear interpolation, gaps
    over 1 m left empty. The CSV has start_m, end_m, valid_m and the IRI columns.

    Example: roadmetry iri profile.txt --segment 20 -o iri.csv
    """
    import numpy as np
    from rich.console import Console
    from rich.table import Table

    from roadmetry.checks import positive
    from roadmetry.errors import ConfigError
    from roadmetry.export import atomic_file, check_output
    from roadmetry.io.profile import read_profile, wheel_paths
    from roadmetry.measures.iri import IN_PER_MI_PER_M_PER_KM, resample_profile, track_iri
    from roadmetry.measures.iri import iri as run_iri

    with reported_errors():
        positive("--dx", dx, "the resampling interval in metres > 0 (0.25 m is the "
                 "standard's)")
        if units not in ("m/km", "in/mi"):
            raise ConfigError(f"--units {units!r}: use m/km or in/mi")
        try:
            segment_m = float(segment[:-2]) * 1609.344 if segment.endswith("mi") \
                else float(segment)
        except ValueError:
            raise ConfigError(f"--segment {segment!r}: give metres (100) or miles (0.1mi)"
                              ) from None
        positive("--segment", segment_m, "a segment length > 0: metres (100) or miles (0.1mi)")
        if output is not None:
            check_output(output, overwrite=overwrite, inputs=(profile,))
        prof = read_profile(profile, distance_units=distance_units, height_units=height_units)
        if len(prof.tracks) == 2:  # left and right by their names, else left first
            prof = type(prof)(prof.distance_m, wheel_paths(prof), ("left", "right"))
        if prof.regular:
            step, start, tracks = prof.dx_m, float(prof.distance_m[0]), prof.tracks
        else:
            step = dx
            start, tracks = None, []
            for t in prof.tracks:
                start, grid = resample_profile(prof.distance_m, t, dx_m=dx)
                tracks.append(grid)
        factor = 1.0 if units == "m/km" else IN_PER_MI_PER_M_PER_KM
        suffix = "m_per_km" if units == "m/km" else "in_per_mi"
        if len(tracks) == 1:
            seg = run_iri(tracks[0], step, segment_m=segment_m, start_m=start, origin_m=origin)
            base = seg
            columns = {f"iri_{suffix}": seg.iri_m_per_km * factor}
        else:
            both = track_iri(tracks[0], tracks[1], step, segment_m=segment_m, start_m=start,
                             origin_m=origin)
            base = both.left
            columns = {f"iri_left_{suffix}": both.left.iri_m_per_km * factor,
                       f"iri_right_{suffix}": both.right.iri_m_per_km * factor,
                       f"mri_{suffix}": both.mri_m_per_km * factor,
                       f"hri_{suffix}": both.hri_m_per_km * factor}
            base = type(base)(base.start_m, base.end_m,
                              np.minimum(both.left.valid_m, both.right.valid_m),
                              base.iri_m_per_km)
        table = np.column_stack([base.start_m, base.end_m, base.valid_m, *columns.values()])
        header = ["start_m", "end_m", "valid_m", *columns]
        if output is not None:
            with atomic_file(output, overwrite=overwrite) as tmp:
                np.savetxt(tmp, table, delimiter=",", header=",".join(header), comments="",
                           fmt=["%.3f", "%.3f", "%.3f"] + ["%.4f"] * len(columns))
    view = Table(title=f"IRI of {profile} ({units}, dx {step:g} m)")
    for name in header:
        view.add_column(name, justify="right")
    for row in table:
        view.add_row(*[f"{v:.2f}" for v in row])
    Console().print(view)


def register(app: typer.Typer) -> None:
    app.command("iri")(iri)
