# SPDX-License-Identifier: BSD-3-Clause
"""Longitudinal profile files: text columns of distance and one or two elevation tracks.

Blank- or comma-separated, with or without a header line; ``#`` starts a comment.
Columns: distance, then the left (or only) track, then optionally the right track.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roadmetry.errors import InputError
from roadmetry.io.crs import unit_factor


@dataclass(frozen=True)
class Profile:
    """Distances (m) and elevation tracks (m); ``names`` labels the tracks."""

    distance_m: np.ndarray
    tracks: tuple[np.ndarray, ...]
    names: tuple[str, ...]

    @property
    def regular(self) -> bool:
        step = np.diff(self.distance_m)
        return bool(len(step) and np.allclose(step, np.median(step), rtol=1e-6, atol=1e-9))

    @property
    def dx_m(self) -> float:
        return float(np.median(np.diff(self.distance_m)))


def read_profile(path, *, distance_units="m", height_units="m") -> Profile:
    """Read a profile file (see the module docstring); units convert to metres."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such profile file; check the path")
    with open(path, encoding="utf-8", errors="replace") as fh:
        lines = [ln for ln in fh if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputError(f"{path}: the profile file holds no rows")
    delimiter = "," if "," in lines[0] else None
    first = lines[0].split(delimiter)
    try:
        [float(v) for v in first]
        header = None
    except ValueError:
        header = [v.strip() for v in first]
        lines = lines[1:]
    try:
        table = np.loadtxt(lines, delimiter=delimiter, ndmin=2)
    except ValueError as exc:
        raise InputError(f"{path}: unreadable profile row ({exc}); rows need distance and 1 or "
                         "2 elevations") from None
    if table.shape[1] not in (2, 3) or len(table) < 2:
        raise InputError(f"{path}: {table.shape[1]} columns; a profile has distance and 1 or 2 "
                         "elevation columns, 2 rows or more")
    d = table[:, 0] * unit_factor(distance_units)
    if np.any(np.diff(d) <= 0):
        raise InputError(f"{path}: distances must increase strictly; sort the rows")
    z = unit_factor(height_units)
    tracks = tuple(table[:, c] * z for c in range(1, table.shape[1]))
    names = tuple(header[1:]) if header else (("left", "right") if len(tracks) == 2
                                                 else ("profile",))
    return Profile(d, tracks, names)
