# SPDX-License-Identifier: BSD-3-Clause
"""PCD (Point Cloud Library) v0.5-0.7: ascii, binary and binary_compressed (LZF)."""

from __future__ import annotations

import itertools
import struct
from collections.abc import Iterator

import numba
import numpy as np

from roadmetry.errors import FormatError
from roadmetry.io.base import DEFAULT_CHUNK_POINTS, CloudInfo, CloudReader, PointChunk
from roadmetry.io.crs import resolve_units

_RENAME = {"rgb": "rgb_packed", "rgba": "rgb_packed", "t": "time", "timestamp": "time",
           "time_stamp": "time", "ring": "ring", "channel": "ring"}


def parse_pcd_header(path) -> dict:
    """Fields, types, point count, data encoding and the byte offset of the body."""
    keys = {}
    with open(path, "rb") as fh:
        for _ in range(64):
            line = fh.readline()
            if not line:
                break
            text = line.decode("ascii", "replace").strip()
            if not text or text.startswith("#"):
                continue
            word, _, rest = text.partition(" ")
            keys[word.upper()] = rest.split()
            if word.upper() == "DATA":
                break
        body = fh.tell()
    needed = ("FIELDS", "SIZE", "TYPE", "DATA")
    if any(k not in keys for k in needed):
        raise FormatError(f"{path}: not a PCD file or header incomplete (needs FIELDS, SIZE, TYPE, "
                          "DATA)")
    fields = keys["FIELDS"]
    sizes = [int(s) for s in keys["SIZE"]]
    types = keys["TYPE"]
    counts = [int(c) for c in keys.get("COUNT", ["1"] * len(fields))]
    if not (len(fields) == len(sizes) == len(types) == len(counts)):
        raise FormatError(f"{path}: PCD header's FIELDS, SIZE, TYPE and COUNT differ in length")
    if "POINTS" in keys:
        n = int(keys["POINTS"][0])
    else:
        n = int(keys["WIDTH"][0]) * int(keys.get("HEIGHT", ["1"])[0])
    dtype = []
    for f, s, t, c in zip(fields, sizes, types, counts):
        code = {"F": "f", "U": "u", "I": "i"}.get(t.upper())
        if code is None:
            raise FormatError(f"{path}: unknown PCD field type {t!r}")
        name = "_" if f == "_" else f
        dtype.append((name, f"<{code}{s}") if c == 1 else (name, f"<{code}{s}", (c,)))
    # Padding fields are all called "_": make the names unique.
    seen = itertools.count()
    dtype = [((f"_pad{next(seen)}",) + d[1:]) if d[0] == "_" else d for d in dtype]
    for axis in "xyz":
        if axis not in fields:
            raise FormatError(f"{path}: PCD file has no {axis!r} field")
    return {"dtype": np.dtype(dtype), "count": n, "data": keys["DATA"][0].lower(), "body": body}


@numba.njit(cache=True)
def _lzf_decompress(src, out_size):
    # LibLZF format: a control byte < 32 starts a literal run of ctrl + 1 bytes; otherwise the
    # top three bits are a back-reference length (7 means one extra length byte follows) and the
    # low five bits with the next byte are the distance minus one.
    out = np.empty(out_size, dtype=np.uint8)
    i = 0
    o = 0
    n = src.shape[0]
    while i < n:
        ctrl = src[i]
        i += 1
        if ctrl < 32:
            run = ctrl + 1
            if o + run > out_size or i + run > n:
                return out, -1
            out[o:o + run] = src[i:i + run]
            o += run
            i += run
        else:
            length = ctrl >> 5
            if length == 7:
                if i >= n:
                    return out, -1
                length += src[i]
                i += 1
            if i >= n:
                return out, -1
            ref = o - ((ctrl & 0x1F) << 8) - 1 - src[i]
            i += 1
            length += 2
            if ref < 0 or o + length > out_size:
                return out, -1
            for k in range(length):
                out[o] = out[ref + k]
                o += 1
    return out, o


def lzf_decompress(data: bytes, out_size: int) -> bytes:
    """Decompress an LZF block of known uncompressed size."""
    out, n = _lzf_decompress(np.frombuffer(data, dtype=np.uint8), out_size)
    if n != out_size:
        raise ValueError("corrupt LZF block")
    return out.tobytes()


class PcdReader(CloudReader):
    """Point Cloud Library PCD files."""

    format_name = "PCD"
    extensions = (".pcd",)

    @classmethod
    def sniff(cls, head: bytes) -> bool:
        return head.startswith(b"# .PCD") or head.startswith(b"VERSION")

    def info(self) -> CloudInfo:
        h = parse_pcd_header(self.path)
        xy, z = resolve_units(self.user_crs, xy_unit_m=self.user_xy_unit_m,
                              z_unit_m=self.user_z_unit_m)
        dims = tuple(_RENAME.get(n, n) for n in h["dtype"].names
                     if n not in ("x", "y", "z") and not n.startswith("_pad"))
        return CloudInfo(self.path, self.format_name, h["count"], dims, self.user_crs, xy, z,
                         details={"encoding": h["data"]})

    def chunks(self, chunk_points: int = DEFAULT_CHUNK_POINTS) -> Iterator[PointChunk]:
        h = parse_pcd_header(self.path)
        info = self.info()
        dtype, n = h["dtype"], h["count"]
        size = self.path.stat().st_size
        fix = "re-export the file"
        if h["data"] == "binary":
            if h["body"] + n * dtype.itemsize > size:
                raise FormatError(f"{self.path}: truncated: the header announces {n} points but "
                                  f"the file holds {(size - h['body']) // dtype.itemsize}; {fix}")
            mm = np.memmap(self.path, dtype=dtype, mode="r", offset=h["body"], shape=(n,))
            blocks = (np.array(mm[i:i + chunk_points]) for i in range(0, n, chunk_points))
        elif h["data"] == "binary_compressed":
            blocks = iter([self._compressed(h)])
        elif h["data"] == "ascii":
            blocks = self._ascii(h, chunk_points)
        else:
            raise FormatError(f"{self.path}: unknown PCD DATA encoding {h['data']!r}")
        for block in blocks:
            for start in range(0, len(block), chunk_points):
                yield _to_chunk(block[start:start + chunk_points], info.xy_unit_m, info.z_unit_m)

    def _compressed(self, h) -> np.ndarray:
        # One LZF block holding the fields one after the other (structure of arrays).
        dtype, n = h["dtype"], h["count"]
        with open(self.path, "rb") as fh:
            fh.seek(h["body"])
            sizes = fh.read(8)
            if len(sizes) < 8:
                raise FormatError(f"{self.path}: truncated compressed PCD body; re-export the file")
            csize, usize = struct.unpack("<II", sizes)
            data = fh.read(csize)
        if len(data) < csize or usize != n * dtype.itemsize:
            raise FormatError(f"{self.path}: truncated or inconsistent compressed PCD body; "
                              "re-export the file")
        try:
            raw = lzf_decompress(data, usize)
        except ValueError:
            raise FormatError(f"{self.path}: corrupt LZF data in the PCD body; re-export the file"
                              ) from None
        out = np.empty(n, dtype=dtype)
        offset = 0
        for name in dtype.names:
            field = dtype.fields[name][0]
            count = n * max(1, field.itemsize // field.base.itemsize)
            out[name] = np.frombuffer(raw, dtype=field.base, count=count,
                                      offset=offset).reshape(out[name].shape)
            offset += field.itemsize * n
        return out

    def _ascii(self, h, chunk_points):
        dtype, n = h["dtype"], h["count"]
        width = sum(int(np.prod(dtype.fields[name][0].shape or (1,))) for name in dtype.names)
        with open(self.path, "rb") as fh:
            fh.seek(h["body"])
            done = 0
            while done < n:
                lines = list(itertools.islice(fh, min(chunk_points, n - done)))
                if not lines:
                    raise FormatError(f"{self.path}: truncated: {done} of {n} points present")
                values = np.loadtxt(lines, dtype=np.float64, ndmin=2)
                if values.shape[1] != width:
                    raise FormatError(f"{self.path}: ascii rows have {values.shape[1]} values, the "
                                      f"header declares {width}")
                block = np.empty(len(values), dtype=dtype)
                col = 0
                for name in dtype.names:
                    k = int(np.prod(dtype.fields[name][0].shape or (1,)))
                    block[name] = values[:, col:col + k].reshape(block[name].shape)
                    col += k
                done += len(values)
                yield block


def _to_chunk(block, xy, zf) -> PointChunk:
    attrs = {}
    for name in block.dtype.names:
        if name in ("x", "y", "z") or name.startswith("_pad"):
            continue
        values = np.asarray(block[name])
        if name in ("rgb", "rgba"):
            # PCL packs 8-bit colour into the bytes of a float32.
            packed = values.view(np.uint32) if values.dtype.itemsize == 4 \
                else values.astype(np.uint32)
            attrs["red"] = ((packed >> 16) & 0xFF).astype(np.uint8)
            attrs["green"] = ((packed >> 8) & 0xFF).astype(np.uint8)
            attrs["blue"] = (packed & 0xFF).astype(np.uint8)
            continue
        attrs[_RENAME.get(name, name)] = values
    return PointChunk(block["x"].astype(np.float64) * xy, block["y"].astype(np.float64) * xy,
                      block["z"].astype(np.float64) * zf, attrs)


def write_pcd(path, fields: dict[str, np.ndarray]) -> None:
    """Write a binary PCD v0.7 file of one-value fields (``x``, ``y``, ``z`` first), each
    kept in its array's type (float, signed or unsigned integer)."""
    names = list(fields)
    n = len(fields[names[0]])
    dtype = np.dtype([(k, np.asarray(v).dtype.newbyteorder("<")) for k, v in fields.items()])
    rec = np.empty(n, dtype=dtype)
    for k, v in fields.items():
        rec[k] = v
    kinds = {"f": "F", "i": "I", "u": "U"}
    head = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
            f"FIELDS {' '.join(names)}\n"
            f"SIZE {' '.join(str(dtype[k].itemsize) for k in names)}\n"
            f"TYPE {' '.join(kinds[dtype[k].kind] for k in names)}\n"
            f"COUNT {' '.join('1' for _ in names)}\n"
            f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n")
    with open(path, "wb") as fh:
        fh.write(head.encode("ascii"))
        fh.write(rec.tobytes())
