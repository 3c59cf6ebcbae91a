# SPDX-License-Identifier: BSD-3-Clause
"""Pavement images from points: a cloud's intensity (or grey level) on a pixel grid of
the road frame, for the crack detectors.

Each pixel takes the mean value of the points around it, each point shared among the
four pixels nearest it by its distance to their centres (bilinear); a pixel no point
reaches takes the nearest pixel's value within ``fill_px`` (a cloud sampled at about the pixel
size leaves such holes between its scan lines), else it is NaN (no data).
:meth:`PointImage.grey` scales the values to 0-1 by a factor alone (their 99.9th
percentile), as the detectors take grey images.

>>> import numpy as np
>>> s = np.array([0.001, 0.003, 0.003]); t = np.array([0.001, 0.001, 0.003])
>>> img = point_image(s, t, np.array([1.0, 2.0, 4.0]), s0_m=0.0, t0_m=0.0, gsd_m=0.002,
...                   shape=(2, 2), fill_px=0)
>>> img.values.tolist()                    # points on the pixels' centres: their values
[[1.0, 2.0], [nan, 4.0]]
>>> point_image(np.array([0.002]), np.array([0.001]), np.array([5.0]), s0_m=0.0,
...             t0_m=0.0, gsd_m=0.002, shape=(1, 2), fill_px=0).values.tolist()
[[5.0, 5.0]]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage


@dataclass
class PointImage:
    """Mean values per pixel (rows along offset t rising, columns along station s; NaN:
    no point), the points per pixel (those with a quarter of their weight or more there;
    at least 1 where a value is), and the grid: the s and t of pixel (0, 0)'s corner,
    the pixel size (m)."""

    values: np.ndarray
    counts: np.ndarray
    s0_m: float
    t0_m: float
    gsd_m: float

    def grey(self) -> np.ndarray:
        """The values over their 99.9th percentile, clipped to 0-1 (NaN kept): a scale
        alone, no offset, so that a crack keeps its contrast relative to the pavement
        around it (what the detectors look at)."""
        v = self.values
        ok = np.isfinite(v)
        if not ok.any():
            return v.astype(np.float32)
        top = float(np.percentile(v[ok], 99.9))
        return np.clip(v / (top if top > 0 else 1.0), 0, 1).astype(np.float32)


def point_image(s, t, values, *, s0_m: float, t0_m: float, gsd_m: float, shape,
                fill_px: int = 1) -> PointImage:
    """The image of points at stations ``s`` and offsets ``t`` (m) with ``values`` on the
    ``shape`` (rows along t, columns along s) pixel grid of ``gsd_m`` from (``s0_m``,
    ``t0_m``); holes filled from the nearest pixel within ``fill_px``."""
    rows, cols = int(shape[0]), int(shape[1])
    # each point shared among the four pixels around it, by its distances to their
    # centres (bilinear): a cloud quantised near the pixel size leaves no pattern of
    # doubled and empty pixels, as points falling on pixel edges would
    x = (np.asarray(s, dtype=np.float64) - s0_m) / gsd_m - 0.5
    y = (np.asarray(t, dtype=np.float64) - t0_m) / gsd_m - 0.5
    v = np.asarray(values, dtype=np.float64)
    ok = np.isfinite(v) & (x > -1) & (x < cols) & (y > -1) & (y < rows)
    x, y, v = x[ok], y[ok], v[ok]
    j0, i0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = x - j0, y - i0
    weight = np.zeros(rows * cols)
    sums = np.zeros(rows * cols)
    counts = np.zeros(rows * cols, np.int64)
    for di, dj, w in ((0, 0, (1 - fy) * (1 - fx)), (0, 1, (1 - fy) * fx),
                      (1, 0, fy * (1 - fx)), (1, 1, fy * fx)):
        i, j = i0 + di, j0 + dj
        inside = (i >= 0) & (i < rows) & (j >= 0) & (j < cols)
        flat = i[inside] * cols + j[inside]
        weight += np.bincount(flat, weights=w[inside], minlength=rows * cols)
        sums += np.bincount(flat, weights=(w * v)[inside], minlength=rows * cols)
        counts += np.bincount(flat, weights=(w > 0.25)[inside], minlength=rows * cols
                              ).astype(np.int64)
    weight, sums, counts = (a.reshape(rows, cols) for a in (weight, sums, counts))
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(weight > 1e-6, sums / weight, np.nan)
    counts = np.where(np.isfinite(mean), np.maximum(counts, 1), 0)
    if fill_px > 0 and (counts == 0).any() and (counts > 0).any():
        dist, (ni, nj) = ndimage.distance_transform_edt(counts == 0, return_indices=True)
        near = (counts == 0) & (dist <= fill_px)
        mean[near] = mean[ni[near], nj[near]]
    return PointImage(mean, counts, float(s0_m), float(t0_m), float(gsd_m))
