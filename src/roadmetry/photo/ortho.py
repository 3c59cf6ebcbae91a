# SPDX-License-Identifier: BSD-3-Clause
"""A true orthophoto of the pavement from the fused cloud and the images.

Every orthophoto pixel (a square of ``gsd_m`` in the survey's CRS) is lifted onto the
pavement's surface model, the fused cloud's mean height in cells of ``cell_m`` (empty
cells take their nearest filled neighbour's within ``fill_m``; farther, the pixel has no
surface and stays empty), projected into every image whose footprint reaches it, and
given the per-band median of the images' colours there (bilinear), leaving out the views
where it falls outside the image or on a masked pixel (a vehicle: the user's masks or
the detector's). A pixel is drawn from where it truly lies, not from where a plane would
put it (a true orthophoto: the relief of ruts and settlements moves no pixel), and a
vehicle that stood there in some exposures is removed where other views see the road:
the masks leave those views out, and without masks the median over the views, most of
which saw the road, rejects it. Under a parked vehicle, which no view sees past, the
pixels keep the vehicle's colour where the views are not masked and are empty where
they are.

Written as a GeoTIFF (4 bands: red, green, blue, alpha 255 where one view or more saw
the pixel; tiled, deflate) in tiles of ``tile_px`` pixels a side, so the memory does not
grow with the survey.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rasterio
from rasterio.transform import from_origin
from rasterio.windows import Window
from scipy import ndimage

from roadmetry.photo.flight import footprint


def surface_model(xyz, cell_m: float, *, fill_m: float):
    """(heights (nx, ny), x0, y0): the mean height of the points ``xyz`` (n, 3) per cell of
    ``cell_m`` (cell (i, j) spans x0 + i cell_m .. x0 + (i + 1) cell_m), empty cells taking
    their nearest filled cell's height within ``fill_m`` and NaN beyond."""
    xyz = np.asarray(xyz, dtype=float)
    x0, y0 = float(xyz[:, 0].min()), float(xyz[:, 1].min())
    i = np.floor((xyz[:, 0] - x0) / cell_m).astype(np.int64)
    j = np.floor((xyz[:, 1] - y0) / cell_m).astype(np.int64)
    shape = (int(i.max()) + 1, int(j.max()) + 1)
    flat = i * shape[1] + j
    n = np.bincount(flat, minlength=shape[0] * shape[1]).reshape(shape)
    total = np.bincount(flat, weights=xyz[:, 2], minlength=shape[0] * shape[1]).reshape(shape)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = np.where(n > 0, total / n, np.nan)
    empty = n == 0
    if empty.any() and (~empty).any():
        dist, (ii, jj) = ndimage.distance_transform_edt(empty, return_indices=True)
        z = np.where(empty & (dist * cell_m <= fill_m), z[ii, jj], z)
    return z, x0, y0


def write_orthophoto(path: Path, xyz, cams, imgs, masks, *, gsd_m: float, cell_m: float,
                     fill_m: float, crs=None, tile_px: int = 512) -> dict:
    """Write the true orthophoto of the fused pavement ``xyz`` from ``cams`` and their
    images ``imgs`` (``masks``: per image a boolean mask of pixels to leave out, or None)
    into ``path``; its size, pixel and the share of its pixels seen."""
    z, zx0, zy0 = surface_model(xyz, cell_m, fill_m=fill_m)
    x_min, y_min = zx0, zy0
    x_max, y_max = zx0 + z.shape[0] * cell_m, zy0 + z.shape[1] * cell_m
    width = int(np.ceil((x_max - x_min) / gsd_m))
    height = int(np.ceil((y_max - y_min) / gsd_m))
    # each image's footprint on the pavement's level, grown by 1 m (the relief, a tilted
    # view): x_min, y_min, x_max, y_max
    ground_z = float(np.nanmedian(z))
    boxes = np.array([footprint(c, ground_z).buffer(1.0).bounds for c in cams])
    profile = {"driver": "GTiff", "width": width, "height": height, "count": 4,
               "dtype": "uint8", "crs": crs, "transform": from_origin(x_min, y_max, gsd_m, gsd_m),
               "tiled": True, "blockxsize": 256, "blockysize": 256, "compress": "deflate",
               "photometric": "RGB", "alpha": "YES"}
    seen = 0
    with rasterio.open(path, "w", **profile) as dst:
        dst.colorinterp = [rasterio.enums.ColorInterp.red, rasterio.enums.ColorInterp.green,
                           rasterio.enums.ColorInterp.blue, rasterio.enums.ColorInterp.alpha]
        for r0 in range(0, height, tile_px):
            for c0 in range(0, width, tile_px):
                h, w = min(tile_px, height - r0), min(tile_px, width - c0)
                tile, n = _tile(z, zx0, zy0, cell_m, x_min + (c0 + 0.5 + np.arange(w)) * gsd_m,
                                y_max - (r0 + 0.5 + np.arange(h)) * gsd_m, cams, imgs, masks,
                                boxes)
                seen += int(n)
                dst.write(tile, window=Window(c0, r0, w, h))
    return {"orthophoto_gsd_m": gsd_m, "orthophoto_px": [width, height],
            "orthophoto_seen_pct": round(100.0 * seen / max(width * height, 1), 2)}


def _tile(z, zx0, zy0, cell_m, xs, ys, cams, imgs, masks, boxes):
    """(bands (4, h, w) uint8, pixels seen) of the orthophoto pixels at centres ``xs``
    (columns) x ``ys`` (rows)."""
    X, Y = np.meshgrid(xs, ys)
    # the surface model's height there, bilinear between its cell centres
    fi = (X.ravel() - zx0) / cell_m - 0.5
    fj = (Y.ravel() - zy0) / cell_m - 0.5
    Z = ndimage.map_coordinates(np.nan_to_num(z, nan=-1e9), [fi, fj], order=1, mode="nearest")
    near = ndimage.map_coordinates(np.isfinite(z).astype(float), [fi, fj], order=1,
                                   mode="constant")
    ok = (near > 0.999) & (Z > -1e8)
    out = np.zeros((4, X.size), np.uint8)
    if not ok.any():
        return out.reshape(4, *X.shape), 0
    P = np.column_stack([X.ravel()[ok], Y.ravel()[ok], Z[ok]])
    reach = (boxes[:, 0] <= xs.max()) & (boxes[:, 2] >= xs.min()) & \
        (boxes[:, 1] <= ys.max()) & (boxes[:, 3] >= ys.min())
    views = []
    for k in np.flatnonzero(reach):
        cam, img = cams[k], imgs[k]
        uv, depth = cam.project(P)
        u, v = uv[:, 0], uv[:, 1]
        inside = (depth > 0) & (u >= 0.5) & (u <= cam.width - 0.5) & (v >= 0.5) & \
            (v <= cam.height - 0.5)
        if masks[k] is not None:
            inside[inside] = ~masks[k][v[inside].astype(np.int64), u[inside].astype(np.int64)]
        if not inside.any():
            continue
        col = np.full((len(P), 3), np.nan, np.float32)
        at = [v[inside] - 0.5, u[inside] - 0.5]  # pixel centres at i + 0.5: bilinear
        for band in range(3):
            col[inside, band] = ndimage.map_coordinates(img[..., band], at, order=1,
                                                        mode="nearest", output=np.float32)
        views.append(col)
    if not views:
        return out.reshape(4, *X.shape), 0
    stack = np.stack(views)
    have = np.isfinite(stack[..., 0]).any(axis=0)
    rgb = np.zeros((len(P), 3), np.float32)
    if have.any():
        rgb[have] = np.nanmedian(stack[:, have], axis=0)
    idx = np.flatnonzero(ok)
    out[:3, idx] = np.clip(np.round(rgb.T), 0, 255).astype(np.uint8)
    out[3, idx[have]] = 255
    return out.reshape(4, *X.shape), int(have.sum())
