# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry db``: surveys of a road network kept over time."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from roadmetry.cli.options import reported_errors

db_app = typer.Typer(name="db", no_args_is_help=True, help="The network database: surveys "
                     "of many roads over time, trends and the worst sections.")

DbPath = Annotated[str, typer.Option("--db", help="the database: a GeoPackage file, or a "
                                     "PostgreSQL/PostGIS URL (postgresql://...)")]


def _check(db: str) -> str:
    from roadmetry.errors import ConfigError

    if "://" in db and not db.startswith(("postgresql://", "postgres://")):
        raise ConfigError(f"--db {db}: give a GeoPackage path (network.gpkg) or a "
                          "postgresql:// URL")
    return db


@db_app.command("add")
def add(folder: Annotated[Path, typer.Argument(help="a finished `roadmetry run` folder",
                                               show_default=False)],
        road: Annotated[str, typer.Option("--road", help="the road's name")],
        date: Annotated[str, typer.Option("--date", help="the survey's date, YYYY-MM-DD")],
        db: DbPath = "network.gpkg",
        max_shift: Annotated[float, typer.Option("--max-shift", help="largest station "
                                                 "offset to the road's first survey, m")] = 5.0):
    """Add a survey (again: it is replaced); its stations are matched to the road's first
    survey by its transverse profiles, and every section's trend is updated.

    Example: roadmetry db add out/main-st-2026 --road "Main St" --date 2026-06-01
    """
    from rich.console import Console

    from roadmetry.network.database import add_survey

    with reported_errors():
        row = add_survey(_check(db), folder, road=road, date=date, max_shift_m=max_shift)
    done = "replaced" if row["replaced"] else "added"
    Console().print(f"{db}: survey {row['survey_id']} of {road} on {row['date']} {done} "
                    f"(station offset to the first survey {row['station_offset_m']:+.2f} m)")


@db_app.command("rank")
def rank_cmd(db: DbPath = "network.gpkg",
             measure: Annotated[str, typer.Option("--measure", help="a sections.csv column "
                                                  "or a trend such as rut_max_mm_per_year")]
             = "rut_max_mm",
             top: Annotated[int, typer.Option("--top", help="how many")] = 20,
             section: Annotated[float, typer.Option("--section", help="section length, m")]
             = 10.0):
    """The worst sections of the network by a measure (each road's latest survey).

    Example: roadmetry db rank --measure mri_m_per_km --top 10
    """
    from rich.console import Console
    from rich.table import Table

    from roadmetry.network.database import rank

    with reported_errors():
        rows = rank(_check(db), measure, top=top, section_m=section)
    table = Table("road", "lane", "from, m", "to, m" if "s_end_m" in (rows[0] if rows else {})
                  else "surveys", measure)
    for r in rows:
        start = r.get("s_common_start_m", r.get("s_start_m"))
        end = r.get("s_end_m", r.get("surveys"))
        table.add_row(str(r["road"]), str(r["lane"]), f"{start:.1f}",
                      f"{end:.1f}" if isinstance(end, float) else str(end),
                      f"{float(r[measure]):.3f}")
    Console().print(table)


def register(app: typer.Typer) -> None:
    app.add_typer(db_app)
