# SPDX-License-Identifier: BSD-3-Clause
"""The reader interface: every format yields :class:`PointChunk` objects in metres."""

from __future__ import annotations

import abc
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from roadmetry.errors import InputError

#: Default number of points per chunk when streaming.
DEFAULT_CHUNK_POINTS = 2_000_000


@dataclass(frozen=True)
class PointChunk:
    """A block of points: coordinates in metres and named per-point attributes.

    ``x`` and ``y`` are the survey CRS coordinates multiplied by the CRS's unit
    factor (metres), ``z`` is height in metres. ``attrs`` holds every other
    dimension under a common name (``intensity``, ``red``, ``green``, ``blue``,
    ``classification``, ``gps_time``, ``point_source_id``, ...) or the file's own
    name for extra dimensions.
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    attrs: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.x.shape[0])

    def select(self, index) -> "PointChunk":
        """The subset given by a boolean mask or an index array."""
        return PointChunk(
            self.x[index], self.y[index], self.z[index],
            {k: v[index] for k, v in self.attrs.items()}
        )

    @staticmethod
    def concatenate(chunks: list["PointChunk"]) -> "PointChunk":
        """Join chunks that share their attribute names."""
        if not chunks:
            return PointChunk(np.empty(0), np.empty(0), np.empty(0), {})
        names = set(chunks[0].attrs)
        for c in chunks[1:]:
            names &= set(c.attrs)
        return PointChunk(
            np.concatenate([c.x for c in chunks]),
            np.concatenate([c.y for c in chunks]),
            np.concatenate([c.z for c in chunks]),
            {k: np.concatenate([c.attrs[k] for c in chunks])
             for k in chunks[0].attrs if k in names},
        )


@dataclass(frozen=True)
class CloudInfo:
    """What a file's header says (or, for formats without one, a scan found)."""

    path: Path
    format: str
    point_count: int
    dimensions: tuple[str, ...]
    crs: object | None = None  # pyproj.CRS
    xy_unit_m: float = 1.0
    z_unit_m: float = 1.0
    mins: tuple[float, float, float] | None = None  # metres
    maxs: tuple[float, float, float] | None = None  # metres
    details: dict = field(default_factory=dict)


class CloudReader(abc.ABC):
    """One point-cloud file. Subclasses implement :meth:`info` and :meth:`chunks`."""

    #: Short format name shown by ``roadmetry info``.
    format_name: str = ""
    #: File name endings handled (lower case, with the dot).
    extensions: tuple[str, ...] = ()

    def __init__(self, path: Path, *, crs=None, xy_unit_m: float | None = None,
                 z_unit_m: float | None = None, columns: dict[str, str] | None = None):
        self.path = Path(path)
        self.user_crs = crs
        self.user_xy_unit_m = xy_unit_m
        self.user_z_unit_m = z_unit_m
        self.columns = columns

    @classmethod
    def sniff(cls, head: bytes) -> bool:
        """True when the file's first bytes identify this format."""
        return False

    @abc.abstractmethod
    def info(self) -> CloudInfo:
        """Header information, without reading every point where the format allows."""

    @abc.abstractmethod
    def chunks(self, chunk_points: int = DEFAULT_CHUNK_POINTS) -> Iterator[PointChunk]:
        """Yield the points in blocks of at most ``chunk_points``."""

    def read(self) -> PointChunk:
        """All points at once (small files)."""
        return PointChunk.concatenate(list(self.chunks()))


def check_finite(chunk: PointChunk, path: Path, *, start_index: int,
                 drop_invalid: bool) -> PointChunk:
    """Refuse (or drop, when asked) points with NaN or infinite coordinates."""
    ok = np.isfinite(chunk.x) & np.isfinite(chunk.y) & np.isfinite(chunk.z)
    if ok.all():
        return chunk
    if drop_invalid:
        return chunk.select(ok)
    bad = int((~ok).sum())
    first = start_index + int(np.flatnonzero(~ok)[0])
    raise InputError(
        f"{path}: {bad} point(s) have NaN or infinite coordinates (first at index {first}); "
        "remove them or pass --drop-invalid to skip them"
    )
