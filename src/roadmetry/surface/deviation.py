# SPDX-License-Identifier: BSD-3-Clause
"""The reference surface over the lanes and the deviation from it.

Deviation = height - reference, with what stands on the road taken out first: objects
taller than :data:`TALL_OBJECT_M` and narrower than :data:`TALL_OBJECT_SIZE_M` by a
top-hat before the first fit (a bus across most of its lane would pull the fit up), then
cells standing more than ``object_height_m`` above the reference, each with 0.2 m around
it. The reference is the road-following one (:func:`roadmetry.surface.reference.road_reference`),
or per window a RANSAC plane or a 2.5D quadric (the SfM study's references); the road
reference is fitted again without the depressions the first fit sank into.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from roadmetry.config import ReferenceConfig
from roadmetry.surface.deformation import grow
from roadmetry.surface.reference import (
    quadric_fit,
    quadric_height,
    ransac_plane,
    road_reference,
    sunken_cells,
    tall_cells,
)

#: Objects this tall (m) and narrower than this square (m) are found by a top-hat before
#: the reference is fitted (:func:`roadmetry.surface.reference.tall_cells`): vehicles stand 1 m
#: and more, the noise of a sparse VLP-16 cell a few cm.
TALL_OBJECT_M = 0.3
TALL_OBJECT_SIZE_M = 4.0
#: What is taken out around an object's cells (m).
OBJECT_MARGIN_M = 0.2


@dataclass
class Deviation:
    """One grid's reference, deviation (NaN on objects), object mask and heights without
    the objects, each (n_s, n_t)."""

    reference_m: np.ndarray
    deviation_m: np.ndarray
    objects: np.ndarray
    z_clean_m: np.ndarray


def object_mask(dev, height_m: float, grow_cells: int) -> np.ndarray:
    """Cells standing more than ``height_m`` above the reference, grown by ``grow_cells``."""
    m = np.nan_to_num(dev, nan=0.0) > height_m
    return grow(m, grow_cells) if m.any() else m


def reference_surface(z, s, t, edges, rc: ReferenceConfig, *, switch_m: float, exclude=None,
                      fits=None) -> np.ndarray:
    """The reference surface ``rc.method`` over the lanes of grid ``z`` (stations ``s``,
    lane edges ``edges`` per station); ``switch_m``: the road reference's switch height;
    ``exclude``: cells the road reference leaves out (depressions found in a first fit);
    ``fits``: the road reference's fits kept between calls on the same grid."""
    if rc.method == "road":
        return road_reference(z, s, t, edges, window_m=rc.window_m, switch_m=switch_m,
                              exclude=exclude, fits=fits, across=rc.across)
    ref = np.full(z.shape, np.nan)
    lo, hi = edges[:, :1], edges[:, -1:]
    on_road = (t[None, :] >= lo) & (t[None, :] <= hi)
    step = max(1, int(round(rc.window_m / (s[1] - s[0]))))
    for i0 in range(0, len(s), step):
        rows = slice(i0, i0 + step)
        ss, tt = np.meshgrid(s[rows], t, indexing="ij")
        ok = on_road[rows] & np.isfinite(z[rows])
        if ok.sum() < 6:
            continue
        if rc.method == "plane":
            plane, _ = ransac_plane(ss[ok], tt[ok], z[rows][ok],
                                    distance_m=rc.ransac_distance_m, seed=i0)
            ref[rows] = plane[0] + plane[1] * ss + plane[2] * tt
        else:
            fit, _ = quadric_fit(ss[ok], tt[ok], z[rows][ok])
            ref[rows] = quadric_height(fit, ss, tt)
    return np.where(on_road, ref, np.nan)


def deviation(z, s, t, edges, rc: ReferenceConfig, *, threshold_mm: float,
              rut_window_m: float, object_height_m: float) -> Deviation:
    """Reference, deviation, object mask and heights without objects of grid ``z``
    (``threshold_mm``: the deformation threshold; the road reference switches at 1.5 times
    it and takes out depressions of ``rc.exclude_mm`` whose core is that deep)."""
    dt = float(t[1] - t[0])
    grow_cells = int(round(OBJECT_MARGIN_M / dt))
    switch_m = 1.5 * threshold_mm / 1000.0
    on_road = (t[None, :] >= edges[:, :1]) & (t[None, :] <= edges[:, -1:])
    tall = tall_cells(np.where(on_road, z, np.nan), s, t, height_m=TALL_OBJECT_M,
                      size_m=TALL_OBJECT_SIZE_M)
    tall = grow(tall, grow_cells) if tall.any() else tall
    ref = reference_surface(np.where(tall, np.nan, z), s, t, edges, rc, switch_m=switch_m)
    objects = object_mask(z - ref, object_height_m, grow_cells) | tall
    z_clean = np.where(objects, np.nan, z)
    fits: dict = {}  # the fits on z_clean, for the calls below
    if objects.any():  # refit without the objects
        ref = reference_surface(z_clean, s, t, edges, rc, switch_m=switch_m, fits=fits)
    if rc.method == "road" and rc.exclude_mm > 0 and len(s) > 1:
        # refit without the depressions the first fit sank into (a large settlement)
        for _ in range(2):
            sunk = sunken_cells(z_clean - ref, s, t, depth_m=rc.exclude_mm / 1000.0,
                                core_m=threshold_mm / 1000.0, rut_window_m=rut_window_m)
            if not sunk.any():
                break
            again = reference_surface(z_clean, s, t, edges, rc, switch_m=switch_m,
                                      exclude=sunk, fits=fits)
            ref = np.where(np.isfinite(again), again, ref)
    return Deviation(ref, np.where(objects, np.nan, z_clean - ref), objects, z_clean)


def reference_at(reference_m, stations_m, t_m):
    """A function of road-frame points (s, t) giving the reference height there, bilinear
    between the grid's cell centres; NaN off the lanes."""
    f = RegularGridInterpolator((stations_m, t_m), reference_m, bounds_error=False,
                                fill_value=np.nan)
    return lambda s, t: f(np.column_stack([s, t]))
