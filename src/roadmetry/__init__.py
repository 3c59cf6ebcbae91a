# SPDX-License-Identifier: BSD-3-Clause
"""roadmetry: pavement condition from 3D road scans.

The package follows the method (docs/architecture.md): ``io`` and ``scans`` and ``photo``
(inputs) -> ``road`` (path, straightened road frame of station s and offset t) ->
``surface`` (grid, pass alignment, reference and deviation, lanes, deformation regions)
-> ``measures`` (profiles, rut depth, IRI, ride, MCI) -> ``condition`` (lane sections,
ranks, flags, classes) -> ``export`` and ``report`` (files, GeoPackage, HTML) ->
``network`` (surveys over time), composed by :func:`roadmetry.pipeline.run`.

The public names below are imported on first use, so that ``import roadmetry`` (and the
command line's ``--help``) stays instant.
"""

from __future__ import annotations

import importlib

from roadmetry.errors import (
    ConfigError,
    InputError,
    OutputError,
    RoadmetryError,
)

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_PUBLIC = {
    # the orchestrator
    "run": "roadmetry.pipeline", "RunInputs": "roadmetry.pipeline",
    "RunResult": "roadmetry.pipeline", "Analysis": "roadmetry.pipeline",
    "Survey": "roadmetry.pipeline",
    # configuration
    "RoadmetryConfig": "roadmetry.config", "load_config": "roadmetry.config",
    "dump_config": "roadmetry.config",
    # the stages' main functions and types
    "open_cloud": "roadmetry.io", "iter_points": "roadmetry.io",
    "RoadPath": "roadmetry.road.path", "read_path": "roadmetry.road.path",
    "clean_path": "roadmetry.road.path",
    "RoadFrame": "roadmetry.road.frame",
    "GridSpec": "roadmetry.surface.grid", "SurfaceGrid": "roadmetry.surface.grid",
    "grid_points": "roadmetry.surface.grid",
    "SurveyGrids": "roadmetry.surface.survey_grid",
    "LaneLayout": "roadmetry.surface.lanes", "find_lanes": "roadmetry.surface.lanes",
    "deformation_regions": "roadmetry.surface.deformation",
    "iri": "roadmetry.measures.iri",
    "wire_rut": "roadmetry.measures.rutting", "straightedge_rut": "roadmetry.measures.rutting",
    "five_point_rut": "roadmetry.measures.rutting",
    "mci": "roadmetry.measures.mci",
    "SectionTable": "roadmetry.condition.sections",
}

__all__ = ["__version__", "RoadmetryError", "InputError", "ConfigError", "OutputError",
           *_PUBLIC]


def __getattr__(name: str):
    if name in _PUBLIC:
        value = getattr(importlib.import_module(_PUBLIC[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'roadmetry' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_PUBLIC))
