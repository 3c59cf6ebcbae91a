# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry config``: the configuration and its defaults."""

from __future__ import annotations

import typer

from roadmetry.cli.options import ConfigFile, Set, build_config, reported_errors

config_app = typer.Typer(help="Show the configuration.", no_args_is_help=True)


@config_app.command("dump")
def dump(config: ConfigFile = None, set_: Set = None):
    """Print the resolved configuration as YAML (the defaults when no file is given).

    Example: roadmetry config dump > roadmetry.yaml
    """
    from roadmetry.config import dump_config

    with reported_errors():
        cfg = build_config(config, set_)
    typer.echo(dump_config(cfg), nl=False)


def register(app: typer.Typer) -> None:
    app.add_typer(config_app, name="config")
