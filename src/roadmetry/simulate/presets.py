# SPDX-License-Identifier: BSD-3-Clause
"""Named scenarios: the road, its distress and the survey that samples it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml

from roadmetry.errors import ConfigError
from roadmetry.simulate.alignment import Alignment, arc, clothoid, straight
from roadmetry.simulate.imagery import Flight
from roadmetry.simulate.lidar import LidarModel, elevations_deg
from roadmetry.simulate.objects import Obstacle, random_clutter
from roadmetry.simulate.surface import (
    Crack,
    Depression,
    Patch,
    RoadSurface,
    Rut,
    VerticalCurve,
    iso8608_gd0,
    wheel_path_classes,
)


@dataclass
class Scenario:
    """A road, what stands on it and how it is surveyed. ``sensor``: the preset's own
    (``mms``, ``vlp16`` or ``drone``); ``spacing_m``/``noise_mm`` are the mobile-mapping
    or drone cloud's; ``round_trips`` and ``pose_error_m`` the car-roof LiDAR's (each
    pass's pose is off by an offset of that standard deviation per axis, plus a drift of
    1 cm per 100 m and 0.02 degree of roll and pitch)."""

    name: str
    alignment: Alignment
    surface: RoadSurface
    length_m: float
    spacing_m: float = 0.01
    noise_mm: float = 3.0
    crs: str | None = "EPSG:28992"
    lidar: LidarModel = field(default_factory=LidarModel)
    obstacles: tuple[Obstacle, ...] = ()
    sensor: str = "mms"
    round_trips: int = 2
    yellow_centre: bool = False
    pose_error_m: float = 0.02  # car-roof LiDAR: standard deviation of a pass's pose offset
    flight: object = None  # rendered images (sensor "images"): a simulate.imagery.Flight


def demo(seed: int = 0) -> Scenario:
    """120 m of two-lane road (straight, clothoid, 150 m-radius arc) with ruts growing
    from 5 to 20 mm in the right lane, a settlement and a pothole, ISO 8608 class B and C
    roughness varying across the lane (its wheel paths B, C; B, B); a mobile-mapping survey at 2 cm spacing, 3 mm noise (2.6 M points)."""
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
        wheel_path_gd0=wheel_path_classes("BCBB"), length_m=length, seed=seed)
    return Scenario("demo", road, surface, length, spacing_m=0.02)


def random_cracks(rng, lanes, length_m: float, *, longitudinal: int = 10,
                  transverse: int = 10, alligator: int = 4) -> tuple[Crack, ...]:
    """Cracks drawn from ``rng``: wandering longitudinal cracks in the wheel paths,
    transverse cracks across a lane, and alligator patches (a jittered mesh of short
    cracks, 0.2 m cells, 2-4 m x 0.8 m) in a wheel path."""
    out = []

    def wander(s0, t0, ds, dt, n, jitter):
        ss = s0 + ds * np.linspace(0, 1, n)
        tt = t0 + dt * np.linspace(0, 1, n) + np.cumsum(rng.normal(0, jitter, n))
        return tuple(zip(ss.tolist(), tt.tolist()))

    for _ in range(longitudinal):
        a, b = lanes[rng.integers(len(lanes))]
        path = a + (b - a) * rng.choice([0.25, 0.75]) + rng.normal(0, 0.1)
        s0 = rng.uniform(0, length_m - 10)
        out.append(Crack(wander(s0, path, rng.uniform(2, 10), 0.0, 20, 0.01),
                         width_mm=rng.uniform(3, 8), depth_mm=rng.uniform(4, 12)))
    for _ in range(transverse):
        a, b = lanes[rng.integers(len(lanes))]
        s0 = rng.uniform(0, length_m)
        out.append(Crack(wander(s0, a + 0.1, rng.normal(0, 0.1), b - a - 0.2, 15, 0.005),
                         width_mm=rng.uniform(3, 10), depth_mm=rng.uniform(5, 15)))
    for _ in range(alligator):
        a, b = lanes[rng.integers(len(lanes))]
        centre = a + (b - a) * rng.choice([0.25, 0.75])
        s0, long = rng.uniform(0, length_m - 5), rng.uniform(2, 4)
        ss = np.arange(0, long + 1e-9, 0.2)
        tt = np.arange(-0.4, 0.4 + 1e-9, 0.2)
        jitter = rng.normal(0, 0.03, (len(ss), len(tt), 2))
        nodes = [[(s0 + ss[i] + jitter[i, j, 0], centre + tt[j] + jitter[i, j, 1])
                  for j in range(len(tt))] for i in range(len(ss))]
        for i in range(len(ss)):
            out.append(Crack(tuple(nodes[i]), width_mm=3.0, depth_mm=5.0))
        for j in range(len(tt)):
            out.append(Crack(tuple(nodes[i][j] for i in range(len(ss))), width_mm=3.0,
                             depth_mm=5.0))
    return tuple(out)


def _settlements(rng, lanes, length_m, count, *, radius=(1.5, 4.0), depth=(15.0, 60.0),
                 seed=0, potholes=0):
    out = []
    lo, hi = lanes[0][0], lanes[-1][1]
    for i in range(count):
        r = rng.uniform(*radius)
        out.append(Depression(float(rng.uniform(r + 5, length_m - r - 5)),
                              float(rng.uniform(lo + 0.5, hi - 0.5)), float(r),
                              float(rng.uniform(*depth)), irregularity=0.35, seed=seed + i))
    for i in range(potholes):
        out.append(Depression(float(rng.uniform(10, length_m - 10)),
                              float(rng.uniform(lo + 0.5, hi - 0.5)),
                              float(rng.uniform(0.15, 0.45)), float(rng.uniform(25, 60)),
                              kind="pothole", seed=seed + 1000 + i))
    return tuple(out)


def two_lane_shallow_ruts(seed: int = 0) -> Scenario:
    """The car-roof study's first road: 460 m of urban two-lane road (curbs, sidewalks,
    parked cars, poles, building fronts), ruts up to 20 mm, surveyed by the VLP-16 on
    two round trips."""
    length = 460.0
    road = Alignment([straight(150.0), clothoid(40.0, 0.0, 1 / 300), arc(120.0, 300.0),
                      clothoid(40.0, 1 / 300, 0.0), straight(110.0)],
                     start=(121000.0, 487000.0), heading_rad=0.5)
    rng = np.random.default_rng([seed, 460])
    surface = RoadSurface(
        lane_edges_m=(-3.5, 0.0, 3.5),
        vertical=(VerticalCurve(0.0, 4.0), VerticalCurve(230.0, 6.3, 120.0),
                  VerticalCurve(460.0, 5.1)),
        cross_slope_pct=2.0, curvature=road.curvature, superelevation_pct=3.0,
        design_radius_m=300.0,
        ruts=(Rut(-2.625, (0, 100, 230, 350, 460), (4, 12, 20, 9, 6), width_m=0.8,
                  heave_mm=2.0),
              Rut(-0.875, (0, 230, 460), (3, 10, 5), width_m=0.7),
              Rut(0.875, (0, 230, 460), (3, 8, 4), width_m=0.7),
              Rut(2.625, (0, 150, 300, 460), (5, 15, 11, 7), width_m=0.8)),
        patches=(Patch(310.0, 318.0, -3.2, -0.3, 5.0),),
        wheel_path_gd0=wheel_path_classes("BABC"), length_m=length, seed=seed, marking_mm=2.0,
        roadside=True, shoulder_m=2.3, curb_mm=150.0, sidewalk_m=2.0)  # parking strips
    obstacles = random_clutter(surface, length, rng, passes=4)
    return Scenario("two-lane-shallow-ruts", road, surface, length, spacing_m=0.02,
                    obstacles=tuple(obstacles), sensor="vlp16")


def two_lane_deep_ruts(seed: int = 0) -> Scenario:
    """The car-roof study's second road: 696 m, ruts to 40 mm with shoving beside them,
    patches, rougher (ISO 8608 wheel paths C, C; B, C), VLP-16 on two round trips."""
    length = 696.0
    road = Alignment([straight(200.0), clothoid(50.0, 0.0, -1 / 250), arc(150.0, -250.0),
                      clothoid(50.0, -1 / 250, 0.0), straight(246.0)],
                     start=(135000.0, 455000.0), heading_rad=-0.2)
    rng = np.random.default_rng([seed, 696])
    surface = RoadSurface(
        lane_edges_m=(-3.5, 0.0, 3.5),
        vertical=(VerticalCurve(0.0, 12.0), VerticalCurve(300.0, 9.0, 150.0),
                  VerticalCurve(696.0, 13.5)),
        cross_slope_pct=2.0, curvature=road.curvature, superelevation_pct=5.0,
        design_radius_m=250.0,
        ruts=(Rut(-2.625, (0, 150, 350, 500, 696), (10, 25, 40, 30, 15), width_m=0.9,
                  heave_mm=6.0),
              Rut(-0.875, (0, 350, 696), (8, 28, 12), width_m=0.8, heave_mm=4.0),
              Rut(0.875, (0, 350, 696), (6, 18, 10), width_m=0.8),
              Rut(2.625, (0, 200, 450, 696), (9, 30, 35, 14), width_m=0.9, heave_mm=5.0)),
        patches=(Patch(120.0, 131.0, -3.3, -0.2, -4.0), Patch(540.0, 552.0, 0.3, 3.2, 7.0)),
        depressions=_settlements(rng, [(-3.5, 3.5)], length, 3, radius=(0.8, 2.0),
                                 depth=(10, 30), seed=seed + 50, potholes=2),
        wheel_path_gd0=wheel_path_classes("CCBC"), length_m=length, seed=seed, marking_mm=2.0,
        roadside=True, shoulder_m=0.5, curb_mm=120.0, sidewalk_m=1.8)
    obstacles = random_clutter(surface, length, rng, passes=4, parked_per_100m=2.0)
    return Scenario("two-lane-deep-ruts", road, surface, length, spacing_m=0.02,
                    obstacles=tuple(obstacles), sensor="vlp16")


def six_lane_uav_settlement(seed: int = 0) -> Scenario:
    """The drone study's road: 1 km of six-lane divided road with settlements, traffic
    and parked vehicles, surveyed by a drone (5 cm point spacing, 7 mm noise)."""
    length = 1000.0
    road = Alignment([straight(400.0), clothoid(80.0, 0.0, 1 / 800), arc(440.0, 800.0),
                      clothoid(80.0, 1 / 800, 0.0)], start=(500000.0, 3500000.0),
                     heading_rad=1.2)
    rng = np.random.default_rng([seed, 1006])
    edges = (-10.5, -7.0, -3.5, 0.0, 3.5, 7.0, 10.5)
    surface = RoadSurface(
        lane_edges_m=edges,
        vertical=(VerticalCurve(0.0, 30.0), VerticalCurve(500.0, 34.0, 300.0),
                  VerticalCurve(1000.0, 31.0)),
        cross_slope_pct=1.5, curvature=road.curvature, superelevation_pct=2.0,
        design_radius_m=800.0,
        ruts=tuple(Rut(e + f * 3.5, (0, 500, 1000), (3, 6, 4), width_m=0.8)
                   for e in edges[:-1] for f in (0.25, 0.75)),
        depressions=_settlements(rng, [(edges[0], edges[-1])], length, 8, seed=seed + 70),
        wheel_path_gd0=wheel_path_classes("BCABBBCBABBC"), length_m=length, seed=seed,
        roadside=True, shoulder_m=1.0)
    obstacles = random_clutter(surface, length, rng, passes=1, parked_per_100m=1.0,
                               moving_per_pass=25, pedestrians_per_100m=0.0,
                               pole_spacing_m=50.0, walls=False, vegetation_per_100m=4.0,
                               debris=4)
    return Scenario("six-lane-uav-settlement", road, surface, length, spacing_m=0.05,
                    noise_mm=7.0, crs="EPSG:32650", obstacles=tuple(obstacles),
                    sensor="drone", yellow_centre=True)


def rural_1km_uav(seed: int = 0) -> Scenario:
    """The SfM study's road: 1 km of rural two-lane road, graded and curved, with rutting,
    depressions, cracking and patches, verges with vegetation; a drone cloud at 4 cm."""
    length = 1000.0
    road = Alignment([straight(180.0), clothoid(60.0, 0.0, 1 / 200), arc(160.0, 200.0),
                      clothoid(60.0, 1 / 200, 0.0), straight(140.0),
                      clothoid(60.0, 0.0, -1 / 350), arc(220.0, -350.0),
                      clothoid(60.0, -1 / 350, 0.0), straight(60.0)],
                     start=(600000.0, 4900000.0), heading_rad=0.1)
    rng = np.random.default_rng([seed, 1001])
    lanes = ((-3.25, 0.0), (0.0, 3.25))
    surface = RoadSurface(
        lane_edges_m=(-3.25, 0.0, 3.25),
        vertical=(VerticalCurve(0.0, 210.0), VerticalCurve(350.0, 228.0, 200.0),
                  VerticalCurve(700.0, 219.0, 160.0), VerticalCurve(1000.0, 231.0)),
        cross_slope_pct=2.5, curvature=road.curvature, superelevation_pct=6.0,
        design_radius_m=200.0,
        ruts=(Rut(-2.44, (0, 300, 600, 1000), (6, 22, 14, 25), width_m=0.8, heave_mm=3.0),
              Rut(-0.81, (0, 500, 1000), (5, 15, 12), width_m=0.7),
              Rut(0.81, (0, 500, 1000), (4, 10, 8), width_m=0.7),
              Rut(2.44, (0, 400, 1000), (6, 18, 9), width_m=0.8)),
        depressions=_settlements(rng, list(lanes), length, 10, radius=(0.8, 3.0),
                                 depth=(10, 45), seed=seed + 90, potholes=4),
        patches=(Patch(420.0, 433.0, -3.0, -0.2, 5.0), Patch(760.0, 766.0, 0.2, 2.9, -3.0)),
        cracks=random_cracks(rng, list(lanes), length, longitudinal=25, transverse=30,
                             alligator=6),
        wheel_path_gd0=wheel_path_classes("CBCB"), length_m=length, seed=seed,
        roadside=True, shoulder_m=0.5)
    obstacles = random_clutter(surface, length, rng, passes=1, parked_per_100m=0.5,
                               moving_per_pass=4, pedestrians_per_100m=0.2,
                               pole_spacing_m=60.0, walls=False, vegetation_per_100m=10.0,
                               debris=3)
    return Scenario("rural-1km-uav", road, surface, length, spacing_m=0.04, noise_mm=6.0,
                    crs="EPSG:32633", obstacles=tuple(obstacles), sensor="drone")


def _photo_road(length, seed, *, settlement_at):
    return RoadSurface(
        lane_edges_m=(-3.5, 0.0, 3.5),
        vertical=(VerticalCurve(0.0, 12.0), VerticalCurve(length, 12.0 + 0.01 * length)),
        cross_slope_pct=2.5,
        ruts=(Rut(-2.625, (0.0, length), (12.0, 18.0), width_m=0.8),
              Rut(-0.875, (0.0, length), (8.0, 12.0), width_m=0.7)),
        depressions=(Depression(settlement_at, 1.75, 1.2, 30.0, seed=seed + 5),),
        wheel_path_gd0=wheel_path_classes("AABA"), length_m=length, seed=seed)


def photo_street(seed: int = 0) -> Scenario:
    """A drone survey to render (sensor ``images``): 30 m of straight two-lane road at 1 %
    grade, ruts of 12-18 and 8-12 mm in the right lane, a 30 mm settlement in the left,
    a car parked on the right edge and two driving; 1400 x 933 px nadir images from 15 m
    at 5 mm GSD (7 m across), 75 % forward overlap, three strips 2.8 m apart (60 % side
    overlap) so that two strips see every point of the lanes, over stations 8-22 m (39
    images)."""
    length = 30.0
    road = Alignment([straight(length)], start=(155000.0, 463000.0), heading_rad=0.5)
    obstacles = (Obstacle("vehicle", 11.0, -4.3, 4.4, 1.8, 1.5, heading_deg=1.0),
                 Obstacle("vehicle", 16.0, 1.75, 4.5, 1.8, 1.45, pass_id=1),
                 Obstacle("vehicle", 6.0, -1.75, 4.3, 1.75, 1.5, pass_id=1))
    flight = Flight(height_m=15.0, image_px=(1400, 933), gsd_mm=5.0, start_m=8.0, end_m=22.0,
                    strip_offsets_m=(-2.8, 0.0, 2.8), seed=seed)
    return Scenario("photo-street", road, _photo_road(length, seed, settlement_at=15.0),
                    length, crs="EPSG:28992", obstacles=obstacles, sensor="images",
                    flight=flight)


def photo_street_short(seed: int = 0) -> Scenario:
    """``photo-street`` flown over stations 12-17 m only: 15 images (three strips of
    five) over the settlement and the parked car, a painted target every 1.5 m; small
    enough to render, reconstruct and measure in a few minutes (the survey of the
    tests)."""
    sc = photo_street(seed)
    sc.name = "photo-street-short"
    sc.flight = replace(sc.flight, start_m=12.0, end_m=17.0, gcp_every_m=1.5)
    return sc


def drone_study_178(seed: int = 0) -> Scenario:
    """The drone study's survey, shaped for rendering (sensor ``images``): 178 nadir
    images of 1280 x 860 px (1.1 MP) from 15 m, 75 % forward and 75 % side overlap (its
    Table 1), over 95 m of two-lane road with ruts and a settlement and traffic: two
    strips of 89."""
    length = 110.0
    road = Alignment([straight(length)], start=(155000.0, 463000.0), heading_rad=0.5)
    rng = np.random.default_rng([seed, 178])
    surface = _photo_road(length, seed, settlement_at=55.0)
    obstacles = random_clutter(surface, length, rng, passes=1, parked_per_100m=2.0,
                               moving_per_pass=4, pedestrians_per_100m=0.0,
                               pole_spacing_m=40.0, walls=False, vegetation_per_100m=0.0,
                               debris=0)
    flight = Flight(height_m=15.0, image_px=(1280, 860), gsd_mm=5.0, overlap=0.75,
                    sidelap=0.75, start_m=7.5, end_m=7.5 + 88 * 0.25 * 4.3, seed=seed)
    return Scenario("drone-study-178", road, surface, length, crs="EPSG:28992",
                    obstacles=tuple(obstacles), sensor="images", flight=flight)


PRESETS = {"demo": demo, "two-lane-shallow-ruts": two_lane_shallow_ruts,
           "two-lane-deep-ruts": two_lane_deep_ruts,
           "six-lane-uav-settlement": six_lane_uav_settlement, "rural-1km-uav": rural_1km_uav,
           "photo-street": photo_street, "photo-street-short": photo_street_short,
           "drone-study-178": drone_study_178}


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
        crown_shape: straight            # or parabolic (chord at cross_slope_pct)
        superelevation_pct: 6
        design_radius_m: 250             # full superelevation at or below this radius
        ruts: [{offset_m: -2.625, stations_m: [0, 200], depth_mm: [5, 20], width_m: 0.8}]
        depressions: [{station_m: 80, offset_m: 1.5, radius_m: 1, depth_mm: 25}]
        roughness: B                     # ISO 8608 class, or Gd(n0) in m^3, road-wide;
                                         # or per wheel path, right to left, with the
                                         # share of power a lane's two have in common:
                                         # {wheel_paths: [B, C, B, B], shared: 0.6}
        marking_mm: 2                    # raised markings; 0: flush
        markings: true                   # false: an unmarked street
        roadside: {shoulder_m: 0.3, curb_mm: 150, sidewalk_m: 2}   # curb 0: a verge only
        patches: [{s0_m: 40, s1_m: 48, t0_m: -3, t1_m: -0.5, step_mm: 5}]
        cracks: {random: {longitudinal: 10, transverse: 10, alligator: 2}}
                                         # or a list: [{points: [[s, t], ...], width_mm: 6,
                                         #              depth_mm: 8}]
        clutter: {random: {parked_per_100m: 4, moving_per_pass: 3}}
                                         # or obstacles: [{kind: vehicle, s_m: 30, t_m: -5,
                                         #   length_m: 4.4, width_m: 1.8, height_m: 1.5}]
        survey: {sensor: mms, spacing_m: 0.02, noise_mm: 3, crs: EPSG:28992,
                 round_trips: 2, yellow_centre: false, pose_error_m: 0.02}
        lidar: {beams: 64, elevation_error_deg: 0.1, range_error_m: 0.015,
                azimuth_step_deg: 0.35, height_m: 1.9, speed_kmh: 20}
                                         # the car-roof sensor (sensor: vlp16): 16, 32,
                                         # 64 or 128 lasers, its calibration errors (std,
                                         # per laser, the same every pass); VLP-16 default
    """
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
    road = Alignment(elements, start=tuple(data.get("start", (0.0, 0.0))),
                     heading_rad=math.radians(data.get("heading_deg", 0.0)))
    length = float(data.get("length_m", road.length_m))
    rough = data.get("roughness", 0.0)
    wheel, shared = (), 0.6
    try:
        if isinstance(rough, dict):
            wheel = tuple(iso8608_gd0(c) for c in rough.get("wheel_paths", ()))
            shared = float(rough.get("shared", shared))
            gd0 = 0.0
        else:
            gd0 = iso8608_gd0(rough)
    except (ConfigError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: roughness: {exc}") from None
    survey = data.get("survey", {})
    rng = np.random.default_rng([seed, 17])
    lane_edges = tuple(data.get("lanes_m", (-3.5, 0.0, 3.5)))
    lanes = [(lane_edges[i], lane_edges[i + 1]) for i in range(len(lane_edges) - 1)]
    roadside = data.get("roadside")
    cracks_spec = data.get("cracks", [])
    try:
        if isinstance(cracks_spec, dict):
            cracks = random_cracks(rng, lanes, length, **cracks_spec.get("random", {}))
        else:
            cracks = tuple(Crack(tuple(map(tuple, c["points"])), c.get("width_mm", 6.0),
                                 c.get("depth_mm", 8.0)) for c in cracks_spec)
        surface = RoadSurface(
            lane_edges_m=tuple(data.get("lanes_m", (-3.5, 0.0, 3.5))),
            vertical=tuple(VerticalCurve(*v) for v in data.get("vertical", [[0.0, 10.0]])),
            cross_slope_pct=float(data.get("cross_slope_pct", 2.0)),
            crown_offset_m=data.get("crown_m", 0.0),
            crown_shape=str(data.get("crown_shape", "straight")),
            superelevation_pct=float(data.get("superelevation_pct", 6.0)),
            design_radius_m=float(data.get("design_radius_m", 250.0)),
            curvature=road.curvature,
            ruts=tuple(Rut(r["offset_m"], tuple(r["stations_m"]), tuple(r["depth_mm"]),
                           r.get("width_m", 0.8), r.get("heave_mm", 0.0))
                       for r in data.get("ruts", [])),
            depressions=tuple(Depression(seed=seed + i, **d)
                              for i, d in enumerate(data.get("depressions", []))),
            roughness_gd0=gd0, wheel_path_gd0=wheel, wheel_path_shared=shared,
            length_m=length, seed=seed,
            marking_mm=float(data.get("marking_mm", 0.0)),
            markings=bool(data.get("markings", True)),
            patches=tuple(Patch(**q) for q in data.get("patches", [])), cracks=cracks,
            roadside=roadside is not None, **(roadside or {}))
        clutter = data.get("clutter", {})
        sensor = survey.get("sensor", "mms")
        trips = int(survey.get("round_trips", 2))
        obstacles = [Obstacle(**o) for o in clutter.get("obstacles", [])]
        if "random" in clutter:
            obstacles += random_clutter(surface, length, rng,
                                        passes=2 * trips if sensor == "vlp16" else 1,
                                        **(clutter["random"] or {}))
    except (KeyError, TypeError) as exc:
        raise ConfigError(f"{path}: a scenario entry lacks or misnames a field ({exc}); "
                          "see the keys in roadmetry.simulate.presets.from_yaml") from None
    except ConfigError as exc:  # a value the road cannot take (lanes, wheel paths, ...)
        raise ConfigError(f"{path}: {exc}") from None
    return Scenario(str(data.get("name", Path(path).stem)), road, surface, length,
                    spacing_m=float(survey.get("spacing_m", 0.02)),
                    noise_mm=float(survey.get("noise_mm", 3.0)),
                    crs=survey.get("crs", "EPSG:28992"), obstacles=tuple(obstacles),
                    sensor=sensor, round_trips=trips,
                    yellow_centre=bool(survey.get("yellow_centre", False)),
                    pose_error_m=float(survey.get("pose_error_m", 0.02)),
                    lidar=_lidar(data.get("lidar") or {}, path))


def _lidar(spec: dict, path) -> LidarModel:
    """The car-roof sensor of a scenario file's ``lidar`` entry."""
    fields = {"elevation_error_deg", "range_error_m", "azimuth_step_deg", "height_m",
              "speed_kmh", "rate_hz", "noise_m", "lane_offset_m"}
    unknown = set(spec) - fields - {"beams"}
    if unknown:
        raise ConfigError(f"{path}: lidar has no {', '.join(sorted(unknown))}; use beams or "
                          f"{', '.join(sorted(fields))}")
    try:
        kw = {k: float(v) for k, v in spec.items() if k in fields}
        if "beams" in spec:
            kw["elevations_deg"] = elevations_deg(int(spec["beams"]))
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: lidar values must be numbers ({exc})") from None
    return LidarModel(**kw)

