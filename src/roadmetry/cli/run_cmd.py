# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry run``: the main job on a survey."""

from __future__ import annotations

import typer

from roadmetry.cli.grid_cmd import survey_command


def _render(cloud, output, result) -> None:
    from rich.console import Console
    from rich.table import Table

    s = result.summary
    table = Table(title=f"roadmetry run: {cloud}", show_header=False)
    table.add_row("points", f"{s['points']:,} read, {s['points_in_frame']:,} within "
                  f"{s['half_width_m']:g} m of the path")
    table.add_row("path", f"{s['path_kind']} {s['path']}: {s['passes']} pass(es), "
                  f"{s['frame_length_m']:.1f} m")
    gaps = sum(len(g) for g in s["gaps"])
    if gaps:
        table.add_row("gaps", f"{gaps} in the trajectory (see summary.json)")
    table.add_row("grid", f"{s['grid_shape'][0]} x {s['grid_shape'][1]} cells, "
                  f"{s['cells_filled']:,} filled")
    if "lanes" in s:
        kinds = ", ".join(f"{m['kind']} at {m['mean_t_m']:+.2f} m" for m in s["markings"])
        table.add_row("lanes", f"{s['lanes']} ({s['lanes_source']}{': ' + kinds if kinds else ''})")
        table.add_row("measures", f"{s['sections']} lane sections, {s['deformation_regions']} "
                      "deformation regions")
    table.add_row("time", f"{s['seconds_total']:.1f} s")
    table.add_row("outputs", "\n".join(str(p) for p in result.outputs.values()))
    Console().print(table)


run = survey_command(
    """Run the pipeline on a survey: road frame, surface grid, lanes,
    profiles, rut depth, IRI, deviation, deformation regions, sections.

    Writes into OUTPUT: sections.csv, section_profiles.csv,
    transverse_profiles.csv, longitudinal_profiles.csv and
    longitudinal_lane<k>.erd, lanes.csv, markings.geojson, deviation.tif,
    deformation_regions.geojson/.csv, grid.tif, grid.csv,
    profile_grid.tif, path.csv (the frame's reference line),
    summary.json, log.txt (time per stage) and config.yaml.

    Example: roadmetry run street.laz --path centreline.geojson -o out/street
    """, with_summary=True, render=_render, label="run", analysis=True)


def register(app: typer.Typer) -> None:
    app.command("run")(run)
