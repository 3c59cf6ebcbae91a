# SPDX-License-Identifier: BSD-3-Clause
"""The surface grid as a GeoTIFF in the road frame and as CSV.

GeoTIFF layout: one float32 band per statistic (band descriptions are the
statistic names, ``count`` first), columns along the station s (column 0 at the
grid's first station), rows across the road with row 0 at the left edge t = +W.
The geotransform therefore maps (column, row) to (s, t):
``s = s0 + (col + 0.5) ds``, ``t = W - (row + 0.5) dt`` at cell centres. No CRS is
set: s and t are engineering coordinates along the path, drawn back onto a map
through :meth:`roadmetry.road.frame.RoadFrame.to_world`. Empty cells are NaN (nodata).

CSV: one row per non-empty cell, ``s_m,t_m`` (cell centre) then the statistics.
"""

from __future__ import annotations

import numba
import numpy as np
import rasterio
from rasterio.transform import Affine
from rasterio.windows import Window

from roadmetry.surface.grid import GridSpec, SurfaceGrid


class GridTiffWriter:
    """Write a road-length grid window by window (a column range at a time)."""

    def __init__(self, path, spec: GridSpec, names: tuple[str, ...], *, tags: dict | None = None):
        self.spec = spec
        self.names = names
        profile = dict(driver="GTiff", width=spec.n_s, height=spec.n_t, count=len(names),
                       dtype="float32", nodata=np.nan, compress="deflate", predictor=3,
                       transform=tiff_transform(spec))
        if spec.n_s >= 256 and spec.n_t >= 16:
            profile.update(tiled=True, blockxsize=256, blockysize=16 * (min(spec.n_t, 256) // 16))
        self._ds = rasterio.open(path, "w", **profile)
        for k, name in enumerate(names, start=1):
            self._ds.set_band_description(k, name)
        self._ds.update_tags(FRAME="road frame: x = station s (m), y = offset t (m, left +)",
                             **(tags or {}))

    def write(self, grid: SurfaceGrid):
        col0 = int(round((grid.spec.s0_m - self.spec.s0_m) / self.spec.cell_s_m))
        window = Window(col0, 0, grid.spec.n_s, self.spec.n_t)
        for k, name in enumerate(self.names, start=1):
            band = grid.stats[name].astype(np.float32)
            if name == "count":
                band = np.where(band > 0, band, np.nan).astype(np.float32)
            # (n_s, n_t) with t rising -> rows from t = +W down: transpose and flip.
            self._ds.write(band.T[::-1], k, window=window)

    def close(self):
        self._ds.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class GridOutputs:
    """Every grid file of a run: grid.tif and grid.csv, and per pass grid_pass_<id>.tif and
    grid_passes.csv; written window by window, closed together."""

    def __init__(self, folder, spec: GridSpec, names: tuple[str, ...], passes=()):
        self.names = names
        self.passes = list(passes)
        self.tiffs = {"all": GridTiffWriter(folder / "grid.tif", spec, names)}
        for p in self.passes:
            self.tiffs[p] = GridTiffWriter(folder / f"grid_pass_{p}.tif", spec, names,
                                           tags={"PASS": str(p)})
        self.csv = open(folder / "grid.csv", "wb")
        self.csv.write(csv_header(names))
        self.csv_pass = None
        if self.passes:
            self.csv_pass = open(folder / "grid_passes.csv", "wb")
            self.csv_pass.write(csv_header(names, with_pass=True))
        self.cells = 0

    def write(self, whole: SurfaceGrid, per_pass=()) -> None:
        self.tiffs["all"].write(whole)
        self.cells += write_grid_csv(self.csv, whole, self.names)
        for p, grid in zip(self.passes, per_pass):
            self.tiffs[p].write(grid)
            write_grid_csv(self.csv_pass, grid, self.names, pass_id=p)

    def close(self) -> None:
        for w in self.tiffs.values():
            w.close()
        self.csv.close()
        if self.csv_pass is not None:
            self.csv_pass.close()


def tiff_transform(spec: GridSpec) -> Affine:
    """The geotransform of a grid's GeoTIFF: (column, row) -> (s, t), row 0 at t = +W."""
    return Affine(spec.cell_s_m, 0.0, spec.s0_m, 0.0, -spec.cell_t_m,
                  spec.t0_m + spec.n_t * spec.cell_t_m)


def spec_of_tiff(tr: Affine, width: int, height: int) -> GridSpec:
    """The GridSpec of a grid GeoTIFF's geotransform (the inverse of :func:`tiff_transform`)."""
    return GridSpec(tr.c, tr.a, width, tr.f + tr.e * height, -tr.e, height)


def stored(band: np.ndarray, name: str) -> np.ndarray:
    """A band as its GeoTIFF holds it, read back: float32 values as float64, an empty
    cell NaN; ``count`` whole, 0 for an empty cell."""
    b = band.astype(np.float32)
    if name == "count":
        return np.nan_to_num(np.where(b > 0, b, np.nan), nan=0.0).astype(np.int32)
    return b.astype(np.float64)


def stored_grid(grid: SurfaceGrid) -> SurfaceGrid:
    """``grid`` as :func:`read_grid_tiff` gives it back from its GeoTIFF."""
    spec = spec_of_tiff(tiff_transform(grid.spec), grid.spec.n_s, grid.spec.n_t)
    return SurfaceGrid(spec, {n: stored(b, n) for n, b in grid.stats.items()})


def read_grid_tiff(path) -> SurfaceGrid:
    """Read a grid GeoTIFF written by :class:`GridTiffWriter` back into a SurfaceGrid."""
    with rasterio.open(path) as ds:
        spec = spec_of_tiff(ds.transform, ds.width, ds.height)
        stats = {}
        for k, name in enumerate(ds.descriptions, start=1):
            band = ds.read(k).astype(np.float64)[::-1].T
            if name == "count":
                band = np.nan_to_num(band, nan=0.0).astype(np.int32)
            stats[name] = band
    return SurfaceGrid(spec, stats)


def csv_header(names: tuple[str, ...], *, with_pass: bool = False) -> bytes:
    return (",".join((["pass"] if with_pass else []) + ["s_m", "t_m"] + list(names))
            + "\n").encode()


def write_grid_csv(fh, grid: SurfaceGrid, names: tuple[str, ...], *, pass_id=None) -> int:
    """Append CSV rows of a grid's non-empty cells to the binary file ``fh``.

    Stations and offsets are written with 3 decimals (mm), heights with 6 (um), counts
    as integers and the attribute means with 3.
    """
    i, j = np.nonzero(grid.stats["count"] > 0)
    cols = [grid.spec.s_centres_m[i], grid.spec.t_centres_m[j]]
    cols += [grid.stats[n][i, j] for n in names]
    decimals = [3, 3] + [0 if n == "count" else (6 if n.startswith("z_") else 3) for n in names]
    if pass_id is not None:
        cols.insert(0, np.full(len(i), pass_id))
        decimals.insert(0, 0)
    if len(i):
        fh.write(format_table(np.column_stack(cols).astype(np.float64), decimals))
    return len(i)


def format_table(table: np.ndarray, decimals) -> bytes:
    r"""Rows of comma-separated fixed-point numbers (``nan`` for NaN), one per line.

    >>> format_table(np.array([[1.5, -0.0004, 7.0], [np.nan, 12.25, 3.0]]), [2, 3, 0])
    b'1.50,-0.000,7\nnan,12.250,3\n'
    """
    table = np.ascontiguousarray(table, dtype=np.float64)
    out, used = _format_rows(table, np.asarray(decimals, dtype=np.int64))
    return out[:used].tobytes()


@numba.njit(cache=True)
def _format_rows(table, decimals):
    rows, cols = table.shape
    out = np.empty(rows * cols * 26 + rows, dtype=np.uint8)
    digits = np.empty(24, dtype=np.uint8)
    o = 0
    for r in range(rows):
        for c in range(cols):
            if c:
                out[o] = 44  # ','
                o += 1
            v = table[r, c]
            if v != v:
                out[o] = 110
                out[o + 1] = 97
                out[o + 2] = 110
                o += 3
                continue
            d = decimals[c]
            scale = 10.0 ** d
            if v < 0:
                out[o] = 45  # '-'
                o += 1
                v = -v
            q = np.int64(np.floor(v * scale + 0.5))
            n = 0
            while True:  # digits, last first, with the decimal point after d of them
                digits[n] = 48 + q % 10
                q //= 10
                n += 1
                if n == d:
                    digits[n] = 46  # '.'
                    n += 1
                if q == 0 and n > d + (1 if d else 0):
                    break
            for k in range(n - 1, -1, -1):
                out[o] = digits[k]
                o += 1
        out[o] = 10
        o += 1
    return out, o
