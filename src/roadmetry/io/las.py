# SPDX-License-Identifier: BSD-3-Clause
"""LAS/LAZ 1.0-1.4 through laspy (LAZ decoded by lazrs), read in chunks."""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path

import laspy
import numpy as np

from roadmetry.errors import CRSError, FormatError
from roadmetry.io.base import (
    DEFAULT_CHUNK_POINTS,
    CloudInfo,
    CloudReader,
    PointChunk,
    passes_through,
    short_reason,
)
from roadmetry.io.crs import crs_label, resolve_units, same_crs

# Minimum point record length per point data record format (LAS 1.4 R15, Table 7 onwards).
_MIN_RECORD = {0: 20, 1: 28, 2: 26, 3: 34, 4: 57, 5: 63, 6: 30, 7: 36, 8: 38, 9: 59, 10: 67}
# laspy's names -> roadmetry's common attribute names.
_RENAME = {"scan_angle_rank": "scan_angle"}
# degrees per unit of the scan angle: formats 6-10 store 0.006 deg units, 0-5 whole degrees
_SCAN_ANGLE_DEG = {False: 0.006, True: 1.0}
_SKIP = {"X", "Y", "Z"}
#: What NaN becomes in LAS's 32-bit integer coordinates.
_NO_VALUE = np.iinfo(np.int32).min


def _corrupt(path, what, fix="re-export or re-download the file"):
    return FormatError(f"{path}: corrupt LAS header ({what}); {fix}")


def _walk_records(fh, path, start, count, end, head_len, len_fmt, len_at, kind):
    """Step over ``count`` (extended) variable-length records from ``start``: each must fit
    before ``end``. Returns where the last one ends. The count is bounded first, so that a
    damaged count is refused at once rather than looped over."""
    if count > max(end - start, 0) // head_len:
        raise _corrupt(path, f"{count} {kind} announced, but at most "
                       f"{max(end - start, 0) // head_len} fit in {end - start} bytes")
    pos = start
    for k in range(count):
        fh.seek(pos)
        rec = fh.read(head_len)
        if len(rec) < head_len:
            raise _corrupt(path, f"{kind} {k + 1} of {count} cut short")
        length = struct.unpack_from(len_fmt, rec, len_at)[0]
        pos += head_len + length
        if pos > end:
            raise _corrupt(path, f"{kind} {k + 1} of {count} ({length} bytes) runs past "
                           f"byte {end}")
    return pos


def _laz_chunks(fh, path, offset, size, vlr_start, nvlr, count, record_len):
    """The LAZ chunk table's bounds: its offset inside the file, and (for fixed-size
    chunks) the announced point count within what its chunks hold."""
    chunk_size = None
    pos = vlr_start
    for _ in range(nvlr):
        fh.seek(pos)
        rec = fh.read(54)
        length = struct.unpack_from("<H", rec, 20)[0]
        if rec[2:18].rstrip(b"\0") == b"laszip encoded" and \
                struct.unpack_from("<H", rec, 18)[0] == 22204 and length >= 16:
            chunk_size = struct.unpack_from("<I", fh.read(16), 12)[0]
        pos += 54 + length
    if chunk_size is None:
        raise _corrupt(path, "a LAZ file without its laszip record")
    fh.seek(offset)
    table = struct.unpack("<q", fh.read(8) or b"\0" * 8)[0]
    if table == -1 and size >= 8:  # written at the end by streaming writers
        fh.seek(size - 8)
        table = struct.unpack("<q", fh.read(8))[0]
    if not offset + 8 <= table <= size - 8:
        raise FormatError(f"{path}: truncated or corrupt LAZ data (its chunk table at byte "
                          f"{table}, outside the point data at {offset + 8}-{size - 8}); "
                          "re-export or re-download the file")
    fh.seek(table)
    version, chunks = struct.unpack("<II", fh.read(8))
    if chunks > (table - offset):  # each chunk holds at least one byte
        raise _corrupt(path, f"{chunks} LAZ chunks announced in {table - offset} bytes")
    # what ``count`` points can take at most: LAZ stores a chunk's first point raw and
    # codes the rest in fewer bytes than raw (random values expand it by a few per cent)
    most = int(1.5 * count * record_len) + chunks * (record_len + 1024) + 8 * (chunks + 2)
    if table - offset > most:
        raise FormatError(
            f"{path}: the header announces {count} points but the compressed data holds "
            f"{table - offset} bytes, more than {count} points of {record_len} bytes can take; "
            "repair the header's point count (rewrite the file with las2las or PDAL) or "
            "re-export it")
    if chunk_size not in (0, 0xFFFFFFFF) and chunks and \
            not (chunks - 1) * chunk_size < count <= chunks * chunk_size:
        raise FormatError(
            f"{path}: the header announces {count} points but the data holds {chunks} "
            f"chunk(s) of {chunk_size} points (between {(chunks - 1) * chunk_size + 1} and "
            f"{chunks * chunk_size}); repair the header's point count (rewrite the file "
            "with las2las or PDAL) or re-export it")


def check_las_header(path: Path) -> dict:
    """Check the header against the file before laspy allocates or loops over anything:
    the variable-length records (VLR and EVLR counts, offsets and lengths) must fit in the
    file, and the point count must be the data's (a LAS file's records between the point
    data offset and the end of the point data; a LAZ file's chunk table)."""
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(375)
        if len(head) < 227 or head[:4] != b"LASF":
            raise FormatError(f"{path}: not a LAS/LAZ file (no LASF signature or header cut "
                              "short)")
        major, minor = head[24], head[25]
        if major != 1 or minor > 4:
            raise FormatError(f"{path}: LAS version {major}.{minor} is not supported (1.0-1.4 "
                              "are)")
        encoding = struct.unpack_from("<H", head, 6)[0]
        header_size = struct.unpack_from("<H", head, 94)[0]
        offset = struct.unpack_from("<I", head, 96)[0]
        nvlr = struct.unpack_from("<I", head, 100)[0]
        fmt_byte = head[104]
        record_len = struct.unpack_from("<H", head, 105)[0]
        count = struct.unpack_from("<I", head, 107)[0]
        if minor >= 4 and len(head) >= 255:
            count = max(count, struct.unpack_from("<Q", head, 247)[0])
        compressed = bool(fmt_byte & 0x80) or path.suffix.lower() == ".laz"
        fmt = fmt_byte & 0x3F
        fix = "re-export or re-download the file"
        if header_size < 227 or offset < header_size or offset > size:
            raise _corrupt(path, f"point data offset {offset}, header size {header_size}, "
                           f"in a file of {size} bytes")
        if fmt not in _MIN_RECORD or record_len < _MIN_RECORD[fmt]:
            raise _corrupt(path, f"point format {fmt}, record length {record_len}")
        _walk_records(fh, path, header_size, nvlr, offset, 54, "<H", 20, "VLRs")
        end = size
        if minor >= 4 and len(head) >= 247:
            evlr_start = struct.unpack_from("<Q", head, 235)[0]
            nevlr = struct.unpack_from("<I", head, 243)[0]
            if nevlr:
                if not offset <= evlr_start <= size:
                    raise _corrupt(path, f"first EVLR at byte {evlr_start}, outside the "
                                   f"file's {size} bytes")
                _walk_records(fh, path, evlr_start, nevlr, size, 60, "<Q", 20, "EVLRs")
                end = evlr_start
        if minor >= 3 and encoding & 0b10:  # waveform packets inside the file, after points
            wave = struct.unpack_from("<Q", head, 227)[0]
            if offset <= wave < end:
                end = wave
        if not compressed:
            held = (end - offset) // record_len
            if count > held:
                raise FormatError(f"{path}: truncated: the header announces {count} points "
                                  f"but the file holds {held}; {fix}")
            if count < held:
                raise FormatError(
                    f"{path}: the header announces {count} points but the file holds "
                    f"{held}; repair the header's point count (rewrite the file with "
                    "las2las or PDAL) or re-export it")
        else:
            if count > 64 * max(end - offset, 1):
                raise FormatError(f"{path}: corrupt LAZ header ({count} points announced in "
                                  f"{end - offset} compressed bytes); {fix}")
            _laz_chunks(fh, path, offset, end, header_size, nvlr, count, record_len)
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
        except (CRSError, FormatError):
            raise
        except BaseException as exc:
            if passes_through(exc):
                raise
            raise FormatError(f"{self.path}: unreadable LAS header ({short_reason(exc)}); "
                              "re-export the file") from None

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
                    x, y, z = (np.asarray(c, dtype=np.float64) * u
                               for c, u in ((rec.x, xy), (rec.y, xy), (rec.z, zf)))
                    # NaN written into LAS's integer coordinates comes back as the
                    # integers' lowest value: no coordinate, so NaN again (refused, or
                    # dropped with read.drop_invalid)
                    for scaled, raw in ((x, rec.X), (y, rec.Y), (z, rec.Z)):
                        scaled[np.asarray(raw) == _NO_VALUE] = np.nan
                    yield PointChunk(x, y, z, attrs)
        except FormatError:
            raise
        except BaseException as exc:
            if passes_through(exc):
                raise
            raise FormatError(f"{self.path}: truncated or corrupt point data after {read} of "
                              f"{info.point_count} points ({short_reason(exc)}); re-export or "
                              "re-download the file") from None
        if read < info.point_count:
            raise FormatError(f"{self.path}: truncated: {read} of {info.point_count} points could "
                              "be read; re-export or re-download the file")
