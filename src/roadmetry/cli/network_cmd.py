# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry network``: a whole network's surveys, on a Dask cluster or in one process."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from roadmetry.cli.db_cmd import DbPath, _check
from roadmetry.cli.options import ConfigFile, Scheduler, Set, Workers, build_config, reported_errors

network_app = typer.Typer(name="network", no_args_is_help=True, help="A road network's "
                          "surveys through the pipeline into the network database.")


@network_app.command("run")
def network_run(manifest: Annotated[Path, typer.Argument(
                    help="CSV or YAML list of surveys: input, road, date[, path, sensor, "
                         "gnss, imu, crs]", show_default=False)],
                output: Annotated[Path, typer.Option("--output", "-o",
                                                     help="folder of the run folders")],
                db: DbPath = "network.gpkg", workers: Workers = None,
                scheduler: Scheduler = None, config: ConfigFile = None, set_: Set = None):
    """Run every survey of MANIFEST into OUTPUT/<road>_<date>/ and add it to the network
    database, one transaction a survey. A re-run skips the surveys the database holds with
    the same input checksum and finishes the others; a survey that fails is recorded in
    OUTPUT/network_run.csv and the others land (exit 2 when any failed).

    Example: roadmetry network run surveys.csv -o out/network --db network.gpkg --workers 4
    """
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from roadmetry.pipeline.network_run import run_network

    console = Console(stderr=True)
    with reported_errors():
        cfg = build_config(config, set_, **{"run.workers": workers,
                                            "run.scheduler": scheduler})
        with Progress(TextColumn("{task.fields[what]}"), BarColumn(), MofNCompleteColumn(),
                      TextColumn("{task.description}"), console=console,
                      transient=True) as bar:
            task = bar.add_task("", total=None, what="surveys")
            win = bar.add_task("", total=None, what="windows")
            windows: dict = {}

            def progress(n, total, row):
                bar.update(task, completed=n, total=total,
                           description=f"{row['road']} {row['date']}: {row['status']}")

            def window_progress(name, n, total):
                # the windows of the surveys started so far
                windows[name] = (n, total)
                bar.update(win, completed=sum(d for d, _ in windows.values()),
                           total=sum(t for _, t in windows.values()),
                           description=f"{len(windows)} surveys started")

            done = run_network(manifest, output, _check(db), cfg, progress=progress,
                               window_progress=window_progress,
                               announce=lambda link: console.print(
                                   f"Dask dashboard: {link or '(none)'}"))
    counts = {}
    for r in done.rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    typer.echo(", ".join(f"{v} {k}" for k, v in sorted(counts.items())) +
               f" -> {db}; {done.status_file}")
    for r in done.failed:
        typer.echo(f"roadmetry: error: {r['road']} {r['date']}: {r['error']}", err=True)
    if done.failed:
        raise typer.Exit(2)


def register(app: typer.Typer) -> None:
    app.add_typer(network_app)
