# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry cracks`` and ``roadmetry train-cracks``: crack maps of pavement images and
the segmentation model behind them."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from roadmetry.cli.options import ConfigFile, Overwrite, Set, build_config, reported_errors


def cracks(images: Annotated[list[Path], typer.Argument(
               help="orthophotos (GeoTIFF) or images (PNG, JPEG, TIFF) of the pavement",
               show_default=False)],
           output: Annotated[Path, typer.Option("--output", "-o", help="output folder")],
           gsd: Annotated[Optional[float], typer.Option(
               "--gsd", help="pixel size on the road, m (images that are not "
               "georeferenced)")] = None,
           method: Annotated[Optional[str], typer.Option(
               "--method", help="unet (the shipped model) or ridge (the classical "
               "detector)")] = None,
           device: Annotated[str, typer.Option("--device", help="cpu or cuda")] = "cpu",
           config: ConfigFile = None, set_: Set = None, overwrite: Overwrite = False):
    """Crack maps: per image a crack probability and mask raster (GeoTIFF where
    georeferenced, else PNG), the crack centre lines with length and width (GeoPackage),
    and cracking.csv: crack length, cracked area and the cracking ratio by the 0.5 m mesh
    rule.

    Example: roadmetry cracks out/photo/orthophoto.tif -o out/cracks
    """
    from rich.console import Console

    from roadmetry.cracks.job import run_cracks

    with reported_errors():
        cfg = build_config(config, set_, **{"cracks.method": method}).cracks
        rows = run_cracks(images, output, gsd_m=gsd, cfg=cfg, overwrite=overwrite,
                          device=device)
    for r in rows:
        Console().print(f"{r['image']}: {r['crack_length_m']:.2f} m of cracks, "
                        f"{r['crack_ratio_pct']:.1f} % cracked ({r['method']}) -> {output}",
                        highlight=False)


def train_cracks(output: Annotated[Path, typer.Option("--output", "-o",
                                                      help="output folder")],
                 steps: Annotated[int, typer.Option("--steps", min=1)] = 1200,
                 patches: Annotated[int, typer.Option("--patches", min=1,
                                                      help="rendered patches")] = 120,
                 seed: Annotated[int, typer.Option("--seed")] = 0,
                 width: Annotated[int, typer.Option("--width", min=2, help="channels of the "
                                                    "first level")] = 12,
                 device: Annotated[str, typer.Option("--device")] = "cpu",
                 gsd_max: Annotated[float, typer.Option(
                     "--gsd-max", min=0.002, help="draw each patch at a pixel between the "
                     "model's 2 mm and this (m), as coarser imagery is brought to 2 mm")
                 ] = 0.002,
                 overwrite: Overwrite = False):
    """Train the crack U-Net from scratch on rendered pavement (seeded): crack_unet.pt
    and training.json (use them with `roadmetry cracks --set cracks.weights=PATH`).

    Example: roadmetry train-cracks -o out/crack-model --steps 1200
    """
    from roadmetry.cracks.unet import train
    from roadmetry.errors import OutputError

    with reported_errors():
        if (output / "crack_unet.pt").exists() and not overwrite:
            raise OutputError(f"{output / 'crack_unet.pt'}: exists; use --overwrite to "
                              "replace it")
        info = train(output, seed=seed, patches=patches, steps=steps, width=width,
                     device=device, gsd_range=(0.002, gsd_max), log=typer.echo)
    typer.echo(f"{output}/crack_unet.pt: {info['parameters']:,} parameters, "
               f"loss {info['final_loss']}, {info['train_s']:.0f} s")


def register(app: typer.Typer) -> None:
    app.command("cracks")(cracks)
    app.command("train-cracks")(train_cracks)
