# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry simulate``: a synthetic road survey with its ground truth."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from roadmetry.cli.options import Overwrite, reported_errors


def simulate(preset: Annotated[str, typer.Argument(help="preset name (demo, "
                                                   "two-lane-shallow-ruts, two-lane-deep-ruts, "
                                                   "six-lane-uav-settlement, rural-1km-uav, "
                                                   "photo-street, photo-street-short, "
                                                   "drone-study-178) or a "
                                                   "scenario .yaml")],
             output: Annotated[Path, typer.Option("--output", "-o", help="output folder")],
             seed: Annotated[int, typer.Option("--seed", help="random seed")] = 0,
             sensor: Annotated[Optional[str], typer.Option(
                 "--sensor", help="mms (mobile mapping), vlp16 (car-roof LiDAR, 4 passes), "
                 "drone (photogrammetric cloud) or images (rendered drone photos: presets "
                 "with a flight); default: the preset's own",
                 show_default=False)] = None,
             raw_scans: Annotated[bool, typer.Option("--raw-scans", help="vlp16: also write "
                                                     "one scan a revolution (PCD, sensor frame) "
                                                     "and a GNSS track")]
             = False,
             overwrite: Overwrite = False):
    """Simulate a road survey with exact ground truth.

    Writes OUTPUT/cloud.laz, OUTPUT/centreline.csv and OUTPUT/truth/ (rut.csv, iri.csv,
    depressions.gpkg, objects.csv, cracks.csv, truth.json); rendered images instead of the
    cloud: OUTPUT/images/, cameras_true.csv, gps.csv, gcps.csv, gcp_observations.csv and
    truth/depth, truth/masks, truth/boxes.csv.

    Example: roadmetry simulate demo -o out/sim --seed 1
    """
    from roadmetry.export import atomic_dir, check_output
    from roadmetry.simulate.presets import preset as get_preset
    from roadmetry.simulate.run import write_survey

    with reported_errors():
        scenario = get_preset(preset, seed)
        check_output(output, overwrite=overwrite)
        with atomic_dir(output, overwrite=overwrite) as tmp:
            summary = write_survey(scenario, tmp, seed=seed, sensor=sensor, raw_scans=raw_scans)
            if preset.lower().endswith((".yaml", ".yml")):  # the scenario beside its survey
                import shutil

                shutil.copyfile(preset, tmp / "scenario.yaml")
    if "images" in summary:
        typer.echo(f"{summary['images']['images']} images over {summary['length_m']:g} m "
                   f"-> {output}")
    else:
        typer.echo(f"{summary['points']:,} points over {summary['length_m']:g} m -> {output}")


def register(app: typer.Typer) -> None:
    app.command("simulate")(simulate)
