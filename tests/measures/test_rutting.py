"""Rut depth and cross slope on analytic transverse profiles with known answers."""

import numpy as np
import pytest

from roadmetry.errors import InputError
from roadmetry.measures.rutting import (
    cancel_cross_slope,
    cross_slope_pct,
    five_point_rut,
    mlit_rut,
    straightedge_rut,
    three_point_rut,
    upper_envelope,
    wire_rut,
)

LANE = (0.0, 3.5)
T = np.round(np.arange(0.0, 3.5 + 1e-9, 0.01), 6)  # 1 cm across a 3.5 m lane


def parabolic(t, centre, half_width, depth):
    return np.where(np.abs(t - centre) < half_width,
                    -depth * (1 - ((t - centre) / half_width) ** 2), 0.0)


def gaussian(t, centre, sigma, depth):
    return -depth * np.exp(-0.5 * ((t - centre) / sigma) ** 2)


def test_single_parabolic_rut_on_a_flat_lane():
    z = parabolic(T, 0.9, 0.4, 0.015)
    r = wire_rut(T, z, LANE)
    assert r.low.depth_mm == pytest.approx(15.0, abs=0.1)
    assert r.low.at_m == pytest.approx(0.9, abs=0.01)
    assert r.low.width_m == pytest.approx(0.8, abs=0.02)
    assert r.low.area_mm_m == pytest.approx(4 / 3 * 15.0 * 0.4, rel=0.01)  # 4/3 D w
    assert r.high.depth_mm == pytest.approx(0.0, abs=1e-9)
    assert r.depth_mm == pytest.approx(15.0, abs=0.1)
    se = straightedge_rut(T, z, LANE)
    assert se.low.depth_mm == pytest.approx(15.0, abs=0.1)


def test_dual_gaussian_ruts():
    z = gaussian(T, 0.85, 0.15, 0.012) + gaussian(T, 2.65, 0.12, 0.020)
    r = wire_rut(T, z, LANE)
    assert r.low.depth_mm == pytest.approx(12.0, abs=0.1)
    assert r.high.depth_mm == pytest.approx(20.0, abs=0.1)
    assert r.high.at_m == pytest.approx(2.65, abs=0.01)
    se = straightedge_rut(T, z, LANE)
    assert se.low.depth_mm == pytest.approx(12.0, abs=0.1)
    assert se.high.depth_mm == pytest.approx(20.0, abs=0.1)


def test_rut_with_heave_beside_it():
    # 10 mm rut with 4 mm of shoving on both sides (flat-topped, so the wire rests on them)
    z = parabolic(T, 1.0, 0.35, 0.010)
    shove = (np.abs(T - 0.5) <= 0.08) | (np.abs(T - 1.5) <= 0.08)
    z = np.where(shove, 0.004, z)
    r = wire_rut(T, z, LANE)
    assert r.low.depth_mm == pytest.approx(14.0, abs=0.1)  # from the top of the heave
    assert r.low.heave_mm == pytest.approx(4.0, abs=0.1)
    assert r.low.width_m == pytest.approx(0.84, abs=0.02)  # between the heaves' inner edges


@pytest.mark.parametrize("slope", [0.0, 0.025, -0.04])
@pytest.mark.parametrize("offset", [0.0, 12.3])
def test_results_do_not_change_with_a_cross_slope(slope, offset):
    base = parabolic(T, 0.9, 0.4, 0.015) + gaussian(T, 2.6, 0.15, 0.008)
    flat = wire_rut(T, base, LANE)
    tilted = wire_rut(T, base + slope * T + offset, LANE)
    for a, b in ((flat.low, tilted.low), (flat.high, tilted.high)):
        assert b.depth_mm == pytest.approx(a.depth_mm, abs=0.1)
        assert b.width_m == pytest.approx(a.width_m, abs=0.02)
    se_flat = straightedge_rut(T, base, LANE)
    se_tilted = straightedge_rut(T, base + slope * T + offset, LANE)
    assert se_tilted.low.depth_mm == pytest.approx(se_flat.low.depth_mm, abs=0.1)
    assert se_tilted.high.depth_mm == pytest.approx(se_flat.high.depth_mm, abs=0.1)


def test_crowned_road_lanes():
    # A two-lane road crowned at t = 0 (2 % falls to both edges), ruts in both lanes
    t = np.round(np.arange(-3.5, 3.5 + 1e-9, 0.01), 6)
    z = -0.02 * np.abs(t) + parabolic(t, -2.6, 0.4, 0.011) + parabolic(t, 0.9, 0.4, 0.017)
    right_lane = wire_rut(t, z, (-3.5, 0.0))
    left_lane = wire_rut(t, z, (0.0, 3.5))
    assert right_lane.low.depth_mm == pytest.approx(11.0, abs=0.1)
    assert left_lane.low.depth_mm == pytest.approx(17.0, abs=0.1)
    assert cross_slope_pct(t, z, (0.0, 3.5), method="edges") == pytest.approx(-2.0, abs=1e-6)


def test_straightedge_shorter_than_a_wide_rut():
    # A parabolic rut 2.4 m wide under a 1.8 m straightedge: the straightedge rests on the
    # rut's flanks at +-0.9 m, leaving D (L / 2w)^2 under its middle.
    z = parabolic(T, 1.75, 1.2, 0.020)
    se = straightedge_rut(T, z, LANE, length_m=1.8)
    assert max(se.low.depth_mm, se.high.depth_mm) == pytest.approx(20.0 * (1.8 / 2.4) ** 2,
                                                                    abs=0.1)
    wire = wire_rut(T, z, LANE)
    assert wire.depth_mm == pytest.approx(20.0, abs=0.1)
    lane_wide = straightedge_rut(T, z, LANE, length_m=3.5)
    assert lane_wide.depth_mm == pytest.approx(20.0, abs=0.1)


def test_nan_gaps_are_ignored():
    z = parabolic(T, 0.9, 0.4, 0.015)
    holes = z.copy()
    rng = np.random.default_rng(1)
    holes[rng.choice(len(T), 60, replace=False)] = np.nan
    holes[np.argmin(z)] = z.min()  # keep the deepest sample
    assert wire_rut(T, holes, LANE).low.depth_mm == pytest.approx(15.0, abs=0.1)
    assert straightedge_rut(T, holes, LANE).low.depth_mm == pytest.approx(15.0, abs=0.1)


def test_a_curb_beside_the_lane_changes_nothing():
    t = np.round(np.arange(-0.5, 3.5 + 1e-9, 0.01), 6)
    z = parabolic(t, 0.9, 0.4, 0.015)
    curb = np.where(t < 0.0, 0.15, z)  # a 15 cm curb step left of the lane limit
    for method in (wire_rut, straightedge_rut):
        a = method(t, z, LANE)
        b = method(t, curb, LANE)
        assert b.low.depth_mm == pytest.approx(a.low.depth_mm, abs=1e-9)
        assert b.high.depth_mm == pytest.approx(a.high.depth_mm, abs=1e-9)
    assert wire_rut(t, curb, (-0.5, 3.5)).low.depth_mm > 100  # taken over the curb: wrong


def test_cross_slope_and_cancellation_at_the_markings():
    z = 0.031 + 0.025 * T + parabolic(T, 0.9, 0.4, 0.010)
    assert cross_slope_pct(T, 0.031 + 0.025 * T, LANE) == pytest.approx(2.5, abs=1e-9)
    assert cross_slope_pct(T, z, LANE, method="edges") == pytest.approx(2.5, abs=1e-6)
    flat = cancel_cross_slope(T, z, (0.0, 3.5))
    near = lambda m: np.abs(T - m) <= 0.075  # noqa: E731
    assert np.mean(flat[near(0.0)]) == pytest.approx(0.0, abs=1e-12)
    assert np.mean(flat[near(3.5)]) == pytest.approx(0.0, abs=1e-12)
    assert flat.min() * 1000 == pytest.approx(-10.0, abs=0.1)


def test_upper_envelope_of_a_known_polyline():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    z = np.array([0.0, -1.0, 0.5, -0.5, 0.0])
    assert upper_envelope(t, z).tolist() == [0, 2, 4]


def test_too_few_heights_in_the_lane():
    with pytest.raises(InputError, match="holds 1 valid heights"):
        wire_rut(np.array([0.0, 1.0, 5.0]), np.array([0.0, np.nan, 0.0]), (0.0, 3.5))


# --- sensor bars (5-point, 3-point) and the Japanese rut depth -------------------------

Q = (0.0, 0.875, 1.75, 2.625, 3.5)  # the default 5-point sensors on the 3.5 m lane


@pytest.mark.parametrize("slope", [0.0, 0.02, -0.035])
def test_five_point_reads_ruts_centred_under_its_sensors(slope):
    z = slope * T + parabolic(T, Q[1], 0.4, 0.011) + parabolic(T, Q[3], 0.45, 0.017)
    r = five_point_rut(T, z, LANE)
    assert r.low.depth_mm == pytest.approx(11.0, abs=0.1)
    assert r.high.depth_mm == pytest.approx(17.0, abs=0.1)
    assert (r.low.at_m, r.high.at_m) == (Q[1], Q[3])
    assert r.depth_mm == pytest.approx(17.0, abs=0.1)


def test_five_point_misses_a_rut_between_its_sensors_and_the_wire_does_not():
    z = parabolic(T, 0.5, 0.3, 0.012)  # a rut from 0.2 to 0.8 m: between sensors A and B
    assert five_point_rut(T, z, LANE).low.depth_mm == pytest.approx(0.0, abs=1e-9)
    assert wire_rut(T, z, LANE).low.depth_mm == pytest.approx(12.0, abs=0.1)


def test_five_point_on_a_crowned_lane_measures_from_the_crown():
    # lane from the crown (t=0) down at 2.5 %: the crown sensor is the lane's edge A,
    # a 9 mm rut under B; a linear cross slope is no rut
    z = -0.025 * T + parabolic(T, Q[1], 0.5, 0.009)
    assert five_point_rut(T, z, LANE).low.depth_mm == pytest.approx(9.0, abs=0.1)
    assert five_point_rut(T, -0.025 * T, LANE).depth_mm == pytest.approx(0.0, abs=1e-9)


def test_five_point_with_the_bars_own_offsets_and_sensor_gaps():
    z = parabolic(T, 1.0, 0.4, 0.010)
    r = five_point_rut(T, z, LANE, offsets_m=(0.2, 1.0, 1.8, 2.6, 3.4))
    assert r.low.depth_mm == pytest.approx(10.0, abs=0.1)
    holes = z.copy()
    holes[np.abs(T - 1.0) <= 0.06] = np.nan
    with pytest.raises(InputError, match="within 5 cm of the sensor at 1 m"):
        five_point_rut(T, holes, LANE, offsets_m=(0.2, 1.0, 1.8, 2.6, 3.4))
    with pytest.raises(InputError, match="5 increasing"):
        five_point_rut(T, z, LANE, offsets_m=(0.2, 1.0, 1.8))


def test_three_point_per_half_lane():
    z = 0.02 * T + parabolic(T, 0.875, 0.5, 0.008) + parabolic(T, 2.625, 0.5, 0.013)
    r = three_point_rut(T, z, LANE)
    assert r.low.depth_mm == pytest.approx(8.0, abs=0.1)
    assert r.high.depth_mm == pytest.approx(13.0, abs=0.1)


def test_mlit_rut_is_the_deeper_wheel_path_below_the_crests():
    z = gaussian(T, 0.85, 0.15, 0.012) + gaussian(T, 2.65, 0.12, 0.020) + 0.02 * T
    assert mlit_rut(T, z, LANE) == pytest.approx(20.0, abs=0.1)
    t = np.round(np.arange(-0.5, 3.5 + 1e-9, 0.01), 6)
    curb = np.where(t < 0.0, 0.15, parabolic(t, 0.9, 0.4, 0.015))
    assert mlit_rut(t, curb, LANE) == pytest.approx(15.0, abs=0.1)
