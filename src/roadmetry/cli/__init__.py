# SPDX-License-Identifier: BSD-3-Clause
"""The ``roadmetry`` command. Each subcommand lives in its own module; heavy imports
happen inside the commands so that ``roadmetry --help`` stays instant."""

from __future__ import annotations

import logging

import typer

from roadmetry.cli import (
    cloudcompare_cmd,
    compare_cmd,
    config_cmd,
    cracks_cmd,
    db_cmd,
    frame_cmd,
    grid_cmd,
    info_cmd,
    iri_cmd,
    map_cmd,
    network_cmd,
    photo_cmd,
    report_cmd,
    run_cmd,
    rut_cmd,
    serve_cmd,
    simulate_cmd,
)

app = typer.Typer(name="roadmetry", no_args_is_help=True, add_completion=False,
                  help="Pavement condition from 3D road scans.\n\n"
                       "Example: roadmetry run street.laz --path centreline.geojson -o out/street")


@app.callback()
def _main(verbose: int = typer.Option(0, "--verbose", "-v", count=True,
                                      help="more messages (-vv for debug)"),
          quiet: bool = typer.Option(False, "--quiet", "-q", help="errors only")):
    from rich.logging import RichHandler

    level = logging.ERROR if quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[
        min(verbose, 2)]
    logger = logging.getLogger("roadmetry")
    logger.handlers[:] = [RichHandler(show_path=False, show_time=False)]
    logger.setLevel(level)


info_cmd.register(app)
frame_cmd.register(app)
grid_cmd.register(app)
map_cmd.register(app)
photo_cmd.register(app)
run_cmd.register(app)
report_cmd.register(app)
compare_cmd.register(app)
cloudcompare_cmd.register(app)
db_cmd.register(app)
network_cmd.register(app)
serve_cmd.register(app)
cracks_cmd.register(app)
iri_cmd.register(app)
rut_cmd.register(app)
simulate_cmd.register(app)
config_cmd.register(app)


def main():  # the console script
    app()
