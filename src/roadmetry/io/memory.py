# SPDX-License-Identifier: BSD-3-Clause
"""A cloud held in memory, behind the same reader interface as the files."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np  # noqa: F401 (the doctest uses it)

from roadmetry.io.base import DEFAULT_CHUNK_POINTS, CloudInfo, CloudReader, PointChunk


class ArrayReader(CloudReader):
    """Points given as arrays (metres), streamed in chunks like a file.

    >>> r = ArrayReader(PointChunk(np.arange(5.0), np.zeros(5), np.zeros(5)))
    >>> [len(c) for c in r.chunks(2)]
    [2, 2, 1]
    """

    format_name = "memory"

    def __init__(self, points: PointChunk, *, crs=None, name: str = "<memory>"):
        super().__init__(Path(name), crs=crs)
        self.points = points

    def info(self) -> CloudInfo:
        p = self.points
        empty = len(p) == 0
        mins = None if empty else (float(p.x.min()), float(p.y.min()), float(p.z.min()))
        maxs = None if empty else (float(p.x.max()), float(p.y.max()), float(p.z.max()))
        return CloudInfo(self.path, self.format_name, len(p), tuple(p.attrs), self.user_crs,
                         1.0, 1.0, mins, maxs)

    def chunks(self, chunk_points: int = DEFAULT_CHUNK_POINTS) -> Iterator[PointChunk]:
        n = len(self.points)
        for start in range(0, n, chunk_points):
            yield self.points.select(slice(start, start + chunk_points))
