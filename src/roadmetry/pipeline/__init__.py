# SPDX-License-Identifier: BSD-3-Clause
"""The orchestrator: the survey's steps in the order of the method.

:func:`run` takes a point cloud, raw scans or a folder of drone images
(:class:`RunInputs`) and returns a :class:`RunResult` with every stage's result;
:mod:`~roadmetry.pipeline.survey` holds the survey's first steps (cloud, path, frame,
grid), :mod:`~roadmetry.pipeline.analysis` the measures taken from the grids.
"""

from roadmetry.pipeline.analysis import Analysis, analyse
from roadmetry.pipeline.orchestrator import RunInputs, RunResult, run
from roadmetry.pipeline.survey import Survey, prepare

__all__ = ["run", "RunInputs", "RunResult", "Survey", "Analysis", "prepare", "analyse"]
