# SPDX-License-Identifier: BSD-3-Clause
"""roadmetry: pavement condition from 3D road scans.

The package follows the pipeline: ``io`` (readers) -> ``path`` (trajectories and
centrelines) -> ``frame`` (straightened road frame, station s / offset t) -> ``grid``
(surface grid) -> ``export`` (GeoTIFF, CSV, LAS), composed by ``pipeline.run``.
"""

__version__ = "0.1.0"

from roadmetry.errors import (  # noqa: E402
    ConfigError,
    InputError,
    OutputError,
    RoadmetryError,
)

__all__ = ["__version__", "RoadmetryError", "InputError", "ConfigError", "OutputError"]
