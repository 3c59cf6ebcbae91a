# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry serve``: the network database on a web map in the browser."""

from __future__ import annotations

from typing import Annotated

import typer

from roadmetry.cli.options import ConfigFile, Set, build_config, reported_errors

LOCAL = ("127.0.0.1", "localhost", "::1")


def serve(network: Annotated[str, typer.Argument(help="the network database: a GeoPackage "
                                                 "or a postgresql:// URL",
                                                 show_default=False)],
          host: Annotated[str, typer.Option("--host", help="address to listen on")]
          = "127.0.0.1",
          port: Annotated[int, typer.Option("--port", min=0, max=65535,
                                            help="port (0: any free one)")] = 8000,
          basemap: Annotated[str | None, typer.Option(
              "--basemap", help="XYZ tiles to draw under the sections, e.g. "
              "https://tile.example.org/{z}/{x}/{y}.png (none by default)")] = None,
          config: ConfigFile = None, sets: Set = None):
    """Serve the network database on a web map: every section of each road's latest
    survey coloured by a measure, filters by road, date and lane, the deformation regions,
    the runs' rasters, and a panel with a section's values, profiles and history. Read
    only.

    Example: roadmetry serve network.gpkg --port 8000
    """
    from rich.console import Console

    from roadmetry.errors import ConfigError, require

    console = Console(stderr=True)
    with reported_errors():
        require("starlette", "serve")
        uvicorn = require("uvicorn", "serve")
        from roadmetry.serve.app import create_app, listen
        from roadmetry.serve.network import NetworkView

        if basemap is not None and not (basemap.startswith(("http://", "https://")) and
                                        "{z}" in basemap and "{x}" in basemap and
                                        "{y}" in basemap):
            raise ConfigError(f"--basemap {basemap}: give an http(s) URL of XYZ tiles with "
                              "{z}, {x} and {y}")
        cfg = build_config(config, sets).map
        sock = listen(host, port)
        view = NetworkView(network)
        app = create_app(view, cfg, basemap=basemap)
    if host not in LOCAL:
        console.print(f"[bold yellow]warning:[/] listening on {host}: anyone who can reach "
                      "this machine can read the network database through the map; use "
                      "--host 127.0.0.1 to keep it to this machine")
    bound = sock.getsockname()[1]
    shown = f"[{host}]" if ":" in host else host
    Console().print(f"roadmetry map of {network}: http://{shown}:{bound}/  (Ctrl+C stops)",
                    highlight=False)
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning"))
    try:
        server.run(sockets=[sock])
    finally:
        view.close()


def register(app: typer.Typer) -> None:
    app.command("serve")(serve)
