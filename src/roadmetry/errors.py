# SPDX-License-Identifier: BSD-3-Clause
"""Exceptions. Each message names the input or parameter, the problem and the fix."""

import importlib


class RoadmetryError(Exception):
    """Root of all roadmetry errors."""


class InputError(RoadmetryError, ValueError):
    """An input file or array cannot be used as given."""


class FormatError(InputError):
    """A file's format is unknown, truncated or corrupt."""


class CRSError(InputError):
    """Coordinate reference systems or units are missing or disagree."""


class PathError(InputError):
    """A trajectory or centreline cannot serve as the road's reference line."""


class ConfigError(RoadmetryError, ValueError):
    """A parameter value is out of range or inconsistent."""


class OutputError(RoadmetryError, OSError):
    """An output cannot be written (exists, or its folder is missing)."""


class MissingExtraError(RoadmetryError, ImportError):
    """An optional dependency is needed; the message names the extra to install."""


def require(module: str, extra: str):
    """Import an optional dependency or fail naming the extra that provides it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MissingExtraError(
            f"this needs the optional package {module!r}: pip install 'roadmetry[{extra}]'"
        ) from exc
