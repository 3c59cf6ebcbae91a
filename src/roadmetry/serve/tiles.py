# SPDX-License-Identifier: BSD-3-Clause
"""Web-map tiles: the XYZ tile grid of Web Mercator (EPSG:3857) and Mapbox Vector Tiles.

A tile (z, x, y) covers a square of the 3857 plane; the MVT encoding (version 2.1 of the
Mapbox Vector Tile specification) writes each layer's features in integer tile
coordinates (``extent`` units a side, y down) as protobuf messages. The encoder here
writes polygons and lines already transformed to 3857; the PostGIS backend uses
``ST_AsMVT`` for the same layers.

>>> tile_bounds(0, 0, 0)[2] == -tile_bounds(0, 0, 0)[0] == HALF_WORLD_M
True
"""

from __future__ import annotations

import math
import struct

import numpy as np

from roadmetry.errors import InputError

#: Half the side of the Web Mercator square, m (pi times the sphere's radius).
HALF_WORLD_M = math.pi * 6378137.0
#: The deepest zoom served (a tile 0.6 m a side at the equator).
MAX_ZOOM = 24
#: Tile coordinates a side (the MVT default).
EXTENT = 4096


def check_tile(z, x, y) -> tuple[int, int, int]:
    """(z, x, y) as ints when they name a tile, else an InputError saying what is wrong.

    >>> check_tile("3", "7", 0)
    (3, 7, 0)
    """
    try:
        z, x, y = int(z), int(x), int(y)
    except (TypeError, ValueError):
        raise InputError(f"tile {z}/{x}/{y}: give whole numbers z/x/y") from None
    if not 0 <= z <= MAX_ZOOM:
        raise InputError(f"tile {z}/{x}/{y}: zoom must lie in 0..{MAX_ZOOM}")
    n = 1 << z
    if not (0 <= x < n and 0 <= y < n):
        raise InputError(f"tile {z}/{x}/{y}: at zoom {z}, x and y lie in 0..{n - 1}")
    return z, x, y


def tile_bounds(z: int, x: int, y: int) -> tuple[float, float, float, float]:
    """(xmin, ymin, xmax, ymax) of tile (z, x, y) in EPSG:3857, m."""
    side = 2 * HALF_WORLD_M / (1 << z)
    x0 = -HALF_WORLD_M + x * side
    y1 = HALF_WORLD_M - y * side
    return x0, y1 - side, x0 + side, y1


def metres_per_pixel(z: int, lat_deg: float, tile_px: int = 512) -> float:
    """Ground metres a screen pixel spans at zoom ``z`` and latitude ``lat_deg`` (tiles
    ``tile_px`` wide, MapLibre's 512)."""
    return 2 * HALF_WORLD_M / (1 << z) / tile_px * math.cos(math.radians(lat_deg))


def check_bbox(text: str) -> tuple[float, float, float, float]:
    """``west,south,east,north`` in degrees as floats, else an InputError.

    >>> check_bbox("4.8,52.3,4.9,52.4")
    (4.8, 52.3, 4.9, 52.4)
    """
    try:
        v = tuple(float(p) for p in str(text).split(","))
    except ValueError:
        v = ()
    if len(v) != 4 or not all(math.isfinite(a) for a in v):
        raise InputError(f"bbox {text!r}: give west,south,east,north in degrees")
    w, s, e, n = v
    if not (-180 <= w < e <= 180 and -90 <= s < n <= 90):
        raise InputError(f"bbox {text!r}: west < east in -180..180 and south < north in "
                         "-90..90")
    return v


# -- protobuf writing --------------------------------------------------------------------

def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _key(field: int, wire: int) -> bytes:
    return _varint((field << 3) | wire)


def _bytes_field(field: int, data: bytes) -> bytes:
    return _key(field, 2) + _varint(len(data)) + data


def _packed(field: int, values) -> bytes:
    return _bytes_field(field, b"".join(_varint(int(v)) for v in values))


def _zigzag(a: np.ndarray) -> np.ndarray:
    a = a.astype(np.int64)
    return (a << 1) ^ (a >> 63)


def _value(v) -> bytes:
    """One Value message: strings, bools, whole numbers as sint, others as double."""
    if isinstance(v, str):
        return _bytes_field(1, v.encode("utf-8"))
    if isinstance(v, (bool, np.bool_)):
        return _key(7, 0) + _varint(int(v))
    if isinstance(v, (int, np.integer)):
        return _key(6, 0) + _varint(int(_zigzag(np.array([v]))[0]))
    return _key(3, 1) + struct.pack("<d", float(v))


# -- geometry ----------------------------------------------------------------------------

def to_tile(xy: np.ndarray, bounds, extent: int = EXTENT) -> np.ndarray:
    """3857 coordinates (n, 2) as integer tile coordinates of the tile with ``bounds``."""
    x0, y0, x1, y1 = bounds
    sx = extent / (x1 - x0)
    return np.column_stack([np.round((xy[:, 0] - x0) * sx),
                            np.round((y1 - xy[:, 1]) * sx)]).astype(np.int64)


def _dedup(p: np.ndarray) -> np.ndarray:
    keep = np.ones(len(p), bool)
    keep[1:] = np.any(p[1:] != p[:-1], axis=1)
    return p[keep]


def _commands(parts, closed: bool) -> list[int] | None:
    """The geometry command integers of rings (closed) or lines, in tile coordinates;
    None where nothing is left after rounding."""
    out: list[int] = []
    cursor = np.zeros(2, np.int64)
    for part in parts:
        p, exterior = part if closed else (part, True)
        p = _dedup(p)
        if closed:
            if len(p) > 1 and np.all(p[0] == p[-1]):
                p = p[:-1]
            if len(p) < 3:
                continue
            x, y = p[:, 0].astype(float), p[:, 1].astype(float)
            area = np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
            if area == 0:
                continue
            # the exterior ring's area positive in tile coordinates, the holes' negative
            if (area > 0) != exterior:
                p = p[::-1]
        elif len(p) < 2:
            continue
        d = np.diff(np.vstack([cursor, p]), axis=0)
        z = _zigzag(d)
        cursor = p[-1]
        out += [(1 & 7) | (1 << 3), int(z[0, 0]), int(z[0, 1])]
        out.append((2 & 7) | ((len(p) - 1) << 3))
        out += z[1:].ravel().tolist()
        if closed:
            out.append((7 & 7) | (1 << 3))
    return out or None


def polygon_parts(geom, bounds, extent: int = EXTENT) -> list:
    """The rings of a (Multi)Polygon in 3857 as (tile coordinates, is an exterior)."""
    import shapely

    out = []
    for poly in shapely.get_parts(geom):
        if poly.is_empty:
            continue
        out.append((to_tile(np.asarray(poly.exterior.coords)[:, :2], bounds, extent), True))
        out += [(to_tile(np.asarray(h.coords)[:, :2], bounds, extent), False)
                for h in poly.interiors]
    return out


def encode_layer(name: str, features, *, kind: str, extent: int = EXTENT) -> bytes:
    """One MVT layer. ``features``: (id or None, {property: value}, parts) with parts a list of
    tile-coordinate arrays (rings with their exterior flag, as :func:`polygon_parts` gives
    them, for ``kind`` "polygon"; lines for "line"); None or NaN properties are left out. Features nothing is left of
    after rounding are dropped."""
    geom_type = {"line": 2, "polygon": 3}[kind]
    keys: dict[str, int] = {}
    values: dict[tuple, int] = {}
    body = bytearray()
    for fid, props, parts in features:
        cmds = _commands(parts, closed=kind == "polygon")
        if cmds is None:
            continue
        tags = []
        for k, v in props.items():
            if v is None or (isinstance(v, float) and not math.isfinite(v)):
                continue
            if isinstance(v, np.floating):
                v = float(v)
            ki = keys.setdefault(k, len(keys))
            vi = values.setdefault((type(v).__name__, v), len(values))
            tags += [ki, vi]
        feat = (b"" if fid is None else _key(1, 0) + _varint(int(fid))) + \
            _packed(2, tags) + _key(3, 0) + _varint(geom_type) + _packed(4, cmds)
        body += _bytes_field(2, feat)
    if not body:
        return b""
    layer = bytearray(_key(15, 0) + _varint(2) + _bytes_field(1, name.encode("utf-8")))
    layer += body
    for k in keys:
        layer += _bytes_field(3, k.encode("utf-8"))
    for (_, v) in values:
        layer += _bytes_field(4, _value(v))
    layer += _key(5, 0) + _varint(extent)
    return _bytes_field(3, bytes(layer))
