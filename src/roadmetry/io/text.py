# SPDX-License-Identifier: BSD-3-Clause
"""Delimited text (XYZ, CSV, TXT): one point a line, columns mapped by name or position.

The delimiter (comma, semicolon, tab or blanks) is taken from the first data line.
A first line holding any non-numeric field is a header of column names. Without a
mapping, columns named x, y, z (any case) are the coordinates, or the first three
columns when there is no header; other columns keep their names (``col3``, ... when
there is no header). A mapping such as ``{"x": "Easting", "y": "Northing", "z": "H",
"intensity": "4"}`` names columns by header name or 0-based position.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import numpy as np

from roadmetry.errors import FormatError, InputError
from roadmetry.io.base import DEFAULT_CHUNK_POINTS, CloudInfo, CloudReader, PointChunk
from roadmetry.io.crs import resolve_units


def _split(line: str, delimiter: str | None) -> list[str]:
    return [f.strip() for f in (line.split(delimiter) if delimiter else line.split())]


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


class TextReader(CloudReader):
    """XYZ, CSV and TXT point lists."""

    format_name = "text"
    extensions = (".xyz", ".csv", ".txt", ".pts", ".asc")

    def _layout(self):
        with open(self.path, "r", encoding="utf-8", errors="replace") as fh:
            skipped = 0
            first = None
            for line in fh:
                if line.strip() and not line.lstrip().startswith(("#", "//")):
                    first = line
                    break
                skipped += 1
        if first is None:
            raise InputError(f"{self.path}: the file holds no points; give a non-empty cloud")
        delimiter = next((d for d in (",", ";", "\t") if d in first), None)
        fields = _split(first, delimiter)
        has_header = not all(_is_number(f) for f in fields)
        names = [f if has_header else f"col{i}" for i, f in enumerate(fields)]
        mapping = dict(self.columns or {})
        lower = {n.lower(): i for i, n in enumerate(names)}
        for axis, default in (("x", 0), ("y", 1), ("z", 2)):
            if axis not in mapping:
                mapping[axis] = names[lower[axis]] if axis in lower else (
                    None if has_header else names[default])
        index = {}
        for target, source in mapping.items():
            if source is None:
                raise InputError(f"{self.path}: no column for {target!r} among {names}; pass "
                                 f"--columns {target}=NAME")
            if source in names:
                index[target] = names.index(source)
            elif str(source).isdigit() and int(source) < len(names):
                index[target] = int(source)
            else:
                raise InputError(f"{self.path}: column {source!r} (for {target!r}) not found "
                                 f"among {names}; fix --columns")
        used = set(index.values())
        for i, n in enumerate(names):
            if i not in used:
                index[n] = i
        return {"delimiter": delimiter, "skip": skipped + (1 if has_header else 0),
                "index": index, "has_header": has_header}

    def info(self) -> CloudInfo:
        if getattr(self, "_info", None) is not None:  # counting lines reads the whole file
            return self._info
        layout = self._layout()
        with open(self.path, "rb") as fh:
            lines = sum(1 for line in fh
                        if line.strip() and not line.lstrip().startswith((b"#", b"//")))
        count = lines - int(layout["has_header"])
        xy, z = resolve_units(self.user_crs, xy_unit_m=self.user_xy_unit_m,
                              z_unit_m=self.user_z_unit_m)
        dims = tuple(k for k in layout["index"] if k not in ("x", "y", "z"))
        self._info = CloudInfo(self.path, self.format_name, int(count), dims, self.user_crs, xy,
                               z, details={"delimiter": layout["delimiter"] or "blanks"})
        return self._info

    def chunks(self, chunk_points: int = DEFAULT_CHUNK_POINTS) -> Iterator[PointChunk]:
        layout = self._layout()
        xy, zf = resolve_units(self.user_crs, xy_unit_m=self.user_xy_unit_m,
                               z_unit_m=self.user_z_unit_m)
        with open(self.path, "r", encoding="utf-8", errors="replace") as fh:
            for _ in range(layout["skip"]):
                next(fh)
            lineno = layout["skip"]
            while True:
                lines = [ln for ln in itertools.islice(fh, chunk_points)
                         if ln.strip() and not ln.lstrip().startswith(("#", "//"))]
                if not lines:
                    break
                try:
                    values = np.loadtxt(lines, delimiter=layout["delimiter"], dtype=np.float64,
                                        ndmin=2)
                except ValueError as exc:
                    raise FormatError(f"{self.path}: unreadable line after line {lineno} ({exc}); "
                                      "every row needs the same numeric columns") from None
                lineno += len(lines)
                idx = layout["index"]
                attrs = {k: values[:, i] for k, i in idx.items() if k not in ("x", "y", "z")}
                yield PointChunk(values[:, idx["x"]] * xy, values[:, idx["y"]] * xy,
                                 values[:, idx["z"]] * zf, attrs)

