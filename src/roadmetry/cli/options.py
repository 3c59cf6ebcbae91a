# SPDX-License-Identifier: BSD-3-Clause
"""Options shared by the subcommands, error rendering and the progress bar."""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

Cloud = Annotated[Path, typer.Argument(help="point cloud (LAS/LAZ, PLY, PCD, E57, XYZ/CSV/TXT), "
                                       "raw scans (ROS bag, pcap, folder of scans: mapped "
                                       "first) or a folder of drone images (reconstructed "
                                       "first)", show_default=False)]
Gnss = Annotated[Optional[list[Path]], typer.Option(
    "--gnss", help="raw scans: GNSS/INS track (t x y z, TUM, or CSV), repeatable")]
ImuOpt = Annotated[Optional[list[Path]], typer.Option(
    "--imu", help="raw scans: IMU samples (t wx wy wz ax ay az, rad/s and m/s2), repeatable; "
    "default: the bag's sensor_msgs/Imu")]
Topic = Annotated[Optional[str], typer.Option("--topic", help="raw scans: the bag's point-cloud "
                                              "topic when it has several")]
Meta = Annotated[Optional[Path], typer.Option("--meta", help="raw scans: Ouster metadata JSON "
                                              "(default: the .json beside the pcap)")]
Model = Annotated[Optional[str], typer.Option("--model", help="raw scans: Velodyne model "
                                              "(default: from the packets)")]
Poses = Annotated[Optional[Path], typer.Option(
    "--poses", help="images: camera poses (cameras.csv); default: SfM with pycolmap")]
Gcp = Annotated[Optional[Path], typer.Option("--gcp", help="images: ground control (CSV name, "
                                             "x, y, z)")]
Masks = Annotated[Optional[Path], typer.Option(
    "--masks", help="images: folder of vehicle masks, one PNG per image (non-zero: vehicle)",
    show_default=False)]
Detector = Annotated[Optional[str], typer.Option(
    "--detector", help="images: vehicles masked by a model, yolo:MODEL.pt (ultralytics "
    "detection or segmentation; pip install 'roadmetry[detect]')", show_default=False)]
PathOpt = Annotated[Optional[Path], typer.Option(
    "--path", "-p", help="trajectory (TUM, KITTI, CSV with t) or centreline (GeoJSON, GPKG, CSV); "
    "derived from the points when left out")]
PathFormat = Annotated[Optional[str], typer.Option(
    "--path-format", help="tum, kitti, csv or vector (default: from the extension)")]
Timestamps = Annotated[Optional[Path], typer.Option(
    "--timestamps", help="KITTI times file, one time a line")]
Crs = Annotated[Optional[str], typer.Option("--crs", help="CRS of a cloud without one, "
                                            "e.g. EPSG:7415")]
Units = Annotated[Optional[str], typer.Option("--units", help="horizontal units: m, mm, ft, us-ft "
                                              "(default: from the CRS)")]
ZUnits = Annotated[Optional[str], typer.Option("--z-units", help="vertical units (default: the "
                                               "CRS's, else the horizontal)")]
Columns = Annotated[Optional[str], typer.Option(
    "--columns", help="text columns, e.g. 'x=E,y=N,z=H,intensity=4'")]
ConfigFile = Annotated[Optional[Path], typer.Option("--config", "-c",
                                                    help="YAML configuration file")]
Set = Annotated[Optional[list[str]], typer.Option(
    "--set", help="override a setting, e.g. --set grid.cell_t_m=0.1 (repeatable)")]
Overwrite = Annotated[bool, typer.Option("--overwrite", help="replace existing outputs")]
DropInvalid = Annotated[bool, typer.Option("--drop-invalid",
                                           help="skip points with NaN/inf coordinates")]
HalfWidth = Annotated[Optional[float], typer.Option("--half-width", help="frame half-width W, "
                                                    "m (default 10)")]
CellS = Annotated[Optional[float], typer.Option("--cell-s", help="cell length along the road, m "
                                                "(default 1.0)")]
CellT = Annotated[Optional[float], typer.Option("--cell-t", help="cell width across the road, m "
                                                "(default 0.05)")]
PerPass = Annotated[Optional[bool], typer.Option("--per-pass/--no-per-pass",
                                                 help="also grid each pass apart")]
Workers = Annotated[Optional[int], typer.Option(
    "--workers", help="run on a local Dask cluster of this many worker processes "
    "(pip install 'roadmetry[dask]')", show_default=False)]
Scheduler = Annotated[Optional[str], typer.Option(
    "--scheduler", help="run on an existing Dask cluster, tcp://HOST:PORT (default: "
    "DASK_SCHEDULER_ADDRESS)", show_default=False)]
Lanes = Annotated[Optional[str], typer.Option("--lanes", help="fixed lane edges right to left, "
                                              "m, e.g. -3.5,0,3.5 (a road without markings)",
                                              show_default=False)]


def parse_lanes(text):
    """``-3.5,0,3.5`` -> [-3.5, 0.0, 3.5], rising; None passes through."""
    if text is None:
        return None
    from roadmetry.errors import ConfigError

    try:
        edges = [float(v) for v in text.split(",")]
    except ValueError:
        raise ConfigError(f"--lanes {text!r}: give lane edges in m, right to left, "
                          "e.g. -3.5,0,3.5") from None
    if len(edges) < 2 or any(b <= a for a, b in zip(edges, edges[1:])):
        raise ConfigError(f"--lanes {text!r}: two or more edges, rising from right to left")
    return edges


def parse_columns(text: str | None) -> dict[str, str] | None:
    """``'x=E,y=N'`` -> ``{'x': 'E', 'y': 'N'}``."""
    if not text:
        return None
    out = {}
    for part in text.split(","):
        key, sep, value = part.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise typer.BadParameter(f"{part!r}: write NAME=COLUMN, e.g. x=Easting",
                                     param_hint="--columns")
        out[key.strip()] = value.strip()
    return out


def build_config(config_file, sets, **named):
    """The configuration: file, then ``--set`` items, then the named options."""
    import yaml

    from roadmetry.config import load_config

    overrides = {}
    for item in sets or []:
        key, sep, value = item.partition("=")
        if not sep or "." not in key:
            raise typer.BadParameter(f"{item!r}: write SECTION.NAME=VALUE", param_hint="--set")
        overrides[key.strip()] = yaml.safe_load(value)
    overrides.update({k: v for k, v in named.items() if v is not None})
    return load_config(config_file, overrides)


@contextlib.contextmanager
def reported_errors():
    """Render roadmetry's errors as one line on stderr and exit with code 2."""
    from roadmetry.errors import RoadmetryError

    try:
        yield
    except RoadmetryError as exc:
        print(f"roadmetry: error: {exc}", file=sys.stderr)
        raise typer.Exit(2) from None
    except PermissionError as exc:
        print(f"roadmetry: error: {exc.filename}: permission denied; choose a writable place",
              file=sys.stderr)
        raise typer.Exit(2) from None


@contextlib.contextmanager
def point_progress(total: int, label: str):
    """A rich progress bar over points (hidden when stderr is not a terminal or with -q)."""
    with RunProgress(label) as bars, bars.points(total) as advance:
        yield advance


class RunProgress:
    """One rich display for a run: a bar over the points read, and one over the station
    windows gridded (``run`` on a cluster: the windows are its tasks). Hidden when stderr
    is not a terminal or with -q."""

    def __init__(self, label: str):
        import logging

        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeRemainingColumn,
        )

        console = Console(stderr=True)
        quiet = logging.getLogger("roadmetry").getEffectiveLevel() > logging.WARNING
        self.label = label
        self.bar = Progress(TextColumn("{task.description}"), BarColumn(),
                            MofNCompleteColumn(), TimeRemainingColumn(), console=console,
                            transient=True, disable=quiet or not console.is_terminal)
        self._windows = None

    def __enter__(self):
        self.bar.__enter__()
        return self

    def __exit__(self, *exc):
        return self.bar.__exit__(*exc)

    @contextlib.contextmanager
    def points(self, total: int):
        """``run``'s ``progress``: a bar over ``total`` points."""
        task = self.bar.add_task(self.label, total=total)
        yield lambda n: self.bar.advance(task, n)

    def windows(self, done: int, total: int) -> None:
        """``run``'s ``window_progress``."""
        if self._windows is None:
            self._windows = self.bar.add_task("station windows", total=total)
        self.bar.update(self._windows, completed=done, total=total)
