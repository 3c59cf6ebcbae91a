"""Reference surfaces (RANSAC plane, 2.5D quadric, road-following) and deformation
regions on synthetic surfaces with known answers."""

import numpy as np
import pytest

from roadmetry.simulate.surface import Depression, RoadSurface, Rut, VerticalCurve
from roadmetry.surface.deformation import cell_noise, deformation_regions, find_regions
from roadmetry.surface.reference import (
    level_rotation,
    quadric_fit,
    quadric_height,
    ransac_plane,
    road_reference,
    sunken_cells,
    tall_cells,
)


def test_ransac_plane_ignores_outliers_and_levels_the_road():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 30, 5000), rng.uniform(-4, 4, 5000)
    z = 12.0 + 0.03 * x - 0.02 * y + rng.normal(0, 0.003, 5000)
    z[:800] += rng.uniform(0.2, 2.0, 800)  # vehicles, vegetation
    plane, inliers = ransac_plane(x, y, z, distance_m=0.01)
    np.testing.assert_allclose(plane, [12.0, 0.03, -0.02], atol=5e-4)
    assert not inliers[:800].any() and inliers[800:].mean() > 0.99
    r = level_rotation(plane)
    n = np.array([-plane[1], -plane[2], 1.0]) / np.linalg.norm([-plane[1], -plane[2], 1.0])
    np.testing.assert_allclose(r @ n, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)


def test_quadric_exact_and_its_rms():
    rng = np.random.default_rng(1)
    x, y = rng.uniform(0, 50, 2000), rng.uniform(-4, 4, 2000)
    z = 3 + 0.01 * x - 0.02 * y + 2e-4 * x * x + 1e-4 * x * y - 5e-4 * y * y
    fit, rms = quadric_fit(x, y, z)
    assert rms < 1e-9
    np.testing.assert_allclose(quadric_height(fit, x, y), z, atol=1e-9)
    _, rms_noisy = quadric_fit(x, y, z + rng.normal(0, 0.005, 2000))
    assert rms_noisy == pytest.approx(0.005, rel=0.05)


def _grid(surface, length, lanes):
    s = np.arange(0.125, length, 0.25)
    t = np.round(np.arange(-3.475, 3.5, 0.05), 3)
    z = surface.height(s[:, None], t[None, :])
    edges = np.tile(np.asarray(lanes), (len(s), 1))
    return s, t, z, edges


def test_road_reference_follows_grade_crown_and_curves_not_ruts():
    # graded (crest curve), crowned, rutted: the reference must rest on the intact
    # pavement where a single plane over 200 m would miss by decimetres
    intact = RoadSurface(vertical=(VerticalCurve(0, 10), VerticalCurve(100, 13, 120),
                                   VerticalCurve(200, 11)), cross_slope_pct=2.5, length_m=200)
    rutted = RoadSurface(vertical=intact.vertical, cross_slope_pct=2.5, length_m=200,
                         ruts=(Rut(-2.625, (0, 200), (8, 20)), Rut(-0.875, (0, 200), (5, 10)),
                               Rut(0.875, (0, 200), (6, 6)), Rut(2.625, (0, 200), (12, 12))),
                         depressions=(Depression(60, 1.5, 1.5, 30, seed=2),))
    s, t, z, edges = _grid(rutted, 200.0, (-3.5, 0.0, 3.5))
    ref = road_reference(z, s, t, edges)  # 10 m windows, 30 m where a settlement needs it
    truth = intact.height(s[:, None], t[None, :])
    err = ref - truth
    assert np.nanpercentile(np.abs(err), 95) < 0.0015  # 1.5 mm
    plane, _ = ransac_plane(*(a.ravel() for a in np.broadcast_arrays(s[:, None], t[None, :],
                                                                      z)))
    plane_err = plane[0] + plane[1] * s[:, None] + plane[2] * t[None, :] - truth
    assert np.nanmax(np.abs(plane_err)) > 0.5  # why the default is not one plane


def test_road_reference_follows_a_parabolic_crown_through_superelevation_runoffs():
    # a crown curved across (a parabola, 2.5 % chord to each edge, 5 % at the edges) turning
    # into 5 % of superelevation over 30 m clothoids and back: straight across, the lane's
    # fit rests on its crown and reads its edges 15-25 mm deep; curved across, with the
    # cross slope turning along the window, it follows within 1.5 mm (95 %), ruts kept out
    k = lambda s: np.interp(s, [0, 40, 70, 100, 130, 200], [0, 0, 1 / 90, 1 / 90, 0, 0])  # noqa: E731
    shape = dict(vertical=(VerticalCurve(0, 10), VerticalCurve(100, 12, 80),
                           VerticalCurve(200, 11)), cross_slope_pct=2.5, crown_shape="parabolic",
                 superelevation_pct=5.0, design_radius_m=90.0, curvature=k, length_m=200)
    intact = RoadSurface(**shape)
    rutted = RoadSurface(**shape, ruts=(Rut(-2.625, (0, 200), (8, 20)),
                                        Rut(-0.875, (0, 200), (5, 10)), Rut(0.875, (0, 200), (6, 6)),
                                        Rut(2.625, (0, 200), (12, 12))))
    s, t, z, edges = _grid(rutted, 200.0, (-3.5, 0.0, 3.5))
    truth = intact.height(s[:, None], t[None, :])
    # the crown's parabola, 21.9 mm above its chord in each lane's middle
    mid = np.argmin(np.abs(t - 1.75))
    assert intact.cross_section_m(0.0, t[mid]) == pytest.approx(-0.025 * t[mid] ** 2 / 3.5)
    err = road_reference(z, s, t, edges) - truth
    assert np.percentile(np.abs(err), 95) < 0.0015
    assert np.max(np.abs(err)) < 0.010  # at the runoffs' ends, where the turn starts
    assert np.mean(road_reference(truth, s, t, edges) - truth > 0.010) == 0.0  # no false
    flat = road_reference(z, s, t, edges, across="plane") - truth
    assert np.percentile(np.abs(flat), 95) > 0.008  # why the fit is curved across


@pytest.mark.parametrize(("radius_m", "depth_mm"), [(3.5, 40.0), (3.0, 25.0)])
def test_road_reference_not_dragged_into_a_large_settlement(radius_m, depth_mm):
    # a bowl 6-7 m across fills much of a lane's 10 m window: one robust fit sinks into
    # it by several mm; the second fit, without the cells sunken_cells finds, in the
    # windows dragged 2.5 mm or more below their 30 m fit, rests on the intact pavement
    # (ruts 5-20 mm deep stay in the fit)
    intact = RoadSurface(vertical=(VerticalCurve(0, 10), VerticalCurve(100, 13, 120),
                                   VerticalCurve(200, 11)), cross_slope_pct=2.5, length_m=200)
    rutted = RoadSurface(vertical=intact.vertical, cross_slope_pct=2.5, length_m=200,
                         ruts=(Rut(-2.625, (0, 200), (8, 20)), Rut(-0.875, (0, 200), (5, 10)),
                               Rut(0.875, (0, 200), (6, 6)), Rut(2.625, (0, 200), (12, 12))),
                         depressions=(Depression(100, 0.5, radius_m, depth_mm, seed=2,
                                                 irregularity=0.35),))
    s, t, z, edges = _grid(rutted, 200.0, (-3.5, 0.0, 3.5))
    z = z + np.random.default_rng(0).normal(0, 0.003, z.shape)
    err_of = lambda ref: ref - intact.height(s[:, None], t[None, :])  # noqa: E731
    bowl = rutted.depressions[0].height(s[:, None], t[None, :]) < -0.010
    first = road_reference(z, s, t, edges)
    sank = np.mean(err_of(first)[bowl])
    assert sank < -0.003  # why a second fit is needed
    sunk = sunken_cells(z - first, s, t, depth_m=0.005)
    assert sunk[bowl].all()  # the whole deep bowl, grown by its rim
    assert sunk.mean() < 0.05  # and not the ruts: they run along the road
    ref = first
    for _ in range(2):
        sunk = sunken_cells(z - ref, s, t, depth_m=0.005)
        ref = road_reference(z, s, t, edges, exclude=sunk)
    assert np.isfinite(ref).all()
    assert abs(np.mean(err_of(ref)[bowl])) < min(0.35 * abs(sank), 0.002)
    assert np.percentile(np.abs(err_of(ref)), 95) < 0.0007  # 3 mm noise, 7 terms a window


def test_tall_cells_find_a_bus_the_road_reference_would_rest_on():
    # a bus 9 m x 2.7 m, 3.2 m tall, over most of a 3.5 m lane: the biweights (harder
    # below) carry one fit onto its roof; the top-hat finds it whatever the grade and
    # crossfall, and the fit without it rests on the road
    surface = RoadSurface(vertical=(VerticalCurve(0, 10), VerticalCurve(100, 13, 120),
                                    VerticalCurve(200, 11)), cross_slope_pct=2.5,
                          length_m=200)
    s, t, z, edges = _grid(surface, 200.0, (-3.5, 0.0, 3.5))
    road = z.copy()
    bus = (np.abs(s[:, None] - 100.0) <= 4.5) & (np.abs(t[None, :] - 1.8) <= 1.35)
    z = np.where(bus, z + 3.2, z)
    assert not tall_cells(road, s, t).any()  # a graded, crossfalling road has none
    tall = tall_cells(z, s, t)
    np.testing.assert_array_equal(tall, bus)
    fooled = road_reference(z, s, t, edges)
    assert np.nanmax(fooled - road) > 1.0  # why: the fit rests on the roof
    ref = road_reference(np.where(tall, np.nan, z), s, t, edges)
    assert np.nanmax(np.abs(ref - road)) < 0.001


def test_deformation_regions_found_measured_and_classed():
    surface = RoadSurface(vertical=(VerticalCurve(0, 0),), cross_slope_pct=0.0, length_m=60,
                          ruts=(Rut(-2.625, (0, 60), (18, 18)),),
                          depressions=(Depression(20, 1.5, 1.6, 30, irregularity=0.0),
                                       Depression(45, 1.0, 0.3, 40, kind="pothole")))
    s, t, z, edges = _grid(surface, 60.0, (-3.5, 0.0, 3.5))
    z = z + np.where((np.abs(s[:, None] - 30) < 0.3) & (np.abs(t[None, :] - 2.0) < 0.3),
                     0.015, 0.0)  # a 15 mm heave
    wheel = np.tile([-2.625, -0.875, 0.875, 2.625], (len(s), 1))
    regions = find_regions(z, s, t, threshold_m=0.010, wheel_paths=wheel)
    kinds = sorted(r.kind for r in regions)
    assert kinds == ["depression", "heave", "pothole", "rut"]
    by = {r.kind: r for r in regions}
    # the settlement (raised cosine, 30 mm, R 1.6 m): deeper than 10 mm inside
    # rho = acos(2 x 10 / 30 - 1) / pi = 0.608 R
    r10 = 1.6 * np.arccos(2 * 10 / 30 - 1) / np.pi
    assert by["depression"].area_m2 == pytest.approx(np.pi * r10 ** 2, rel=0.08)
    # its depth, the deepest mean over a 25 cm square (1 x 5 cells here): no deeper than
    # the bowl's middle, no shallower than the bowl 0.18 m (the square's corner) out from it
    assert 15 * (1 + np.cos(np.pi * np.hypot(0.125, 0.125) / 1.6)) <= \
        by["depression"].max_depth_mm <= 30.0
    assert (by["depression"].s_m, by["depression"].t_m) == pytest.approx((20.0, 1.5), abs=0.05)
    assert by["pothole"].area_m2 == pytest.approx(np.pi * 0.3 ** 2, rel=0.15)
    assert by["pothole"].max_depth_mm == pytest.approx(40.0, abs=0.01)
    assert by["pothole"].volume_m3 == pytest.approx(0.040 * np.pi * 0.09, rel=0.15)
    assert by["rut"].length_m == pytest.approx(60.0, abs=0.5)
    assert by["heave"].max_depth_mm == pytest.approx(15.0, abs=0.01)
    assert by["depression"].polygon.area == pytest.approx(by["depression"].area_m2)


def test_pothole_in_a_dip_split_out_a_small_deep_bowl_kept_whole():
    # a 40 mm pothole inside a 20 mm dip (R 2.5 m), its walls sloping over 0.2 m as a
    # cloud's cells blur them (8 mm from cell to cell across the road): the cells of the
    # two join at every depth, and only the closing tells the pothole from the dip. A
    # small deep bowl (R 1 m, 45 mm) sinks as far below the closing at its middle, but
    # slopes gently out: it stays whole
    surface = RoadSurface(vertical=(VerticalCurve(0, 0),), cross_slope_pct=0.0, length_m=60,
                          depressions=(Depression(20, 1.5, 2.5, 20, irregularity=0.0),
                                       Depression(45, -1.75, 1.0, 45, irregularity=0.0)))
    s, t, z, _ = _grid(surface, 60.0, (-3.5, 0.0, 3.5))
    r = np.hypot(s[:, None] - 20.5, t[None, :] - 1.8)
    z = z - 0.040 * np.clip((0.4 - r) / 0.2, 0.0, 1.0)
    regions = find_regions(z, s, t, threshold_m=0.010, along_road=False)
    assert sorted(r.kind for r in regions) == ["depression", "depression", "pothole"]
    hole = next(r for r in regions if r.kind == "pothole")
    # 10 mm or more below the dip out to r = 0.2 + 0.2 x 30 / 40 m
    assert hole.area_m2 == pytest.approx(np.pi * 0.35 ** 2, rel=0.15)
    assert (hole.s_m, hole.t_m) == pytest.approx((20.5, 1.8), abs=0.1)
    # 40 mm below the dip, whose depth over the pothole's flat bottom (0.58 +- 0.2 m from
    # the dip's middle) is 10 (1 + cos(pi r / 2.5)) mm
    def dip_mm(r):
        return 10 * (1 + np.cos(np.pi * r / 2.5))
    assert 40 + dip_mm(0.583) <= hole.max_depth_mm <= 40 + dip_mm(0.383) + 0.01
    dip = next(r for r in regions if r.kind == "depression" and r.s_m < 30)
    # the dip's 10 mm contour (r = R acos(0) / pi = 1.25 m) less the pothole inside it
    assert dip.area_m2 == pytest.approx(np.pi * (1.25 ** 2 - 0.35 ** 2), rel=0.08)
    assert dip.polygon.intersection(hole.polygon).area < 1e-9
    bowl = next(r for r in regions if r.s_m > 30)
    r10 = np.arccos(2 * 10 / 45 - 1) / np.pi
    assert bowl.area_m2 == pytest.approx(np.pi * r10 ** 2, rel=0.08)
    # its deepest cell centre lies 0.125 m along and 0.025 m across from its middle; the
    # deepest 25 cm square's mean lies between that cell's depth and the square's corner's
    deepest = 22.5 * (1 + np.cos(np.pi * np.hypot(0.125, 0.025)))
    assert 22.5 * (1 + np.cos(np.pi * np.hypot(0.125, 0.125))) <= bowl.max_depth_mm <= deepest


def test_region_depth_is_a_measuring_foot_not_the_deepest_noise():
    # a 30 mm settlement (R 2 m) on fine cells 12.5 x 5 cm each with 3 mm of noise: its
    # deepest cell is the deepest noise of the cells near its bottom; the mean of the
    # 2 x 5 cells of a 25 cm square has a third of a cell's noise
    surface = RoadSurface(vertical=(VerticalCurve(0, 0),), cross_slope_pct=0.0, length_m=40,
                          depressions=(Depression(20, 0.0, 2.0, 30, irregularity=0.0),))
    s = np.arange(0.0625, 40, 0.125)
    t = np.round(np.arange(-3.475, 3.5, 0.05), 3)
    z = surface.height(s[:, None], t[None, :])
    z = z + np.random.default_rng(5).normal(0, 0.003, z.shape)
    regions = find_regions(z, s, t, threshold_m=0.010, along_road=False)
    bowl = max(regions, key=lambda r: r.area_m2)
    assert bowl.max_depth_mm == pytest.approx(30.0, abs=1.5)
    raw = find_regions(z, s, t, threshold_m=0.010, along_road=False, depth_window_m=0.01)
    one_cell = max(r.max_depth_mm for r in raw)  # one cell: its deepest noise
    assert one_cell > 33.0 and one_cell - 30 > 3 * abs(bowl.max_depth_mm - 30)


def test_noisy_cells_judged_by_the_median_around_them():
    # a real street's fine cells (12.5 x 5 cm) hold 1 to 8 points, and their noise is
    # heavy-tailed and grows away from the scanner: here Student's t with 3 degrees of
    # freedom whose robust scale grows across the road from 3 to 15 mm. One by one its
    # cells cross a 10 mm threshold in clusters (about a hundred false "potholes",
    # "depressions" and heaves); judged by the median of as many cells about them as
    # their noise asks, only the 30 mm settlement (R 2 m) is left, its area and depth
    # as they are
    surface = RoadSurface(vertical=(VerticalCurve(0, 0),), cross_slope_pct=0.0, length_m=60,
                          depressions=(Depression(30, -1.5, 2.0, 30, irregularity=0.0),))
    s = np.arange(0.0625, 60, 0.125)
    t = np.round(np.arange(-3.475, 3.5, 0.05), 3)
    sigma = np.interp(t, [-3.5, 3.5], [0.003, 0.015])[None, :]
    rng = np.random.default_rng(0)
    # Student's t(3): median |x| 0.765, so its robust scale (1.4826 x the MAD) is 1.134
    z = surface.height(s[:, None], t[None, :]) + sigma / 1.134 * rng.standard_t(3, (len(s), len(t)))
    noise = cell_noise(z, s, t)
    # the robust scale of differences between cells of t(3) noise, over sqrt(2), is 1.12
    # times that of the noise itself (over eight seeds: 1.08-1.18)
    assert np.median(noise[:, :10]) == pytest.approx(1.12 * np.mean(sigma[0, :10]), rel=0.08)
    assert np.median(noise[:, -10:]) == pytest.approx(1.12 * np.mean(sigma[0, -10:]), rel=0.08)
    regions = deformation_regions(z, s, t, threshold_m=0.010)
    assert [r.kind for r in regions] == ["depression"]
    r10 = 2.0 * np.arccos(2 * 10 / 30 - 1) / np.pi
    assert regions[0].area_m2 == pytest.approx(np.pi * r10 ** 2, rel=0.1)
    assert regions[0].max_depth_mm == pytest.approx(30.0, rel=0.15)  # 6 mm noise there
    one_by_one = find_regions(z, s, t, threshold_m=0.010, along_road=False)
    assert len(one_by_one) > 50
