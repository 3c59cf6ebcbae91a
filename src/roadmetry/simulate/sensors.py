# SPDX-License-Identifier: BSD-3-Clause
"""Sensor models sampling a simulated road.

``mobile_mapping``: a mobile-mapping profiler's cloud, dense (about 1 cm spacing) and
precise (about 3 mm height noise), with intensity by material: lane markings 0.15 m
wide at the lane edges (the middle ones dashed, 3 m in 9 m) bright, asphalt dark.
"""

from __future__ import annotations

import numpy as np

from roadmetry.io.base import PointChunk

#: Marking width (m) and the dash pattern of inner markings (m painted, m period).
MARKING_M = 0.15
DASH_M = (3.0, 9.0)


def marking_mask(s, t, lane_edges_m) -> np.ndarray:
    """True on the painted markings: solid at the outer edges, dashed between lanes."""
    s = np.asarray(s)
    t = np.asarray(t)
    on = np.zeros(np.broadcast(s, t).shape, dtype=bool)
    for i, edge in enumerate(lane_edges_m):
        near = np.abs(t - edge) <= MARKING_M / 2
        if 0 < i < len(lane_edges_m) - 1:
            near &= np.mod(s, DASH_M[1]) < DASH_M[0]
        on |= near
    return on


def mobile_mapping(surface, alignment, *, length_m: float, spacing_m: float = 0.01,
                   noise_mm: float = 3.0, margin_m: float = 0.5, speed_kmh: float = 36.0,
                   pass_id: int = 1, seed: int = 0) -> PointChunk:
    """Points on a jittered grid of ``spacing_m`` over the road (lanes plus a margin),
    in acquisition order (station rising), with intensity, GPS time and pass id."""
    rng = np.random.default_rng(seed)
    t0, t1 = surface.lane_edges_m[0] - margin_m, surface.lane_edges_m[-1] + margin_m
    ns = int(length_m / spacing_m)
    nt = int((t1 - t0) / spacing_m)
    s = (np.arange(ns)[:, None] + rng.random((ns, nt))) * spacing_m
    t = t0 + (np.arange(nt)[None, :] + rng.random((ns, nt))) * spacing_m
    s, t = s.ravel(), t.ravel()
    z = surface.height(s, t) + rng.normal(0.0, noise_mm / 1000.0, s.shape)
    x, y = alignment.to_world(s, t)
    painted = marking_mask(s, t, surface.lane_edges_m)
    intensity = np.where(painted, rng.normal(42000, 3000, s.shape),
                         rng.normal(9000, 1500, s.shape)).clip(0, 65535).astype(np.uint16)
    attrs = {"intensity": intensity, "gps_time": s / (speed_kmh / 3.6),
             "point_source_id": np.full(s.shape, pass_id, dtype=np.uint16),
             "classification": np.full(s.shape, 11, dtype=np.uint8)}  # 11: road surface
    return PointChunk(x, y, z, attrs)


def write_laz(points: PointChunk, path, *, crs=None, offsets=(0.0, 0.0, 0.0)) -> None:
    """Write simulated points as LAS 1.4 point format 6 (LAZ by the extension), 1 mm scale."""
    import laspy

    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.asarray(offsets, dtype=float)
    if crs is not None:
        header.add_crs(crs)
    las = laspy.LasData(header)
    las.x, las.y, las.z = points.x, points.y, points.z
    for name in ("intensity", "gps_time", "point_source_id", "classification"):
        if name in points.attrs:
            las[name] = points.attrs[name]
    if "ring" in points.attrs:
        las.add_extra_dim(laspy.ExtraBytesParams("ring", np.uint16))
        las.ring = points.attrs["ring"]
    las.write(str(path))
