# SPDX-License-Identifier: BSD-3-Clause
"""Named scenarios: the road, its distress and the survey that samples it."""

from __future__ import annotations

from dataclasses import dataclass, field

from roadmetry.errors import ConfigError
from roadmetry.simulate.alignment import Alignment, arc, clothoid, straight
from roadmetry.simulate.lidar import LidarModel
from roadmetry.simulate.surface import ISO8608_GD0, Depression, RoadSurface, Rut, VerticalCurve


@dataclass
class Scenario:
    name: str
    alignment: Alignment
    surface: RoadSurface
    length_m: float
    spacing_m: float = 0.01
    noise_mm: float = 3.0
    crs: str | None = "EPSG:28992"
    lidar: LidarModel = field(default_factory=LidarModel)


def demo(seed: int = 0) -> Scenario:
    """120 m of two-lane road (straight, clothoid, 150 m-radius arc) with ruts growing
    from 5 to 20 mm in the right lane, a settlement and a pothole, ISO 8608 class B
    roughness; a mobile-mapping survey at 2 cm spacing, 3 mm noise (2.6 M points)."""
    length = 120.0
    road = Alignment([straight(40.0), clothoid(30.0, 0.0, 1 / 150), arc(50.0, 150.0)],
                     start=(121000.0, 487000.0), heading_rad=0.3)
    surface = RoadSurface(
        lane_edges_m=(-3.5, 0.0, 3.5),
        vertical=(VerticalCurve(0.0, 1.2), VerticalCurve(60.0, 1.8, 60.0),
                  VerticalCurve(120.0, 1.5)),
        cross_slope_pct=2.5, curvature=road.curvature, superelevation_pct=4.0,
        design_radius_m=150.0,
        ruts=(Rut(-2.625, (0.0, 120.0), (5.0, 20.0), width_m=0.8, heave_mm=2.0),
              Rut(-0.875, (0.0, 120.0), (4.0, 12.0), width_m=0.7)),
        depressions=(Depression(85.0, 1.6, 1.0, 25.0, seed=seed + 1),
                     Depression(100.0, -2.0, 0.25, 35.0, kind="pothole", seed=seed + 2)),
        roughness_gd0=ISO8608_GD0["B"], length_m=length, seed=seed)
    return Scenario("demo", road, surface, length, spacing_m=0.02)


PRESETS = {"demo": demo}


def preset(name: str, seed: int = 0) -> Scenario:
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; use one of {', '.join(PRESETS)}")
    return PRESETS[name](seed)
