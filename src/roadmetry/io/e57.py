# SPDX-License-Identifier: BSD-3-Clause
"""ASTM E57 through pye57 (the ``e57`` extra). Scans are read one at a time, placed by
their poses, and yielded in chunks."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from roadmetry.errors import FormatError, require
from roadmetry.io.base import DEFAULT_CHUNK_POINTS, CloudInfo, CloudReader, PointChunk
from roadmetry.io.crs import resolve_units

_FIELDS = {"intensity": "intensity", "colorRed": "red", "colorGreen": "green",
           "colorBlue": "blue", "timeStamp": "gps_time"}


class E57Reader(CloudReader):
    """E57 files, every scan in the file (point_source_id = scan index)."""

    format_name = "E57"
    extensions = (".e57",)

    @classmethod
    def sniff(cls, head: bytes) -> bool:
        return head[:8] == b"ASTM-E57"

    def _open(self):
        pye57 = require("pye57", "e57")
        try:
            return pye57.E57(str(self.path))
        except Exception as exc:  # pye57 raises its C++ library's plain exceptions
            raise FormatError(f"{self.path}: unreadable E57 file ({exc}); re-export it") from None

    def info(self) -> CloudInfo:
        e57 = self._open()
        count = sum(e57.get_header(i).point_count for i in range(e57.scan_count))
        xy, z = resolve_units(self.user_crs, xy_unit_m=self.user_xy_unit_m,
                              z_unit_m=self.user_z_unit_m)
        fields = set()
        for i in range(e57.scan_count):
            fields |= set(e57.get_header(i).point_fields)
        dims = tuple(_FIELDS[f] for f in _FIELDS if f in fields) + ("point_source_id",)
        return CloudInfo(self.path, self.format_name, int(count), dims, self.user_crs, xy, z,
                         details={"scans": e57.scan_count})

    def chunks(self, chunk_points: int = DEFAULT_CHUNK_POINTS) -> Iterator[PointChunk]:
        e57 = self._open()
        xy, zf = resolve_units(self.user_crs, xy_unit_m=self.user_xy_unit_m,
                               z_unit_m=self.user_z_unit_m)
        for i in range(e57.scan_count):
            fields = set(e57.get_header(i).point_fields)
            scan = e57.read_scan(i, intensity="intensity" in fields,
                                 colors="colorRed" in fields, ignore_missing_fields=True)
            n = len(scan["cartesianX"])
            for start in range(0, n, chunk_points):
                sl = slice(start, start + chunk_points)
                attrs = {name: np.asarray(scan[key][sl]) for key, name in _FIELDS.items()
                         if key in scan}
                attrs["point_source_id"] = np.full(len(scan["cartesianX"][sl]), i, np.uint16)
                yield PointChunk(np.asarray(scan["cartesianX"][sl], np.float64) * xy,
                                 np.asarray(scan["cartesianY"][sl], np.float64) * xy,
                                 np.asarray(scan["cartesianZ"][sl], np.float64) * zf, attrs)
