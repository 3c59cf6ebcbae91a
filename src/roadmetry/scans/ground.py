# SPDX-License-Identifier: BSD-3-Clause
"""Ground filtering of LiDAR scans and maps.

* :func:`ray_ground` works on one scan in its sensor's frame, ray by ray, in the manner of
  Autoware's ray ground filter: the points of each azimuth sector walked outwards from under
  the sensor; a point is ground when the step from the last ground point is no steeper than
  ``local_slope_deg`` (or no higher than a few centimetres) and the line from the ground under
  the sensor to it no steeper than ``general_slope_deg``; where an object rises more than
  ``step_m``, the points within ``foot_m`` before it are its foot, not ground.
* :func:`csf_ground` runs the cloth simulation filter (``cloth-simulation-filter``) on mapped
  points.
* :func:`above_road` then finds what the filter left standing on the road (the car-roof
  study's Fig. 7(d)): points more than ``object_height_m`` above the local road surface, a
  low percentile of the heights in road-frame cells, median-smoothed.
"""

from __future__ import annotations

import contextlib
import os
import sys
import warnings

import numba
import numpy as np

from roadmetry.errors import require


def ground_plane(xyz: np.ndarray):
    """The ground under a scan's sensor as ``(height, slope_x, slope_y)``: the lowest band of
    heights 3-15 m away fitted by a plane z = -height + slope_x x + slope_y y (sensor frame);
    NaNs when the scan sees no ground."""
    rho = np.hypot(xyz[:, 0], xyz[:, 1])
    near = (rho > 3.0) & (rho < 15.0)
    if near.sum() < 50:
        return float("nan"), float("nan"), float("nan")
    z = xyz[near, 2]
    low = z <= np.percentile(z, 10) + 0.15
    a = np.column_stack([np.ones(low.sum()), xyz[near][low, 0], xyz[near][low, 1]])
    coef = np.linalg.lstsq(a, z[low], rcond=None)[0]
    return float(-coef[0]), float(coef[1]), float(coef[2])


def sensor_height(xyz: np.ndarray) -> float:
    """The sensor's height above the ground under it (:func:`ground_plane`)."""
    return ground_plane(xyz)[0]


@numba.njit(cache=True)
def _walk(order, sector, rho, z, h, tan_local, tan_general, step_m, foot_m, out):
    n = order.shape[0]
    i = 0
    while i < n:
        j = i
        sec = sector[order[i]]
        while j < n and sector[order[j]] == sec:
            j += 1
        last_r = 0.0
        last_z = -h
        for k in range(i, j):
            p = order[k]
            dr = rho[p] - last_r
            dz = z[p] - last_z
            local_ok = abs(dz) <= max(tan_local * dr, 0.5 * step_m)
            general_ok = z[p] + h <= tan_general * rho[p] + 0.5 * step_m and \
                z[p] + h >= -tan_general * rho[p] - step_m
            if local_ok and general_ok:
                out[p] = True
                last_r = rho[p]
                last_z = z[p]
            elif dz > step_m:
                # an object rises here: the ground points at its foot (within foot_m before
                # it, lower by less than a step) belong to it
                for b in range(k - 1, i - 1, -1):
                    q = order[b]
                    if rho[p] - rho[q] > foot_m:
                        break
                    out[q] = False
        i = j


def ray_ground(xyz: np.ndarray, *, height_m: float, sector_deg: float = 0.4,
               local_slope_deg: float = 8.0, general_slope_deg: float = 5.0,
               step_m: float = 0.08, foot_m: float = 0.2) -> np.ndarray:
    """Ground mask of one scan (sensor frame, z up, the sensor ``height_m`` above the
    ground under it)."""
    rho = np.hypot(xyz[:, 0], xyz[:, 1])
    az = np.arctan2(xyz[:, 1], xyz[:, 0])
    sector = np.floor((az + np.pi) / np.deg2rad(sector_deg)).astype(np.int64)
    order = np.lexsort((rho, sector))
    out = np.zeros(len(xyz), dtype=np.bool_)
    _walk(order, sector, rho, xyz[:, 2].astype(np.float64), float(height_m),
          np.tan(np.deg2rad(local_slope_deg)), np.tan(np.deg2rad(general_slope_deg)),
          float(step_m), float(foot_m), out)
    return out


@contextlib.contextmanager
def _quiet_stdout():
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "wb") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)


def csf_ground(xyz: np.ndarray, *, cloth_resolution_m: float = 0.5,
               class_threshold_m: float = 0.2, rigidness: int = 3) -> np.ndarray:
    """Ground mask of mapped points (world frame, z up) by the cloth simulation filter."""
    csf_mod = require("CSF", "scans")
    if len(xyz) == 0:
        return np.zeros(0, dtype=bool)
    csf = csf_mod.CSF()
    csf.params.bSloopSmooth = False
    csf.params.cloth_resolution = float(cloth_resolution_m)
    csf.params.rigidness = int(rigidness)
    csf.params.class_threshold = float(class_threshold_m)
    origin = xyz.min(axis=0)
    csf.setPointCloud(np.ascontiguousarray(xyz - origin))
    ground, other = csf_mod.VecInt(), csf_mod.VecInt()
    with _quiet_stdout():  # the filter reports its steps on the C++ standard output
        csf.do_filtering(ground, other, False)
    mask = np.zeros(len(xyz), dtype=bool)
    mask[np.asarray(ground, dtype=np.int64)] = True
    return mask


def above_road(s: np.ndarray, t: np.ndarray, z: np.ndarray, *, cell_m: float = 0.5,
               object_height_m: float = 0.1, percentile: float = 50.0) -> np.ndarray:
    """True for points standing more than ``object_height_m`` above the local road surface:
    per road-frame cell (``cell_m`` square) the ``percentile`` of the heights, then the
    median of each cell's 3 x 3 neighbourhood (empty cells ignored)."""
    ok = np.isfinite(s) & np.isfinite(t)
    out = np.zeros(len(z), dtype=bool)
    if not ok.any():
        return out
    i = np.floor((s[ok] - s[ok].min()) / cell_m).astype(np.int64)
    j = np.floor((t[ok] - t[ok].min()) / cell_m).astype(np.int64)
    ni, nj = i.max() + 1, j.max() + 1
    key = i * nj + j
    order = np.lexsort((z[ok], key))
    ks = key[order]
    starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    counts = np.diff(np.r_[starts, len(ks)])
    pick = starts + np.floor((counts - 1) * percentile / 100.0).astype(np.int64)
    low = np.full(ni * nj, np.nan)
    low[ks[starts]] = z[ok][order][pick]
    grid = low.reshape(ni, nj)
    padded = np.pad(grid, 1, constant_values=np.nan)
    stack = np.stack([padded[1 + a:1 + a + ni, 1 + b:1 + b + nj] for a in (-1, 0, 1)
                      for b in (-1, 0, 1)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN neighbourhoods
        surface = np.nanmedian(stack, axis=0)
    surface = np.where(np.isfinite(surface), surface, grid)
    out[ok] = z[ok] - surface[i, j] > object_height_m
    return out
