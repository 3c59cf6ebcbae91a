# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry map``: raw LiDAR scans to a ground-only road map and the trajectory."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from roadmetry.cli.options import (
    ConfigFile,
    Crs,
    Gnss,
    ImuOpt,
    Meta,
    Model,
    Overwrite,
    Set,
    Topic,
    build_config,
    reported_errors,
)


def map_scans(inputs: Annotated[list[Path], typer.Argument(
                  help="ROS bag (.bag, or a ROS 2 bag folder), Velodyne/Ouster .pcap, or a "
                  "folder of .bin/.pcd/.ply scans; several, or a folder of such folders: one "
                  "pass each", show_default=False)],
              output: Annotated[Path, typer.Option("--output", "-o", help="output folder")],
              gnss: Gnss = None, imu: ImuOpt = None, topic: Topic = None, meta: Meta = None,
              model: Model = None,
              ground: Annotated[Optional[str], typer.Option(
                  "--ground", help="ground filter: ray (default) or csf",
                  show_default=False)] = None,
              crs: Crs = None, config: ConfigFile = None, set_: Set = None,
              overwrite: Overwrite = False):
    """Map raw car-roof LiDAR scans: KISS-ICP odometry (deskewed), levelling by the IMU's
    gravity, georeferencing to GNSS, passes aligned to one another, ground filtering.

    Writes OUTPUT/ground.laz, nonground.laz, trajectory.tum, passes/pass<k>.tum,
    quality.csv, map_summary.json and config.yaml; then
    `roadmetry run OUTPUT/ground.laz --path OUTPUT/trajectory.tum -o RUN`.

    Example: roadmetry map drive.bag --gnss fixes.txt -o out/map
    """
    from rich.console import Console
    from rich.table import Table

    from roadmetry.scans.job import run_map

    with reported_errors():
        cfg = build_config(config, set_, **{"ground.method": ground, "read.crs": crs})
        summary = run_map(inputs, output, cfg, gnss=gnss or (), imu=imu or (), topic=topic,
                          meta=meta, model=model, overwrite=overwrite)
    table = Table(title=f"roadmetry map -> {output}")
    for col in ("pass", "scans", "points", "ground", "length m", "drift m", "to pass 1 m"):
        table.add_column(col)
    for r in summary["passes"]:
        table.add_row(str(r["pass"]), str(r["scans"]), f"{r['points']:,}",
                      f"{r['ground_points']:,}", f"{r['length_m']:.1f}",
                      str(r["drift_estimate_m"]), f"{r['offset_to_pass1_m']:.3f}")
    Console().print(table)


def register(app: typer.Typer) -> None:
    app.command("map")(map_scans)
