# SPDX-License-Identifier: BSD-3-Clause
"""LAS/LAZ 1.0-1.4 through laspy (LAZ decoded by lazrs), read in chunks."""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path

import laspy
import numpy as np

from roadmetry.errors import CRSError, FormatError
from roadmetry.io.base import DEFAULT_CHUNK_POINTS, CloudInfo, CloudReader, PointChunk
from roadmetry.io.crs import crs_label, resolve_units, same_crs

# Minimum point record length per point data record format (LAS 1.4 R15, Table 7 onwards).
_MIN_RECORD = {0: 20, 1: 28, 2: 26, 3: 34, 4: 57, 5: 63, 6: 30, 7: 36, 8: 38, 9: 59, 10: 67}
# laspy's names -> roadmetry's common attribute names.
_RENAME = {"scan_angle_rank": "scan_angle"}
# degrees per unit of the scan angle: formats 6-10 store 0.006 deg units, 0-5 whole degrees
_SCAN_ANGLE_DEG = {False: 0.006, True: 1.0}
_SKIP = {"X", "Y", "Z"}


def check_las_header(path: Path) -> dict:
    """Check the fixed header against the file size before laspy allocates anything.

    A damaged point count would otherwise make the reader allocate memory for
    points that do not exist.
    """
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(375)
    if len(head) < 227 or head[:4] != b"LASF":
        raise FormatError(f"{path}: not a LAS/LAZ file (no LASF signature or header cut short)")
    major, minor = head[24], head[25]
    if major != 1 or minor > 4:
        raise FormatError(f"{path}: LAS version {major}.{minor} is not supported (1.0-1.4 are)")
    header_size = struct.unpack_from("<H", head, 94)[0]
    offset = struct.unpack_from("<I", head, 96)[0]
    fmt_byte = head[104]
    record_len = struct.unpack_from("<H", head, 105)[0]
    count = struct.unpack_from("<I", head, 107)[0]
    if minor >= 4 and len(head) >= 255:
        count = max(count, struct.unpack_from("<Q", head, 247)[0])
    compressed = bool(fmt_byte & 0x80) or path.suffix.lower() == ".laz"
    fmt = fmt_byte & 0x3F
    fix = "re-export or re-download the file"
    if header_size < 227 or offset < header_size or offset > size:
        raise FormatError(f"{path}: corrupt LAS header (point data offset {offset} beyond the "
                          f"file's {size} bytes); {fix}")
    if fmt not in _MIN_RECORD or record_len < _MIN_RECORD[fmt]:
        raise FormatError(f"{path}: corrupt LAS header (point format {fmt}, record length "
                          f"{record_len}); {fix}")
    if not compressed and offset + count * record_len > size:
        held = (size - offset) // record_len
        raise FormatError(f"{path}: truncated: the header announces {count} points but the file "
                          f"holds {held}; {fix}")
    if compressed and count > 64 * max(size - offset, 1):
        raise FormatError(f"{path}: corrupt LAZ header ({count} points announced in "
                          f"{size - offset} compressed bytes); {fix}")
    return {"version": f"{major}.{minor}", "point_format": fmt, "point_count": int(count),
            "compressed": compressed}


class LasReader(CloudReader):
    """LAS and LAZ, every standard dimension and extra bytes."""

    format_name = "LAS/LAZ"
    extensions = (".las", ".laz")

    @classmethod
    def sniff(cls, head: bytes) -> bool:
        return head[:4] == b"LASF"

    def _crs(self, header):
        try:
            file_crs = header.parse_crs()
        except (laspy.errors.LaspyException, ValueError) as exc:
            raise FormatError(f"{self.path}: unreadable CRS record ({exc}); pass --crs EPSG:nnnn"
                              ) from None
        if file_crs is not None and self.user_crs is not None and not same_crs(file_crs,
                                                                               self.user_crs):
            raise CRSError(f"{self.path}: the file's CRS is {crs_label(file_crs)} but --crs says "
                           f"{crs_label(self.user_crs)}; drop --crs or fix the file's CRS record")
        return file_crs if file_crs is not None else self.user_crs

    def info(self) -> CloudInfo:
        details = check_las_header(self.path)
        try:
            with laspy.open(self.path) as reader:
                h = reader.header
                crs = self._crs(h)
                xy, z = resolve_units(crs, xy_unit_m=self.user_xy_unit_m,
                                      z_unit_m=self.user_z_unit_m)
                dims = tuple(_RENAME.get(n, n) for n in h.point_format.dimension_names
                             if n not in _SKIP)
                mins = (h.mins[0] * xy, h.mins[1] * xy, h.mins[2] * z)
                maxs = (h.maxs[0] * xy, h.maxs[1] * xy, h.maxs[2] * z)
                extra = tuple(h.point_format.extra_dimension_names)
                details.update(scales=tuple(h.scales), offsets=tuple(h.offsets),
                               extra_dimensions=extra,
                               system_identifier=h.system_identifier,
                               generating_software=h.generating_software)
                return CloudInfo(self.path, self.format_name, int(h.point_count), dims, crs,
                                 xy, z, mins, maxs, details)
        except laspy.errors.LaspyException as exc:
            raise FormatError(f"{self.path}: unreadable LAS header ({exc}); re-export the file"
                              ) from None

    def chunks(self, chunk_points: int = DEFAULT_CHUNK_POINTS) -> Iterator[PointChunk]:
        info = self.info()
        xy, zf = info.xy_unit_m, info.z_unit_m
        read = 0
        try:
            with laspy.open(self.path) as reader:
                names = [n for n in reader.header.point_format.dimension_names if n not in _SKIP]
                for rec in reader.chunk_iterator(chunk_points):
                    n = len(rec)
                    if n == 0:
                        break
                    read += n
                    attrs = {_RENAME.get(name, name): np.asarray(rec[name]) for name in names}
                    if "scan_angle" in attrs:  # in degrees whatever the point format
                        raw = attrs["scan_angle"].astype(np.float32)
                        attrs["scan_angle"] = raw * np.float32(_SCAN_ANGLE_DEG[
                            "scan_angle_rank" in names])
                    yield PointChunk(np.asarray(rec.x, dtype=np.float64) * xy,
                                     np.asarray(rec.y, dtype=np.float64) * xy,
                                     np.asarray(rec.z, dtype=np.float64) * zf, attrs)
        except (laspy.errors.LaspyException, ValueError, RuntimeError, OSError, EOFError) as exc:
            raise FormatError(f"{self.path}: truncated or corrupt point data after {read} of "
                              f"{info.point_count} points ({exc}); re-export or re-download the "
                              "file") from None
        if read < info.point_count:
            raise FormatError(f"{self.path}: truncated: {read} of {info.point_count} points could "
                              "be read; re-export or re-download the file")
