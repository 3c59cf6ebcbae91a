# SPDX-License-Identifier: BSD-3-Clause
"""A cloud's description for ``roadmetry info``: header facts plus, from one streamed
pass, the exact extent and the density over the occupied area."""

from __future__ import annotations

import numpy as np

from roadmetry.io import iter_points
from roadmetry.io.base import CloudReader

#: Cell size used to measure the occupied area (m).
DENSITY_CELL_M = 0.5


def describe(reader: CloudReader, *, scan: bool = True) -> dict:
    """Points, extent (m), units, dimensions and, when ``scan``, density per occupied m²."""
    info = reader.info()
    out = {"format": info.format, "version": info.details.get("version"),
           "points": info.point_count, "xy_unit_m": info.xy_unit_m, "z_unit_m": info.z_unit_m,
           "dimensions": list(info.dimensions), "mins_m": info.mins, "maxs_m": info.maxs}
    if not scan and info.mins is not None:
        return out
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    cells = set()
    n = 0
    for chunk in iter_points(reader):
        xyz = np.column_stack([chunk.x, chunk.y, chunk.z])
        lo = np.minimum(lo, xyz.min(axis=0))
        hi = np.maximum(hi, xyz.max(axis=0))
        ij = np.floor(xyz[:, :2] / DENSITY_CELL_M).astype(np.int64)
        key = np.unique((ij[:, 0] << 32) | (ij[:, 1] & 0xFFFFFFFF))
        cells.update(key.tolist())
        n += len(chunk)
    area = len(cells) * DENSITY_CELL_M ** 2
    out.update(points=n, mins_m=tuple(lo), maxs_m=tuple(hi), area_m2=area,
               density_per_m2=n / area if area else 0.0)
    return out
