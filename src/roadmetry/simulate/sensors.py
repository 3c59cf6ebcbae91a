# SPDX-License-Identifier: BSD-3-Clause
"""Sensor models sampling a simulated road and what stands on it.

* ``mobile_mapping``: a mobile-mapping profiler's cloud, dense (about 1 cm spacing) and
  precise (about 3 mm height noise): the ground on a jittered grid, less what lies
  under obstacles, plus points on the obstacles' sides and tops.
* ``drone_cloud``: a photogrammetric cloud from nadir imagery: the top-most surface on
  a grid (vehicles as blobs, their tops noisier), 5-10 mm vertical noise, RGB (white
  markings, an optional yellow centre line), holes under and around vehicles where
  the reconstruction fails.

Intensity, colour and LAS class come from the material hit (:data:`INTENSITY`,
:data:`RGB`, :data:`CLASSES`): markings bright, asphalt dark, curbs bright enough to be
taken for markings; classes 11 (road surface), 2 (ground: curb, sidewalk, verge),
5 (vegetation), 6 (walls, buildings), and 64-67 (vehicle, pedestrian, pole, debris).
"""

from __future__ import annotations

import laspy
import numpy as np
from scipy.spatial import cKDTree

from roadmetry.io.base import PointChunk
from roadmetry.simulate.objects import KINDS, footprint_mask, sample_surfaces, top_height
from roadmetry.simulate.surface import (  # noqa
    ASPHALT,
    CURB,
    DASH_M,
    MARKING,
    MARKING_M,
    PATCH,
    SIDEWALK,
    VERGE,
    marking_mask,
)

_V, _P, _POLE, _W, _VEG, _DEB = (KINDS[k] for k in ("vehicle", "pedestrian", "pole", "wall",
                                                    "vegetation", "debris"))
#: Intensity (mean, sd) by material, on the 16-bit scale of a mobile-mapping system;
#: a car-roof LiDAR reports 1/500 of it (0-255 calibrated reflectivity).
INTENSITY = {ASPHALT: (9000, 1500), MARKING: (42000, 3000), PATCH: (7000, 1200),
             CURB: (30000, 4000), SIDEWALK: (18000, 2500), VERGE: (11000, 3000),
             _V: (20000, 12000), _P: (15000, 4000), _POLE: (27000, 5000), _W: (20000, 4000),
             _VEG: (12000, 4000), _DEB: (30000, 5000)}
#: Colour (r, g, b, 0-255) by material for photogrammetric clouds.
RGB = {ASPHALT: (72, 72, 75), MARKING: (236, 236, 230), PATCH: (48, 48, 52),
       CURB: (172, 170, 165), SIDEWALK: (150, 140, 132), VERGE: (72, 112, 52),
       _V: (120, 120, 120), _P: (90, 70, 60), _POLE: (125, 125, 128), _W: (182, 160, 140),
       _VEG: (52, 100, 42), _DEB: (200, 120, 60)}
YELLOW = (230, 190, 40)
#: LAS classification by material.
CLASSES = {ASPHALT: 11, MARKING: 11, PATCH: 11, CURB: 2, SIDEWALK: 2, VERGE: 2, _V: 64,
           _P: 65, _POLE: 66, _W: 6, _VEG: 5, _DEB: 67}


def _lookup(table, codes, rng, *, scale=1.0):
    out = np.empty(codes.shape)
    for code in np.unique(codes):
        m = codes == code
        mean, sd = table[int(code)]
        out[m] = rng.normal(mean, sd, m.sum()) * scale
    return out


def intensity_of(codes, rng, *, scale=1.0) -> np.ndarray:
    """Intensity drawn per point from :data:`INTENSITY` (``scale`` 1/500: 8-bit LiDAR)."""
    top = 65535 * scale
    return _lookup(INTENSITY, codes, rng, scale=scale).clip(0, top).astype(np.uint16)


def classes_of(codes) -> np.ndarray:
    out = np.empty(codes.shape, dtype=np.uint8)
    for code in np.unique(codes):
        out[codes == code] = CLASSES[int(code)]
    return out


def cover_m(surface, margin_m: float | None, *, beyond_m: float) -> tuple[float, float]:
    """Offsets a sensor covers: the lanes plus ``margin_m``; None: the carriageway, the
    roadside (curb and sidewalk) and ``beyond_m`` more."""
    if margin_m is not None:
        return surface.lane_edges_m[0] - margin_m, surface.lane_edges_m[-1] + margin_m
    lo, hi = surface.carriageway_m if surface.roadside else (surface.lane_edges_m[0],
                                                             surface.lane_edges_m[-1])
    side = (0.15 + surface.sidewalk_m if surface.curb_mm > 0 else 0.0) + beyond_m
    return lo - side, hi + side


def _ground_grid(surface, length_m, spacing_m, cover, rng):
    t0, t1 = cover
    ns = int(length_m / spacing_m)
    nt = int((t1 - t0) / spacing_m)
    s = (np.arange(ns)[:, None] + rng.random((ns, nt))) * spacing_m
    t = t0 + (np.arange(nt)[None, :] + rng.random((ns, nt))) * spacing_m
    return s.ravel(), t.ravel()


def mobile_mapping(surface, alignment, *, length_m: float, spacing_m: float = 0.01,
                   noise_mm: float = 3.0, margin_m: float | None = None,
                   speed_kmh: float = 36.0, pass_id: int = 1, seed: int = 0,
                   world=None) -> PointChunk:
    """Points on a jittered grid of ``spacing_m`` over the road (lanes plus ``margin_m``;
    None: 0.5 m, or with a roadside the carriageway, curb, sidewalk and 1 m of verge),
    in acquisition order (station rising), with intensity, GPS time, pass id and class;
    with ``world`` (:func:`roadmetry.simulate.objects.place`) the obstacles too."""
    rng = np.random.default_rng(seed)
    if margin_m is None and not surface.roadside:
        margin_m = 0.5
    s, t = _ground_grid(surface, length_m, spacing_m, cover_m(surface, margin_m, beyond_m=1.0),
                        rng)
    x, y = alignment.to_world(s, t)
    z = surface.height(s, t) + rng.normal(0.0, noise_mm / 1000.0, s.shape)
    codes = surface.material(s, t)
    if world is not None and len(world):
        keep = ~footprint_mask(world, x, y, pass_id=pass_id)
        s, x, y, z, codes = s[keep], x[keep], y[keep], z[keep], codes[keep]
        ox, oy, oz, rows = sample_surfaces(world, spacing_m, rng, pass_id=pass_id)
        near = station_of(alignment, ox, oy, length_m)
        inside = (near >= 0) & (near <= length_m)
        noise = rng.normal(0.0, noise_mm / 1000.0, inside.sum())
        s = np.concatenate([s, near[inside]])
        x, y = np.concatenate([x, ox[inside]]), np.concatenate([y, oy[inside]])
        z = np.concatenate([z, oz[inside] + noise])
        codes = np.concatenate([codes, world[rows[inside], 1].astype(np.uint8)])
        order = np.argsort(s, kind="stable")
        s, x, y, z, codes = s[order], x[order], y[order], z[order], codes[order]
    attrs = {"intensity": intensity_of(codes, rng), "gps_time": s / (speed_kmh / 3.6),
             "point_source_id": np.full(s.shape, pass_id, dtype=np.uint16),
             "classification": classes_of(codes)}
    return PointChunk(x, y, z, attrs)


def station_of(alignment, x, y, length_m, *, beyond_m: float = 5.0):
    """Station of world points (nearest alignment point, 0.25 m resolution, the line
    carried ``beyond_m`` past both ends)."""
    st = np.arange(-beyond_m, length_m + beyond_m, 0.25)
    px, py = alignment.to_world(st, np.zeros_like(st))
    _, i = cKDTree(np.column_stack([px, py])).query(np.column_stack([x, y]))
    return st[i]


def drone_cloud(surface, alignment, *, length_m: float, spacing_m: float = 0.03,
                noise_mm: float = 7.0, margin_m: float | None = None, world=None,
                hole_margin_m: float = 0.4, hole_fraction: float = 0.8,
                yellow_centre: bool = False, seed: int = 0) -> PointChunk:
    """A photogrammetry-like cloud: the top-most surface on a jittered grid (see the
    module docstring), with RGB, class and intensity (the image's grey level). Covers
    the lanes plus ``margin_m``; None: the carriageway, roadside and 5 m beyond."""
    rng = np.random.default_rng(seed)
    s, t = _ground_grid(surface, length_m, spacing_m, cover_m(surface, margin_m, beyond_m=5.0),
                        rng)
    x, y = alignment.to_world(s, t)
    z = surface.height(s, t)
    codes = surface.material(s, t)
    sd = np.full(s.shape, noise_mm / 1000.0)
    if world is not None and len(world):
        top, row = top_height(world, x, y, pass_id=1)
        on = row >= 0
        z = np.where(on, top, z)
        codes = np.where(on, world[np.maximum(row, 0), 1].astype(np.uint8), codes)
        sd = np.where(on, 3 * sd, sd)  # matching on car bodies is poor: blobs
        vehicles = [KINDS["vehicle"]]
        ring = footprint_mask(world, x, y, margin_m=hole_margin_m, kinds=vehicles, pass_id=1)
        drop = ring & ~on & (rng.random(s.shape) < hole_fraction)
        keep = ~drop
        s, t, x, y, z = s[keep], t[keep], x[keep], y[keep], z[keep]
        codes, sd = codes[keep], sd[keep]
    z = z + rng.normal(0.0, 1.0, s.shape) * sd
    rgb = np.empty((len(s), 3))
    for code in np.unique(codes):
        m = codes == code
        base = np.asarray(RGB[int(code)], dtype=float)
        rgb[m] = base + rng.normal(0, 8, (m.sum(), 3))  # texture
    if world is not None and len(world):  # each vehicle its own colour
        veh = codes == KINDS["vehicle"]
        if veh.any():
            _, row = top_height(world, x[veh], y[veh], pass_id=1)
            colours = np.random.default_rng([seed, 3]).integers(20, 235, (len(world), 3))
            rgb[veh] = colours[np.maximum(row, 0)] + rng.normal(0, 6, (veh.sum(), 3))
    if yellow_centre and len(surface.lane_edges_m) > 2:
        inner = np.zeros(len(s), dtype=bool)
        for edge in surface.lane_edges_m[1:-1]:
            inner |= np.abs(t - edge) <= MARKING_M / 2
        rgb[inner & (codes == MARKING)] = YELLOW
    rgb16 = (rgb.clip(0, 255) * 257).astype(np.uint16)
    grey = rgb.mean(axis=1).clip(0, 255) * 257
    attrs = {"intensity": grey.astype(np.uint16), "red": rgb16[:, 0], "green": rgb16[:, 1],
             "blue": rgb16[:, 2], "gps_time": s / 5.0,
             "point_source_id": np.ones(len(s), dtype=np.uint16),
             "classification": classes_of(codes)}
    return PointChunk(x, y, z, attrs)


def write_laz(points: PointChunk, path, *, crs=None, offsets=(0.0, 0.0, 0.0)) -> None:
    """Write simulated points as LAS 1.4 point format 6 (7 with RGB; LAZ by the extension),
    1 mm scale."""
    rgb = "red" in points.attrs
    header = laspy.LasHeader(point_format=7 if rgb else 6, version="1.4")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.asarray(offsets, dtype=float)
    if crs is not None:
        header.add_crs(crs)
    las = laspy.LasData(header)
    las.x, las.y, las.z = points.x, points.y, points.z
    for name in ("intensity", "gps_time", "point_source_id", "classification", "red",
                 "green", "blue"):
        if name in points.attrs:
            las[name] = points.attrs[name]
    if "ring" in points.attrs:
        las.add_extra_dim(laspy.ExtraBytesParams("ring", np.uint16))
        las.ring = points.attrs["ring"]
    las.write(str(path))
