"""Road frame: analytic straight, arc and S-curve paths (issue targets: round trip within
1 mm, |t| equal to the true offset within 5 mm for |t| <= 10 m)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from roadmetry.errors import ConfigError, PathError
from roadmetry.road.frame import RoadFrame
from roadmetry.testing import arc_path, assert_within_mm, s_curve

RNG = np.random.default_rng(42)


def test_straight_path_is_exact():
    frame = RoadFrame.from_path(np.array([[10.0, 5.0], [110.0, 5.0]]), interpolation="linear")
    x = RNG.uniform(10, 110, 10_000)
    y = RNG.uniform(-5, 15, 10_000)
    s, t, ok = frame.to_road(x, y)
    assert ok.all()
    assert_within_mm(s, x - 10.0, 1e-6, "station")
    assert_within_mm(t, y - 5.0, 1e-6, "offset")


def test_straight_diagonal_path_left_is_positive():
    frame = RoadFrame.from_path(np.array([[0.0, 0.0], [30.0, 40.0]]), interpolation="linear")
    s, t, ok = frame.to_road(np.array([3.0 - 4.0]), np.array([4.0 + 3.0]))  # 5 m along, 5 m left
    assert ok.all()
    assert s[0] == pytest.approx(5.0, abs=1e-9)
    assert t[0] == pytest.approx(5.0, abs=1e-9)


def test_points_beyond_w_or_the_ends_are_outside():
    frame = RoadFrame.from_path(np.array([[0.0, 0.0], [50.0, 0.0]]), half_width_m=3.0,
                                interpolation="linear")
    s, t, ok = frame.to_road(np.array([10.0, 10.0, -1.0, 51.0]), np.array([3.1, -3.1, 0.0, 0.0]))
    assert not ok.any()
    assert np.isnan(s).all() and np.isnan(t).all()


@pytest.mark.parametrize("radius_m", [50.0, 200.0])
def test_arc_radius_offset_and_round_trip(radius_m):
    # Poses every 1.5 m (the car-roof study's minimum spacing) on a 90 degree arc.
    poses = arc_path(radius_m, np.pi / 2, 1.5)
    frame = RoadFrame.from_path(poses)
    n = 200_000
    end_angle = (len(poses) - 1) * 1.5 / radius_m
    angle = RNG.uniform(0, end_angle, n)
    offset = RNG.uniform(-10, 10, n)  # left (towards the centre) is positive
    r = radius_m - offset
    x, y = r * np.cos(angle), r * np.sin(angle)
    s, t, ok = frame.to_road(x, y)
    assert ok.all(), f"{(~ok).sum()} points within W of the path were lost"
    assert_within_mm(t, offset, 5.0, "offset vs true radial offset")
    # Station: the arc length of the point's cross-section, within the chord-arc difference
    # of the poses (1.5^3 / (24 R^2) a pose interval: 4.2 mm over the 1/4 circle of R = 50 m)
    # anywhere across the road; the cross-section lines pass through the centre.
    bound_mm = 1000 * (len(poses) - 1) * 1.5 ** 3 / (24 * radius_m ** 2)
    assert_within_mm(s, angle * radius_m, bound_mm, "station")
    assert_within_mm(s, angle * radius_m, 0.5, "station on the spline")
    xw, yw = frame.to_world(s, t)
    assert_within_mm(np.hypot(xw - x, yw - y), 0.0, 1.0, "round trip")


def test_arc_t_error_is_well_inside_the_budget():
    # The spline re-sampled every 0.25 m keeps the offset error under 1 mm on R = 50 m.
    poses = arc_path(50.0, np.pi / 2, 1.5)
    frame = RoadFrame.from_path(poses)
    angle = np.linspace(0.05, 1.5, 2000)
    for offset in (-10.0, -5.0, 0.0, 5.0, 10.0):
        r = 50.0 - offset
        _, t, ok = frame.to_road(r * np.cos(angle), r * np.sin(angle))
        assert ok.all()
        assert_within_mm(t, offset, 1.0, f"offset {offset} m")


def test_polyline_through_poses_would_miss_the_target():
    # Why the frame interpolates: straight chords between poses 1.5 m apart sit 5.6 mm
    # inside a 50 m arc (sagitta 1.5^2 / (8 * 50)), more than the 5 mm budget.
    poses = arc_path(50.0, np.pi / 2, 1.5)
    chordal = RoadFrame.from_path(poses, interpolation="linear", node_spacing_m=2.0)
    angle = (np.arange(10, 40) + 0.5) * 1.5 / 50.0  # midway between poses
    _, t, _ = chordal.to_road(50.0 * np.cos(angle), 50.0 * np.sin(angle))
    assert np.max(np.abs(t)) * 1000 == pytest.approx(1.5 ** 2 / (8 * 50) * 1000, rel=0.02)


def test_s_curve_offset_and_round_trip():
    poses_fn, point, length = s_curve(50.0, np.pi / 3)
    frame = RoadFrame.from_path(poses_fn(1.5))
    n = 100_000
    u = RNG.uniform(0.5, length - 1.5, n)
    offset = RNG.uniform(-10, 10, n)
    p = point(u, offset)
    s, t, ok = frame.to_road(p[:, 0], p[:, 1])
    assert ok.all()
    assert_within_mm(t, offset, 5.0, "S-curve offset")
    # Station exact away from the inflection, where the arcs' curvature jumps from 1/R to
    # -1/R: a smooth path through poses spreads that jump over a few poses, which turns
    # the cross-sections there by up to about 8 mrad (80 mm of station at 10 m offset).
    # Real alignments join arcs by clothoids, without a jump.
    away = np.abs(u - length / 2) > 6.0
    assert_within_mm(s[away], u[away], 1.0, "S-curve station away from the inflection")
    xw, yw = frame.to_world(s, t)
    assert_within_mm(np.hypot(xw - p[:, 0], yw - p[:, 1]), 0.0, 1.0, "S-curve round trip")


def test_tight_corner_assigns_each_point_once_to_the_nearest_stretch():
    # A 4 m radius corner with W = 10 m: the quads on the inside fold over one another.
    straight1 = np.column_stack([np.linspace(-30, 0, 21), np.zeros(21)])
    th = np.linspace(-np.pi / 2, 0, 12)[1:-1]
    arc = np.column_stack([4 * np.cos(th), 4 + 4 * np.sin(th)])
    straight2 = np.column_stack([np.full(21, 4.0), np.linspace(4, 34, 21)])
    frame = RoadFrame.from_path(np.vstack([straight1, arc, straight2]), interpolation="linear")
    x = RNG.uniform(-30, 14, 100_000)
    y = RNG.uniform(-10, 34, 100_000)
    s, t, ok = frame.to_road(x, y)
    # Each point gets one (s, t) that maps back onto itself.
    xw, yw = frame.to_world(s[ok], t[ok])
    assert_within_mm(np.hypot(xw - x[ok], yw - y[ok]), 0.0, 1.0, "round trip on the corner")
    # Points on the inside of the corner, near the first straight, take its small offset.
    s1, t1, ok1 = frame.to_road(np.array([-10.0]), np.array([3.0]))
    assert ok1[0] and t1[0] == pytest.approx(3.0, abs=1e-6)
    # Every point within W of the straight parts is kept.
    near = (x < -0.5) & (np.abs(y) <= 10) | (y > 4.5) & (np.abs(x - 4) <= 10)
    assert ok[near].all()


def test_inverse_outside_the_strip_is_nan():
    frame = RoadFrame.from_path(np.array([[0.0, 0.0], [10.0, 0.0]]), interpolation="linear")
    x, y = frame.to_world(np.array([-1.0, 11.0, 5.0]), np.array([0.0, 0.0, 10.5]))
    assert np.isnan(x).all() and np.isnan(y).all()


def test_bad_parameters_and_degenerate_paths():
    with pytest.raises(ConfigError, match="half_width_m"):
        RoadFrame.from_path(np.array([[0.0, 0.0], [1.0, 0.0]]), half_width_m=0)
    with pytest.raises(PathError, match="fewer than 2 distinct"):
        RoadFrame.from_path(np.array([[1.0, 1.0], [1.0, 1.0]]))


@settings(max_examples=60, deadline=None)
@given(radius=st.floats(20.0, 2000.0), sign=st.sampled_from([-1.0, 1.0]),
       frac=st.floats(0.02, 0.98), offset=st.floats(-9.9, 9.9))
def test_round_trip_property(radius, sign, frac, offset):
    poses = arc_path(radius, min(np.pi / 2, 120.0 / radius), 1.5)
    poses[:, 1] *= sign
    frame = RoadFrame.from_path(poses)
    s = np.array([frac * frame.length_m])
    t = np.array([offset])
    x, y = frame.to_world(s, t)
    s2, t2, ok = frame.to_road(x, y)
    assert ok[0]
    assert abs(s2[0] - s[0]) < 1e-6 and abs(t2[0] - t[0]) < 1e-6


def test_points_in_random_order_map_the_same():
    # Over 50,000 points in no order along the road are mapped cell by cell and put back.
    poses = arc_path(300.0, 1.0, 1.5)
    frame = RoadFrame.from_path(poses)
    n = 120_000
    angle = RNG.uniform(0.01, 0.99, n)
    r = 300.0 - RNG.uniform(-9.9, 9.9, n)
    x, y = r * np.cos(angle), r * np.sin(angle)
    s, t, ok = frame.to_road(x, y)
    # small batches are mapped as they come
    parts = [frame.to_road(x[i:i + 10_000], y[i:i + 10_000]) for i in range(0, n, 10_000)]
    np.testing.assert_array_equal(s, np.concatenate([p[0] for p in parts]))
    np.testing.assert_array_equal(t, np.concatenate([p[1] for p in parts]))
    assert ok.all()
