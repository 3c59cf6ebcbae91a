# SPDX-License-Identifier: BSD-3-Clause
"""Flight planning for a drone survey of a road, and the check of a flown one.

The ground sampling distance of a nadir image (the SfM study's eq. 1) is

    GSD = D * p / f

with D the distance to the pavement, p the pixel size (sensor width / image width) and f
the focal length; eq. 2 turns it round, D = GSD * f / p. An image then covers
``image_px * GSD`` on the ground each way. Along the flight line consecutive images
overlap by ``overlap`` (the drone study flies 75 %), so they are taken every
``(1 - overlap) * footprint_along`` metres, i.e. every ``spacing / speed`` seconds;
strips side by side overlap by ``sidelap`` and the road of width B needs
``1 + ceil((B - footprint_across) / ((1 - sidelap) * footprint_across))`` of them
(at least one). The time per km counts every strip flown once.

Which image side lies along the road is a choice (``long_side``): ``across`` (the
default) points the long side across the road, so that one strip covers the widest road.

The check (:func:`check_survey`) measures what a finished survey achieved from its
camera poses: each image's GSD at its distance to the pavement, the forward overlap of
consecutive images in a strip and the side overlap of neighbouring strips, both as shares
of the footprint area (shapely polygons of the four image corners on the pavement plane).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import shapely

from roadmetry.errors import ConfigError


@dataclass(frozen=True)
class FlightPlan:
    height_m: float
    gsd_mm: float
    footprint_across_m: float
    footprint_along_m: float
    spacing_m: float  # between exposures along a strip
    interval_s: float  # between exposures at the speed
    strip_spacing_m: float
    strips: int
    images_per_km: int
    minutes_per_km: float
    speed_m_s: float

    def as_dict(self) -> dict:
        return asdict(self)


def pixel_size_mm(sensor_mm: float, image_px: int) -> float:
    """Pixel pitch (mm) of a sensor ``sensor_mm`` wide over ``image_px`` pixels."""
    if sensor_mm <= 0 or image_px <= 0:
        raise ConfigError("sensor size and image size must be > 0")
    return sensor_mm / image_px


def gsd_mm(distance_m: float, focal_mm: float, pixel_mm: float) -> float:
    """Eq. 1: GSD (mm per pixel) at ``distance_m`` from the pavement."""
    if focal_mm <= 0:
        raise ConfigError(f"focal length {focal_mm} mm: must be > 0")
    return distance_m * 1000.0 * pixel_mm / focal_mm


def distance_for_gsd_m(gsd: float, focal_mm: float, pixel_mm: float) -> float:
    """Eq. 2: the distance (m) from the pavement that gives ``gsd`` mm per pixel."""
    if gsd <= 0 or focal_mm <= 0 or pixel_mm <= 0:
        raise ConfigError("GSD, focal length and pixel size must be > 0")
    return gsd * focal_mm / pixel_mm / 1000.0


def plan_flight(*, sensor_mm: tuple[float, float], image_px: tuple[int, int],
                focal_mm: float, gsd: float | None = None, height_m: float | None = None,
                overlap: float = 0.75, sidelap: float = 0.60, road_width_m: float = 7.0,
                speed_m_s: float = 2.0, long_side: str = "across") -> FlightPlan:
    """The flight for a camera (sensor width x height in mm, image width x height in
    pixels, focal length in mm) at a GSD (mm/px) or a height (m); overlaps as shares."""
    if (gsd is None) == (height_m is None):
        raise ConfigError("give either the GSD (--gsd-mm) or the height (--height-m)")
    if not (0 <= overlap < 1 and 0 <= sidelap < 1):
        raise ConfigError(f"overlap {overlap:g} / sidelap {sidelap:g}: give shares in [0, 1) "
                          "(75 % is 0.75 in the API, 75 on the command line)")
    if speed_m_s <= 0 or road_width_m <= 0:
        raise ConfigError("speed and road width must be > 0")
    if long_side not in ("across", "along"):
        raise ConfigError(f"long side {long_side!r}: use across or along")
    px_w, px_h = pixel_size_mm(sensor_mm[0], image_px[0]), pixel_size_mm(sensor_mm[1],
                                                                          image_px[1])
    if not math.isclose(px_w, px_h, rel_tol=0.02):
        raise ConfigError(f"sensor {sensor_mm[0]:g} x {sensor_mm[1]:g} mm over {image_px[0]} x "
                          f"{image_px[1]} px gives non-square pixels ({px_w * 1000:.3f} x "
                          f"{px_h * 1000:.3f} um): check the sizes")
    pixel = px_w
    if gsd is None:
        gsd = gsd_mm(height_m, focal_mm, pixel)
    else:
        height_m = distance_for_gsd_m(gsd, focal_mm, pixel)
    w_m, h_m = image_px[0] * gsd / 1000.0, image_px[1] * gsd / 1000.0
    big, small = max(w_m, h_m), min(w_m, h_m)
    across, along = (big, small) if long_side == "across" else (small, big)
    spacing = (1 - overlap) * along
    strip_spacing = (1 - sidelap) * across
    strips = 1 if road_width_m <= across else \
        1 + math.ceil((road_width_m - across) / strip_spacing - 1e-9)
    per_strip = math.ceil(1000.0 / spacing - 1e-9) + 1
    return FlightPlan(height_m, gsd, across, along, spacing, spacing / speed_m_s,
                      strip_spacing, strips, per_strip * strips,
                      strips * 1000.0 / speed_m_s / 60.0, speed_m_s)


def footprint(camera, ground_z_m: float):
    """The polygon (shapely, x y) where ``camera``'s image corners meet the level plane
    z = ``ground_z_m``."""
    w, h = camera.width, camera.height
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=float)
    xyz = camera.ground_points(corners, ground_z_m)
    return shapely.Polygon(xyz[:, :2])


def check_survey(cameras, ground_z_m: float, *, strips=None) -> dict:
    """What a flown survey achieved: GSD per image (median, min, max in mm), the forward
    overlap of consecutive images of a strip and the side overlap of neighbouring strips
    (medians, shares). ``strips``: the strip of each camera (default: all in one)."""
    if len(cameras) < 2:
        raise ConfigError("a survey check needs at least two images")
    gsd = np.array([c.gsd_mm(ground_z_m) for c in cameras])
    feet = [footprint(c, ground_z_m) for c in cameras]
    strips = np.zeros(len(cameras), int) if strips is None else np.asarray(strips)
    forward, side = [], []
    for k in np.unique(strips):
        idx = np.flatnonzero(strips == k)
        for a, b in zip(idx[:-1], idx[1:]):
            forward.append(feet[a].intersection(feet[b]).area / feet[a].area)
    ks = np.unique(strips)
    for k0, k1 in zip(ks[:-1], ks[1:]):
        for a in np.flatnonzero(strips == k0):
            best = max((feet[a].intersection(feet[b]).area for b in np.flatnonzero(strips == k1)),
                       default=0.0)
            side.append(best / feet[a].area)
    return {"images": len(cameras), "gsd_mm_median": float(np.median(gsd)),
            "gsd_mm_min": float(gsd.min()), "gsd_mm_max": float(gsd.max()),
            "forward_overlap": float(np.median(forward)) if forward else float("nan"),
            "side_overlap": float(np.median(side)) if side else float("nan"),
            "strips": int(len(ks))}
