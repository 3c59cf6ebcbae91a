# SPDX-License-Identifier: BSD-3-Clause
"""Point-cloud readers behind one interface.

:func:`open_cloud` picks a reader by the file's first bytes, then by its extension,
from the explicit registry :data:`READERS`. Every reader streams
:class:`~roadmetry.io.base.PointChunk` blocks with coordinates in metres.
"""

from __future__ import annotations

from pathlib import Path

from roadmetry.errors import FormatError, InputError
from roadmetry.io.base import DEFAULT_CHUNK_POINTS, CloudInfo, CloudReader, PointChunk, check_finite
from roadmetry.io.crs import parse_crs, unit_factor
from roadmetry.io.e57 import E57Reader
from roadmetry.io.las import LasReader
from roadmetry.io.pcd import PcdReader
from roadmetry.io.ply import PlyReader
from roadmetry.io.text import TextReader

#: Reader classes, tried in this order by content, then by extension.
READERS: tuple[type[CloudReader], ...] = (LasReader, PlyReader, PcdReader, E57Reader, TextReader)

__all__ = ["open_cloud", "iter_points", "CloudInfo", "CloudReader", "PointChunk", "READERS",
           "DEFAULT_CHUNK_POINTS"]


def open_cloud(path, *, crs=None, units=None, z_units=None, columns=None) -> CloudReader:
    """A reader for ``path``.

    Parameters
    ----------
    path : path-like
        LAS/LAZ, PLY, PCD, E57, or delimited text (XYZ/CSV/TXT).
    crs : str or pyproj.CRS, optional
        The CRS when the file has none (``EPSG:7415``); refused when it contradicts the file's.
    units, z_units : str or float, optional
        Horizontal and vertical units (``m``, ``mm``, ``ft``, ``us-ft``) overriding the CRS's.
    columns : dict, optional
        Column mapping for text files, see :mod:`roadmetry.io.text`.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file; check the path")
    if path.is_dir():
        raise InputError(f"{path}: is a folder; give a point-cloud file")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: the file is empty; give a non-empty cloud")
    with open(path, "rb") as fh:
        head = fh.read(64)
    kwargs = dict(crs=parse_crs(crs), xy_unit_m=unit_factor(units), z_unit_m=unit_factor(z_units),
                  columns=columns)
    for cls in READERS:
        if cls.sniff(head):
            return cls(path, **kwargs)
    suffix = path.suffix.lower()
    for cls in READERS:
        if suffix in cls.extensions:
            if cls is not TextReader:
                raise FormatError(f"{path}: the content is not {cls.format_name} although the name "
                                  "says so; the file is corrupt or misnamed")
            if b"\x00" in head:
                raise FormatError(f"{path}: binary content in a text point file; the file is "
                                  "corrupt or misnamed")
            return cls(path, **kwargs)
    known = sorted({e for cls in READERS for e in cls.extensions})
    raise FormatError(f"{path}: unknown point-cloud format {suffix or '(no extension)'!r}; use one "
                      f"of {', '.join(known)}")


def iter_points(reader: CloudReader, *, chunk_points: int = DEFAULT_CHUNK_POINTS,
                drop_invalid: bool = False):
    """Chunks of ``reader`` checked for NaN/inf coordinates; refuses an empty cloud."""
    seen = 0
    for chunk in reader.chunks(chunk_points):
        checked = check_finite(chunk, reader.path, start_index=seen, drop_invalid=drop_invalid)
        seen += len(chunk)
        if len(checked):
            yield checked
    if seen == 0:
        raise InputError(f"{reader.path}: the cloud holds no points; give a non-empty cloud")
