"""Synthetic road geometry and its ground truth: analytic cases with exact answers."""

import numpy as np
import pytest

from roadmetry.errors import ConfigError
from roadmetry.measures.ride import iso8608_class, profile_psd
from roadmetry.simulate.alignment import Alignment, arc, clothoid, straight
from roadmetry.simulate.surface import (
    ISO8608_GD0,
    Depression,
    RoadSurface,
    Rut,
    VerticalCurve,
    wheel_path_classes,
)
from roadmetry.simulate.truth import depression_truth, iri_truth, rut_truth, wheel_paths
from roadmetry.testing import quarter_car_sinusoid_iri


def test_clothoid_arc_clothoid_turns_by_the_sum_of_its_angles():
    a = Alignment([straight(50), clothoid(40, 0, 1 / 200), arc(100, 200),
                   clothoid(40, 1 / 200, 0), straight(50)])
    _, _, h = a.point(np.array([a.length_m]))
    assert h[0] == pytest.approx(2 * 40 / (2 * 200) + 100 / 200, abs=1e-12)
    s = np.linspace(0, a.length_m, 200_001)
    x, y, _ = a.point(s)
    assert np.hypot(np.diff(x), np.diff(y)).sum() == pytest.approx(a.length_m, abs=1e-6)
    k = a.curvature(np.array([50.0, 70.0, 90.0, 140.0]))
    np.testing.assert_allclose(k, [0.0, 0.5 / 200, 1 / 200, 1 / 200])
    # offsets are perpendicular to the heading, left positive
    xl, yl = a.to_world(np.array([20.0]), np.array([3.0]))
    assert (xl[0], yl[0]) == pytest.approx((20.0, 3.0))


def test_crest_curve_middle_ordinate():
    # grades +3 % then -2 % meeting at station 100, 80 m curve: the middle ordinate is
    # (g1 - g2) L / 8 below the intersection
    surf = RoadSurface(vertical=(VerticalCurve(0, 10.0), VerticalCurve(100, 13.0, 80.0),
                                 VerticalCurve(200, 11.0)), cross_slope_pct=0.0)
    z = surf.vertical_m(np.array([100.0, 60.0, 140.0, 30.0]))
    assert z[0] == pytest.approx(13.0 - 0.05 * 80 / 8, abs=1e-12)
    assert z[1] == pytest.approx(13.0 - 0.03 * 40, abs=1e-12)  # the curve starts on grade
    assert z[2] == pytest.approx(13.0 - 0.02 * 40, abs=1e-12)
    assert z[3] == pytest.approx(10.9, abs=1e-12)


def test_crown_and_superelevation():
    crowned = RoadSurface(cross_slope_pct=2.5)
    t = np.linspace(-3.5, 3.5, 8)
    np.testing.assert_allclose(crowned.cross_section_m(np.zeros_like(t), t), -0.025 * np.abs(t))
    a = Alignment([straight(50), arc(100, 200.0)])
    banked = RoadSurface(curvature=a.curvature, superelevation_pct=6.0, design_radius_m=250)
    truth = rut_truth(banked, length_m=150.0)
    inside = truth["s_m"] > 60
    # a left curve banks the road down to the left (inside): -6 % in both lanes
    np.testing.assert_allclose(truth["cross_slope_pct"][inside], -6.0, atol=1e-9)
    straight_part = truth["s_m"] < 40
    np.testing.assert_allclose(np.abs(truth["cross_slope_pct"][straight_part]), 2.0, atol=1e-9)


def test_rut_truth_follows_the_rut_depth_along_the_road():
    ruts = (Rut(offset_m=-2.625, stations_m=(0, 100), depth_mm=(5, 25), width_m=0.8),
            Rut(offset_m=-0.875, stations_m=(0, 100), depth_mm=(10, 10), width_m=0.8))
    surf = RoadSurface(ruts=ruts, cross_slope_pct=2.0, length_m=100)
    truth = rut_truth(surf, length_m=100.0)
    right_lane = truth["lane"] == 0
    s = truth["s_m"][right_lane]
    np.testing.assert_allclose(truth["wire_low_mm"][right_lane], 5 + 0.2 * s, atol=0.1)
    np.testing.assert_allclose(truth["wire_high_mm"][right_lane], 10.0, atol=0.1)
    np.testing.assert_allclose(truth["wire_mm"][~right_lane], 0.0, atol=1e-6)


def test_iri_truth_of_a_sinusoidal_road():
    class Waves(RoadSurface):
        def height(self, s, t):
            return 0.002 * np.sin(2 * np.pi * np.asarray(s) / 10.0) + 0 * np.asarray(t)

    truth = iri_truth(Waves(length_m=600), length_m=600.0, segment_m=100.0)
    expected = quarter_car_sinusoid_iri(10.0, 0.002, base_m=0.25)
    for seg in truth["paths"].values():
        np.testing.assert_allclose(seg.iri_m_per_km[2:5], expected, rtol=0.005)
    assert [t for _, t in wheel_paths([(0.0, 3.5)])] == [0.875, 2.625]


@pytest.mark.parametrize("klass", ["A", "B", "C"])
def test_roughness_has_the_iso_class_and_a_realistic_iri(klass):
    surf = RoadSurface(roughness_gd0=ISO8608_GD0[klass], length_m=1000, seed=4)
    s = np.arange(0, 1000, 0.05)
    for t in (-2.6, 0.9):
        h = surf.roughness_m(s, np.full_like(s, t))
        gd0, got = iso8608_class(*profile_psd(h, 0.05, segment_m=100.0))
        assert gd0 == pytest.approx(ISO8608_GD0[klass], rel=0.3)
        assert got == klass
    mri = iri_truth(surf, length_m=1000.0)["mri"]
    values = np.concatenate(list(mri.values()))
    assert np.all((values > 0.3) & (values < 10)), values
    # neighbouring offsets are correlated, distant ones not (compared by their slopes,
    # which are near white, so that the sample correlation is sharp)
    a, b, c = (np.diff(surf.roughness_m(s, np.full_like(s, t))) for t in (0.1, 0.3, 4.1))
    assert np.corrcoef(a, b)[0, 1] > 0.9 and abs(np.corrcoef(a, c)[0, 1]) < 0.2


def test_same_seed_same_road():
    a = RoadSurface(roughness_gd0=64e-6, seed=11, length_m=200)
    b = RoadSurface(roughness_gd0=64e-6, seed=11, length_m=200)
    c = RoadSurface(roughness_gd0=64e-6, seed=12, length_m=200)
    s = np.linspace(0, 200, 1000)
    t = np.linspace(-3, 3, 1000)
    assert np.array_equal(a.height(s, t), b.height(s, t))
    assert not np.allclose(a.height(s, t), c.height(s, t))


def test_depression_truth_of_a_round_settlement_and_a_pothole():
    bowl = Depression(50.0, 1.5, radius_m=1.2, depth_mm=30.0, irregularity=0.0)
    hole = Depression(80.0, -1.0, radius_m=0.3, depth_mm=40.0, kind="pothole",
                      irregularity=0.3, seed=2)
    truth = depression_truth(RoadSurface(depressions=(bowl, hole)))
    # cosine bowl: V = pi D R^2 (1/2 - 2/pi^2)
    assert truth[0]["area_m2"] == pytest.approx(np.pi * 1.2 ** 2, rel=1e-3)
    assert truth[0]["volume_m3"] == pytest.approx(np.pi * 0.03 * 1.44 * (0.5 - 2 / np.pi ** 2),
                                                  rel=0.01)
    assert truth[1]["volume_m3"] == pytest.approx(truth[1]["area_m2"] * 0.040, rel=0.02)
    assert truth[1]["polygon"].contains(__import__("shapely").Point(80.0, -1.0))
    assert truth[1]["max_depth_mm"] == 40.0


def test_wheel_path_roughness_has_each_paths_class_shares_its_lane_and_blends_between():
    surf = RoadSurface(length_m=1000, seed=3, wheel_path_gd0=wheel_path_classes("BCAD"))
    s = np.arange(0, 1000, 0.05)
    paths = [t for _, t in wheel_paths(surf.lanes)]
    heights = [surf.roughness_m(s, np.full_like(s, t)) for t in paths]
    for h, klass in zip(heights, "BCAD"):
        gd0, got = iso8608_class(*profile_psd(h, 0.05, segment_m=100.0))
        assert got == klass and gd0 == pytest.approx(ISO8608_GD0[klass], rel=0.3)
    slopes = [np.diff(h) for h in heights]
    assert np.corrcoef(slopes[0], slopes[1])[0, 1] == pytest.approx(0.6, abs=0.05)
    assert abs(np.corrcoef(slopes[1], slopes[2])[0, 1]) < 0.05  # lanes are independent
    # linear between neighbouring wheel paths, constant beyond the outer ones
    for f in (0.0, 0.3, 1.0):
        t = paths[1] + f * (paths[2] - paths[1])
        np.testing.assert_allclose(surf.roughness_m(s, np.full_like(s, t)),
                                   (1 - f) * heights[1] + f * heights[2], atol=1e-12)
    np.testing.assert_allclose(surf.roughness_m(s, np.full_like(s, -3.4)), heights[0])
    with pytest.raises(ConfigError, match="two a lane"):
        RoadSurface(wheel_path_gd0=wheel_path_classes("BC") * 3)
