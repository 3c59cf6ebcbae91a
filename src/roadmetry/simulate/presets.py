# SPDX-License-Identifier: BSD-3-Clause
"""Named scenarios: the road, its distress and the survey that samples it."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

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
    """A named preset, or the scenario in a YAML file (``*.yaml``/``*.yml``)."""
    if str(name).lower().endswith((".yaml", ".yml")):
        if not Path(name).exists():
            raise ConfigError(f"{name}: no such scenario file; check the path")
        return from_yaml(name, seed)
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; use one of {', '.join(PRESETS)} or a "
                          "scenario .yaml")
    return PRESETS[name](seed)


def from_yaml(path, seed: int = 0) -> Scenario:
    """A scenario from a YAML file. Keys (all lengths in m, depths in mm)::

        name: my-road
        length_m: 200
        start: [121000, 487000]          # optional, with heading_deg
        alignment:                       # laid end to end
          - {straight: 50}
          - {clothoid: [40, 0, 0.005]}   # length, curvature in, curvature out (1/m)
          - {arc: [100, 200]}            # length, radius (negative: right turn)
        lanes_m: [-3.5, 0, 3.5]          # lane edges, right to left
        vertical: [[0, 10], [100, 12, 80], [200, 11]]   # station, elevation, curve length
        cross_slope_pct: 2.5
        crown_m: 0                       # or null for a one-way slope
        superelevation_pct: 6
        ruts: [{offset_m: -2.625, stations_m: [0, 200], depth_mm: [5, 20], width_m: 0.8}]
        depressions: [{station_m: 80, offset_m: 1.5, radius_m: 1, depth_mm: 25}]
        roughness: B                     # ISO 8608 class, or Gd(n0) in m^3
        survey: {spacing_m: 0.02, noise_mm: 3, crs: EPSG:28992}
    """
    import yaml

    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: cannot read the scenario ({exc})") from None

    def need(key, kind):
        if key not in data:
            raise ConfigError(f"{path}: the scenario needs {key!r} ({kind})")
        return data[key]

    makers = {"straight": straight, "arc": arc, "clothoid": clothoid}
    elements = []
    for item in need("alignment", "a list of straight/arc/clothoid elements"):
        (kind, args), = item.items()
        if kind not in makers:
            raise ConfigError(f"{path}: unknown alignment element {kind!r}; use "
                              "straight, arc or clothoid")
        elements.append(makers[kind](*(args if isinstance(args, list) else [args])))
    import math

    road = Alignment(elements, start=tuple(data.get("start", (0.0, 0.0))),
                     heading_rad=math.radians(data.get("heading_deg", 0.0)))
    length = float(data.get("length_m", road.length_m))
    rough = data.get("roughness", 0.0)
    gd0 = ISO8608_GD0[rough] if isinstance(rough, str) else float(rough)
    survey = data.get("survey", {})
    try:
        surface = RoadSurface(
            lane_edges_m=tuple(data.get("lanes_m", (-3.5, 0.0, 3.5))),
            vertical=tuple(VerticalCurve(*v) for v in data.get("vertical", [[0.0, 10.0]])),
            cross_slope_pct=float(data.get("cross_slope_pct", 2.0)),
            crown_offset_m=data.get("crown_m", 0.0),
            superelevation_pct=float(data.get("superelevation_pct", 6.0)),
            curvature=road.curvature,
            ruts=tuple(Rut(r["offset_m"], tuple(r["stations_m"]), tuple(r["depth_mm"]),
                           r.get("width_m", 0.8), r.get("heave_mm", 0.0))
                       for r in data.get("ruts", [])),
            depressions=tuple(Depression(seed=seed + i, **d)
                              for i, d in enumerate(data.get("depressions", []))),
            roughness_gd0=gd0, length_m=length, seed=seed)
    except (KeyError, TypeError) as exc:
        raise ConfigError(f"{path}: a rut or depression lacks or misnames a field ({exc}); "
                          "see the keys in roadmetry.simulate.presets.from_yaml") from None
    return Scenario(str(data.get("name", Path(path).stem)), road, surface, length,
                    spacing_m=float(survey.get("spacing_m", 0.02)),
                    noise_mm=float(survey.get("noise_mm", 3.0)),
                    crs=survey.get("crs", "EPSG:28992"))

