# SPDX-License-Identifier: BSD-3-Clause
"""PLY, ascii and binary (little and big endian): the ``vertex`` element, streamed."""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import numpy as np

from roadmetry.errors import FormatError
from roadmetry.io.base import DEFAULT_CHUNK_POINTS, CloudInfo, CloudReader, PointChunk
from roadmetry.io.crs import resolve_units

_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_RENAME = {"r": "red", "g": "green", "b": "blue", "diffuse_red": "red",
           "diffuse_green": "green", "diffuse_blue": "blue", "scalar_intensity": "intensity"}


def parse_ply_header(path) -> dict:
    """Format, vertex count and properties, and the byte offset of the body."""
    with open(path, "rb") as fh:
        first = fh.readline()
        if first.strip() != b"ply":
            raise FormatError(f"{path}: not a PLY file (first line is not 'ply')")
        fmt, vertex_count, props, elements, current = None, None, [], [], None
        while True:
            line = fh.readline()
            if not line:
                raise FormatError(f"{path}: PLY header has no end_header line; the file is cut "
                                  "short or not PLY")
            words = line.decode("ascii", "replace").split()
            if not words or words[0] in ("comment", "obj_info"):
                continue
            if words[0] == "format":
                fmt = words[1]
            elif words[0] == "element":
                current = words[1]
                elements.append((current, int(words[2])))
                if current == "vertex":
                    vertex_count = int(words[2])
            elif words[0] == "property" and current == "vertex":
                if words[1] == "list":
                    raise FormatError(f"{path}: list properties in the vertex element are not "
                                      "supported; export the vertices with scalar properties")
                if words[1] not in _TYPES:
                    raise FormatError(f"{path}: unknown PLY property type {words[1]!r}")
                props.append((words[2], _TYPES[words[1]]))
            elif words[0] == "end_header":
                body = fh.tell()
                break
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise FormatError(f"{path}: unknown PLY format {fmt!r}")
    if vertex_count is None:
        raise FormatError(f"{path}: PLY file has no vertex element")
    names = [p[0] for p in props]
    for axis in "xyz":
        if axis not in names:
            raise FormatError(f"{path}: PLY vertices have no {axis!r} property")
    if elements and elements[0][0] != "vertex" and fmt != "ascii":
        raise FormatError(f"{path}: the vertex element must come first in a binary PLY")
    return {"format": fmt, "vertex_count": vertex_count, "properties": props, "body": body}


class PlyReader(CloudReader):
    """PLY point clouds (faces, if any, are ignored)."""

    format_name = "PLY"
    extensions = (".ply",)

    @classmethod
    def sniff(cls, head: bytes) -> bool:
        return head[:4] in (b"ply\n", b"ply\r")

    def _header(self):
        return parse_ply_header(self.path)

    def info(self) -> CloudInfo:
        h = self._header()
        xy, z = resolve_units(self.user_crs, xy_unit_m=self.user_xy_unit_m,
                              z_unit_m=self.user_z_unit_m)
        dims = tuple(_RENAME.get(n, n) for n, _ in h["properties"] if n not in ("x", "y", "z"))
        return CloudInfo(self.path, self.format_name, h["vertex_count"], dims, self.user_crs,
                         xy, z, details={"encoding": h["format"]})

    def _dtype(self, h):
        order = ">" if h["format"] == "binary_big_endian" else "<"
        return np.dtype([(n, order + t) for n, t in h["properties"]])

    def chunks(self, chunk_points: int = DEFAULT_CHUNK_POINTS) -> Iterator[PointChunk]:
        h = self._header()
        info = self.info()
        dtype = self._dtype(h)
        n = h["vertex_count"]
        if h["format"] == "ascii":
            blocks = self._ascii_blocks(h, dtype, chunk_points)
        else:
            size = self.path.stat().st_size
            if h["body"] + n * dtype.itemsize > size:
                held = (size - h["body"]) // dtype.itemsize
                raise FormatError(f"{self.path}: truncated: the header announces {n} vertices but "
                                  f"the file holds {held}; re-export the file")
            mm = np.memmap(self.path, dtype=dtype, mode="r", offset=h["body"], shape=(n,))
            blocks = (np.array(mm[i:i + chunk_points]) for i in range(0, n, chunk_points))
        for block in blocks:
            yield _to_chunk(block, info.xy_unit_m, info.z_unit_m)

    def _ascii_blocks(self, h, dtype, chunk_points):
        n = h["vertex_count"]
        with open(self.path, "rb") as fh:
            fh.seek(h["body"])
            done = 0
            while done < n:
                take = min(chunk_points, n - done)
                lines = list(itertools.islice(fh, take))
                if len(lines) < take:
                    raise FormatError(f"{self.path}: truncated: {done + len(lines)} of {n} "
                                      "vertices present; re-export the file")
                try:
                    values = np.loadtxt(lines, dtype=np.float64, ndmin=2,
                                        usecols=range(len(dtype.names)))
                except ValueError as exc:
                    raise FormatError(f"{self.path}: bad vertex line near vertex {done} ({exc})"
                                      ) from None
                block = np.empty(len(values), dtype=dtype)
                for i, name in enumerate(dtype.names):
                    block[name] = values[:, i]
                done += take
                yield block


def _to_chunk(block: np.ndarray, xy: float, zf: float) -> PointChunk:
    attrs = {_RENAME.get(n, n): np.asarray(block[n]) for n in block.dtype.names
             if n not in ("x", "y", "z")}
    return PointChunk(block["x"].astype(np.float64) * xy, block["y"].astype(np.float64) * xy,
                      block["z"].astype(np.float64) * zf, attrs)
