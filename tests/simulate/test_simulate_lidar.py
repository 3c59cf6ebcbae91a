"""The car-roof spinning LiDAR model: beam geometry, noise, calibration and pose errors."""

import numpy as np
import pytest

from roadmetry.simulate.alignment import Alignment, straight
from roadmetry.simulate.lidar import LidarModel, PoseError, calibration, drive
from roadmetry.simulate.surface import RoadSurface

ROAD = Alignment([straight(200.0)])
FLAT = RoadSurface(cross_slope_pct=0.0, length_m=200.0)
STILL = dict(speed_kmh=1e-4, wander_m=0.0, lane_offset_m=0.0)  # one revolution, standing


def _static(model, **kw):
    return drive(FLAT, ROAD, model, start_m=100.0, end_m=100.0 + 1e-4 / 3.6 * 0.1, **kw)


def test_rings_on_flat_ground_fall_at_h_over_tan_elevation():
    model = LidarModel(noise_m=0.0, elevation_error_deg=0.0, range_error_m=0.0, **STILL)
    pts = _static(model).points
    for k, elev in enumerate(model.elevations_deg):
        ring = pts.attrs["ring"] == k
        if elev >= 0 or 1.9 / np.sin(np.deg2rad(-elev)) > model.max_range_m:
            assert not ring.any()  # upward beams, and the -1 deg beam (109 m), see no ground
            continue
        radius = np.hypot(pts.x[ring] - 100.0, pts.y[ring])
        assert ring.sum() == 1800  # 0.2 deg steps
        np.testing.assert_allclose(radius, 1.9 / np.tan(np.deg2rad(-elev)), atol=1e-3)
        np.testing.assert_allclose(pts.z[ring], 10.0, atol=1e-6)


def test_range_noise_has_the_set_spread():
    model = LidarModel(noise_m=0.025, elevation_error_deg=0.0, range_error_m=0.0, **STILL)
    pts = _static(model, seed=3).points
    sensor = np.array([100.0, 0.0, 10.0 + 1.9])
    r = np.sqrt((pts.x - sensor[0]) ** 2 + pts.y ** 2 + (pts.z - sensor[2]) ** 2)
    elev = np.deg2rad(np.asarray(model.elevations_deg))[pts.attrs["ring"]]
    residual = r - 1.9 / np.sin(-elev)
    assert np.std(residual) == pytest.approx(0.025, rel=0.05)
    assert abs(np.mean(residual)) < 0.001


def test_calibration_errors_leave_ring_shaped_height_errors():
    model = LidarModel(noise_m=0.0, elevation_error_deg=0.05, range_error_m=0.01, **STILL)
    d_elev, d_range = calibration(model)
    assert np.std(np.rad2deg(d_elev)) == pytest.approx(0.05, rel=0.5)
    pts = _static(model).points
    for k, elev in enumerate(model.elevations_deg):
        if elev >= -1:
            continue
        nominal = np.deg2rad(elev)
        true = nominal + d_elev[k]
        r = 1.9 / np.sin(-true) + d_range[k]  # measured range along the true beam
        expected = 11.9 + r * np.sin(nominal) - 10.0  # placed along the nominal beam
        ring = pts.attrs["ring"] == k
        np.testing.assert_allclose(pts.z[ring] - 10.0, expected, atol=1e-6)
    # the same sensor on another pass: the same errors
    again = _static(model, seed=9).points
    np.testing.assert_allclose(np.sort(again.z), np.sort(pts.z), atol=1e-9)


def test_pose_offset_moves_the_cloud():
    model = LidarModel(noise_m=0.0, elevation_error_deg=0.0, range_error_m=0.0, **STILL)
    base = _static(model).points
    moved = _static(model, pose_error=PoseError(offset_m=(0.1, -0.05, 0.02))).points
    np.testing.assert_allclose(moved.x - base.x, 0.1, atol=1e-9)
    np.testing.assert_allclose(moved.z - base.z, 0.02, atol=1e-9)
    tilted = _static(model, pose_error=PoseError(pitch_deg=0.1)).points
    ahead = (tilted.x - 100.0) > 20.0
    # a 0.1 deg pitch error moves points 20 m ahead by about 3.5 cm
    assert np.mean(tilted.z[ahead] - base.z[ahead]) == pytest.approx(
        -np.mean(tilted.x[ahead] - 100.0) * np.deg2rad(0.1), rel=0.01)


def test_a_moving_car_times_its_points_and_is_deterministic():
    model = LidarModel()
    a = drive(FLAT, ROAD, model, start_m=20.0, end_m=40.0, seed=1)
    b = drive(FLAT, ROAD, model, start_m=20.0, end_m=40.0, seed=1)
    assert np.array_equal(a.points.z, b.points.z)
    t = a.points.attrs["gps_time"]
    assert np.all(np.diff(t) >= 0) and t[-1] == pytest.approx(20.0 / (20 / 3.6), abs=0.11)
    assert len(a.true_poses) == int(20.0 / (20 / 3.6) * 10)
    back = drive(FLAT, ROAD, model, start_m=40.0, end_m=20.0, reverse=True, seed=2)
    assert back.true_poses[0, 1] == pytest.approx(1.75, abs=0.21)  # the other lane


def test_raw_scans_in_the_sensor_frame(tmp_path):
    model = LidarModel(noise_m=0.0, elevation_error_deg=0.0, range_error_m=0.0, **STILL)
    run = _static(model)
    assert run.write_scans(tmp_path) == 1
    from roadmetry.scans import open_scans

    scans = list(open_scans(tmp_path))
    assert len(scans) == 1
    s = scans[0]
    assert len(s) == len(run.points)
    # on flat ground, 1.9 m below the sensor, whatever the direction
    np.testing.assert_allclose(s.xyz[:, 2], -1.9, atol=1e-5)
    # the point times as the sensor fired them, from the revolution's start
    np.testing.assert_allclose(np.sort(s.time_s), np.sort(run.points.attrs["gps_time"]),
                               atol=1e-6)
    assert s.stamp_s == run.time_s[0] and set(s.ring) == set(run.points.attrs["ring"])
    scan = s.xyz
    radius = np.hypot(scan[:, 0], scan[:, 1])
    assert radius.min() == pytest.approx(1.9 / np.tan(np.deg2rad(15)), abs=1e-4)


def test_points_lie_on_a_graded_crowned_rutted_road():
    from roadmetry.road.frame import RoadFrame
    from roadmetry.simulate.surface import Rut, VerticalCurve

    road = Alignment([straight(200.0)])
    surface = RoadSurface(vertical=(VerticalCurve(0.0, 10.0), VerticalCurve(100.0, 15.0, 60.0),
                                    VerticalCurve(200.0, 12.0)), cross_slope_pct=2.5,
                          ruts=(Rut(-2.625, (0, 200), (15, 15)),), length_m=200.0)
    model = LidarModel(noise_m=0.0, elevation_error_deg=0.0, range_error_m=0.0)
    pts = drive(surface, road, model, start_m=60.0, end_m=90.0, seed=1).points
    frame = RoadFrame.from_path(np.array([[0.0, 0.0], [200.0, 0.0]]), half_width_m=100.0,
                                interpolation="linear")
    s, t, ok = frame.to_road(pts.x, pts.y)
    near = ok & (np.abs(t) < 20)
    gap = pts.z[near] - surface.height(s[near], t[near])
    assert np.percentile(np.abs(gap), 99) < 1e-3  # on the surface, grade and crest included
    assert near.sum() > 100_000
