"""The simulated scene beyond the pavement: roadside, markings, patches, cracks, clutter,
and the sensors that see it (mobile mapping, drone, VLP-16)."""

import numpy as np
import pytest

from roadmetry.simulate.alignment import Alignment, straight
from roadmetry.simulate.lidar import LidarModel, drive
from roadmetry.simulate.objects import (
    KINDS,
    Obstacle,
    cast,
    footprint_mask,
    place,
    random_clutter,
    sample_surfaces,
    top_height,
)
from roadmetry.simulate.presets import PRESETS, random_cracks
from roadmetry.simulate.sensors import drone_cloud, mobile_mapping
from roadmetry.simulate.surface import (
    CURB,
    MARKING,
    PATCH,
    SIDEWALK,
    VERGE,
    Crack,
    Patch,
    RoadSurface,
    VerticalCurve,
    local_sum,
)
from roadmetry.simulate.truth import crack_truth

ROAD = Alignment([straight(100.0)])
LEVEL = (VerticalCurve(0.0, 0.0),)


def street(**kw):
    base = dict(vertical=LEVEL, cross_slope_pct=2.0, length_m=100.0, roadside=True,
                shoulder_m=0.3, curb_mm=150.0, sidewalk_m=2.0)
    base.update(kw)
    return RoadSurface(**base)


def test_curb_sidewalk_and_verge_heights_and_materials():
    surf = street()
    edge = 3.5 + 0.3  # the carriageway's left edge
    z_edge = -0.02 * edge  # crowned at 0, falling 2 % to the edge
    t = np.array([edge - 0.01, edge + 0.05, edge + 0.15 + 1.0, edge + 0.15 + 2.0 + 1.0])
    z = surf.height(np.full(4, 50.0), t)
    np.testing.assert_allclose(z[0], -0.02 * (edge - 0.01), atol=1e-12)
    np.testing.assert_allclose(z[1] - z_edge, 0.150, atol=1e-12)  # the curb's step
    np.testing.assert_allclose(z[2] - z_edge, 0.150 + 0.02 * 1.0, atol=1e-12)  # sidewalk
    np.testing.assert_allclose(z[3] - z_edge, 0.150 + 0.02 * 2.0 - 0.04 * 1.0, atol=1e-12)
    assert surf.material(np.full(4, 50.0), t).tolist() == [0, CURB, SIDEWALK, VERGE]
    # the right side mirrors it; without roadside the crown simply continues
    right = surf.height(np.array([50.0]), np.array([-(edge + 0.05)]))
    assert right[0] - z_edge == pytest.approx(0.150, abs=1e-12)
    plain = RoadSurface(vertical=LEVEL, cross_slope_pct=2.0, length_m=100.0)
    assert plain.height(np.array([50.0]), np.array([6.0]))[0] == pytest.approx(-0.12)
    no_curb = street(curb_mm=0.0)
    assert no_curb.height(np.array([50.0]), np.array([edge + 1.0]))[0] == \
        pytest.approx(z_edge - 0.04, abs=1e-12)


def test_raised_markings_patches_and_cracks():
    flat = dict(vertical=LEVEL, cross_slope_pct=0.0, length_m=100.0)
    surf = RoadSurface(marking_mm=2.5, patches=(Patch(10.0, 14.0, -3.0, -1.0, -6.0),),
                       cracks=(Crack(((30.0, 0.5), (31.0, 1.5)), width_mm=8.0,
                                     depth_mm=10.0),), **flat)
    s = np.array([1.0, 1.0, 4.0, 12.0, 12.0, 30.5, 30.5])
    t = np.array([3.5, 3.0, 0.0, -2.0, -0.5, 1.0, 1.0 + 0.004 * np.sqrt(2)])
    z = surf.height(s, t) * 1000
    np.testing.assert_allclose(z, [2.5, 0.0, 0.0, -6.0, 0.0, -10.0, 0.0], atol=1e-9)
    assert surf.material(s, t).tolist()[:4] == [MARKING, 0, 0, PATCH]
    assert surf.cracks[0].length_m == pytest.approx(np.sqrt(2))


def test_local_evaluation_equals_the_direct_sum():
    rng = np.random.default_rng(0)
    cracks = random_cracks(rng, [(-3.5, 0.0), (0.0, 3.5)], 100.0, alligator=1)
    s, t = rng.uniform(0, 100, 50_000), rng.uniform(-3.5, 3.5, 50_000)
    direct = sum(c.height(s, t) for c in cracks)
    local = local_sum(cracks, s, t, lambda c: (min(p[0] for p in c.points) - 0.01,
                                                max(p[0] for p in c.points) + 0.01))
    np.testing.assert_array_equal(local, direct)


def test_ray_intersections_are_exact():
    surf = RoadSurface(vertical=LEVEL, cross_slope_pct=0.0, length_m=100.0)
    world = place([Obstacle("vehicle", 50, 0, 4, 2, 1.5, heading_deg=90),  # turned across
                   Obstacle("pole", 30, 3, 0.2, 0.2, 6, shape="cylinder"),
                   Obstacle("vegetation", 70, -4, 2, 2, 2, shape="ellipsoid", lift_m=1.0),
                   Obstacle("vehicle", 80, 0, 4, 2, 1.5, pass_id=2)], surf, ROAD)
    ox = np.array([40.0, 20.0, 60.0, 30.0, 75.0])
    oy = np.array([0.0, 3.0, -4.0, 3.0, 0.0])
    oz = np.array([1.0, 1.0, 2.0, 10.0, 1.0])
    dx = np.array([1.0, 1.0, 1.0, 0.0, 1.0])
    dz = np.array([0.0, 0.0, 0.0, -1.0, 0.0])
    r, k = cast(world, ox, oy, oz, dx, 0.0, dz, pass_id=1)
    # box turned 90 deg: 1 m half-extent along x; pole side at 9.9 m; ellipsoid centre at
    # 2 m height, 1 m semi-axis; the pole's top from 10 m; the other pass's car unseen
    np.testing.assert_allclose(r[:4], [9.0, 9.9, 9.0, 4.0], atol=1e-12)
    assert k.tolist() == [0, 1, 2, 1, -1]
    r2, k2 = cast(world, ox[4:], oy[4:], oz[4:], dx[4:], 0.0, dz[4:], pass_id=2)
    assert k2.tolist() == [3] and r2[0] == pytest.approx(3.0)
    short, _ = cast(world, ox[:1], oy[:1], oz[:1], 1.0, 0.0, 0.0, max_m=5.0)
    assert np.isinf(short[0])  # beyond the ray's reach (it met the ground first)
    top, row = top_height(world, np.array([50.0, 70.0, 10.0]), np.array([0.9, -4.0, 0.0]))
    np.testing.assert_allclose(top[:2], [1.5, 3.0])
    assert np.isnan(top[2]) and row.tolist() == [0, 2, -1]


def test_sampled_obstacle_surfaces_lie_on_them():
    surf = RoadSurface(vertical=LEVEL, cross_slope_pct=0.0, length_m=100.0)
    world = place([Obstacle("vehicle", 50, 1, 4, 2, 1.5, heading_deg=30)], surf, ROAD)
    x, y, z, rows = sample_surfaces(world, 0.05, np.random.default_rng(1))
    c, s = np.cos(np.deg2rad(30)), np.sin(np.deg2rad(30))
    px, py = c * (x - 50) + s * (y - 1), -s * (x - 50) + c * (y - 1)
    on_face = (np.isclose(np.abs(px), 2.0) | np.isclose(np.abs(py), 1.0)
               | np.isclose(z, 1.5))
    assert on_face.all() and (np.abs(px) <= 2 + 1e-9).all() and (z >= 0).all()
    area = 2 * (4 + 2) * 1.5 + 4 * 2
    assert len(x) == pytest.approx(area / 0.05 ** 2, rel=0.01)
    assert footprint_mask(world, np.array([50.0, 53.0]), np.array([1.0, 1.0])).tolist() == \
        [True, False]


def test_mobile_mapping_sees_the_clutter_where_the_scenario_puts_it():
    surf = street()
    world = place([Obstacle("vehicle", 40, -2.6, 4.4, 1.8, 1.5),
                   Obstacle("pole", 60, 4.6, 0.16, 0.16, 6, shape="cylinder")], surf, ROAD)
    pts = mobile_mapping(surf, ROAD, length_m=100.0, spacing_m=0.05, noise_mm=0.0,
                         margin_m=2.0, seed=2, world=world)
    cls = pts.attrs["classification"]
    car = cls == 64
    assert car.sum() > 3000
    assert np.all(np.abs(pts.x[car] - 40) <= 2.2 + 1e-9) and pts.z[car].max() > 1.3
    ground = (cls == 11) | (cls == 2)
    under = (np.abs(pts.x - 40) < 2.1) & (np.abs(pts.y + 2.6) < 0.8)
    assert not (ground & under).any()  # nothing of the road under the car
    assert (cls == 66).sum() > 100  # the pole
    inten = pts.attrs["intensity"]
    curb = (np.abs(pts.y - 3.875) < 0.05) & ground
    lane = (np.abs(pts.y - 1.5) < 0.5) & ground
    assert np.median(inten[curb]) > 2.5 * np.median(inten[lane])  # curbs shine


def test_drone_cloud_noise_colour_and_holes():
    surf = street(curb_mm=0.0, sidewalk_m=0.0)
    world = place([Obstacle("vehicle", 50, -1.75, 4.4, 1.8, 1.5)], surf, ROAD)
    pts = drone_cloud(surf, ROAD, length_m=100.0, spacing_m=0.04, noise_mm=7.0, world=world,
                      yellow_centre=True, seed=4)
    s, t = pts.x, pts.y  # a straight road along x from the origin
    ground = pts.attrs["classification"] == 11
    plain = ground & (np.abs(s - 50) > 6)
    resid = pts.z[plain] - surf.height(s[plain], t[plain])
    assert np.std(resid) == pytest.approx(0.007, rel=0.05)
    red, green, blue = (pts.attrs[c] / 257 for c in ("red", "green", "blue"))
    edge = plain & (np.abs(t - 3.5) < 0.05)
    centre = plain & (np.abs(t) < 0.05) & (np.mod(s, 9.0) < 3.0)
    assert np.median(red[edge]) > 200 and np.median(blue[edge]) > 200  # white
    assert np.median(blue[centre]) < 80 and np.median(red[centre]) > 200  # yellow
    car = pts.attrs["classification"] == 64
    assert car.sum() > 0 and np.median(pts.z[car]) == pytest.approx(1.5, abs=0.05)
    ring = (np.abs(s - 50) < 2.2 + 0.4) & (np.abs(t + 1.75) < 0.9 + 0.4) & ~car
    density_ring = ring.sum() / (((4.4 + 0.8) * (1.8 + 0.8)) - 4.4 * 1.8)
    density_open = plain.sum() / (plain.sum() / (1 / 0.04 ** 2))
    assert density_ring < 0.35 * density_open  # holes around the vehicle


def test_vlp16_hits_walls_and_vehicles_cast_shadows():
    surf = RoadSurface(vertical=LEVEL, cross_slope_pct=0.0, length_m=200.0)
    world = place([Obstacle("wall", 100, 8.0, 60, 0.4, 6.0),
                   Obstacle("vehicle", 100, -4.0, 4.4, 1.8, 1.5)], surf,
                  Alignment([straight(200.0)]))
    model = LidarModel(noise_m=0.0, elevation_error_deg=0.0, range_error_m=0.0,
                       speed_kmh=1e-4, wander_m=0.0, lane_offset_m=0.0)
    run = drive(surf, Alignment([straight(200.0)]), model, start_m=100.0,
                end_m=100.0 + 1e-4 / 3.6 * 0.1, world=world)
    p = run.points
    cls = p.attrs["classification"]
    wall = cls == 6
    assert wall.any() and np.allclose(p.y[wall], 7.8, atol=1e-6)  # its face toward the road
    up = np.asarray(model.elevations_deg)[p.attrs["ring"]] > 0
    assert (wall & up).any()  # upward beams see the wall
    car = cls == 64
    assert car.any()
    # behind the car (seen from the sensor at y = 0) the road is in its shadow
    shadow = (np.abs(p.x - 100) < 1.0) & (p.y < -5.0) & (p.y > -8.0) & (cls == 11)
    assert not shadow.any()
    beside = (np.abs(p.x - 100) < 1.0) & (p.y > 5.0) & (p.y < 7.5) & (cls == 11)
    assert beside.any()


def test_moving_vehicles_differ_between_passes():
    rng = np.random.default_rng(5)
    surf = street()
    obs = random_clutter(surf, 100.0, rng, passes=4)
    parking = random_clutter(street(shoulder_m=2.3), 100.0, np.random.default_rng(5))
    parked = [o for o in parking if o.kind == "vehicle" and o.pass_id == 0]
    assert parked and all(3.5 < abs(o.t_m) - o.width_m / 2 and abs(o.t_m) + o.width_m / 2
                          < 3.5 + 2.3 for o in parked)  # in the parking strip
    moving = [o for o in obs if o.kind == "vehicle" and o.pass_id > 0]
    assert sorted({o.pass_id for o in moving}) == [1, 2, 3, 4]
    kinds = {o.kind for o in obs}
    assert kinds == set(KINDS)
    # parked vehicles stand outside the lanes, debris inside them
    for o in obs:
        if o.kind == "vehicle" and o.pass_id == 0:
            assert abs(o.t_m) - o.width_m / 2 > 3.5
        if o.kind == "debris":
            assert abs(o.t_m) < 3.5


def test_crack_truth_of_one_transverse_crack():
    surf = RoadSurface(vertical=LEVEL, length_m=100.0,
                       cracks=(Crack(((10.1, 0.1), (10.1, 3.4))),))
    rows = crack_truth(surf, length_m=100.0)
    left = [r for r in rows if r["lane"] == 1 and r["start_m"] == 0.0][0]
    assert left["crack_length_m"] == pytest.approx(3.3, abs=0.06)
    # a transverse crack at 10.1 m crosses the 7 cells of one 0.5 m row of a 3.5 m lane
    assert left["cracked_cells_pct"] == pytest.approx(100 * 7 / (200 * 7))
    assert all(r["crack_length_m"] == 0 for r in rows if r["lane"] == 0)


@pytest.mark.parametrize("name, length, lanes, sensor", [
    ("two-lane-shallow-ruts", 460.0, 2, "vlp16"), ("two-lane-deep-ruts", 696.0, 2, "vlp16"),
    ("six-lane-uav-settlement", 1000.0, 6, "drone"), ("rural-1km-uav", 1000.0, 2, "drone")])
def test_published_survey_presets(name, length, lanes, sensor):
    sc = PRESETS[name](0)
    assert sc.length_m == length == pytest.approx(sc.alignment.length_m)
    assert len(sc.surface.lanes) == lanes and sc.sensor == sensor
    s = np.arange(0.5, length, 1.0)
    deepest = max(np.max(np.interp(s, r.stations_m, r.depth_mm)) for r in sc.surface.ruts)
    expected = {"two-lane-shallow-ruts": 20.0, "two-lane-deep-ruts": 40.0}
    if name in expected:
        assert deepest == pytest.approx(expected[name], abs=0.5)
    if "uav" in name:
        assert len(sc.surface.depressions) >= 8
    if name == "rural-1km-uav":
        assert len(sc.surface.cracks) > 50
    assert len(sc.obstacles) > 20


def test_drone_images_draw_the_surface_cracks_dark():
    # the photo street with a 15 mm crack across its flown part: in a rendered image the
    # pixels on the crack keep 1 - 0.55 of the brightness of the pavement 4 cm beside it
    # (the grain and the sensor noise around that); without the crack, all of it
    from dataclasses import replace

    from roadmetry.simulate.imagery import CRACK_DARKNESS, plan_cameras, render
    from roadmetry.simulate.presets import photo_street_short
    from roadmetry.simulate.surface import Crack

    sc = photo_street_short(0)
    crack = Crack(((13.0, -0.3), (16.0, -0.3)), width_mm=15.0, depth_mm=5.0)
    fl = replace(sc.flight, gcp_every_m=0.0)
    cams, _, _ = plan_cameras(sc, fl)
    cam = cams[len(cams) // 2]
    s = np.linspace(13.2, 15.8, 200)
    ratios = {}
    for name, surface in (("crack", replace(sc.surface, cracks=(crack,))),
                          ("none", sc.surface)):
        scn = replace(sc, surface=surface, obstacles=())
        img, _, _ = render(scn, cam, fl, np.zeros((0, 12)), np.zeros((0, 3)), [],
                           np.random.default_rng(0))
        grey = img.astype(float).mean(axis=2)

        def at(t):
            x, y = sc.alignment.to_world(s, np.full_like(s, t))
            z = surface.height(s, np.full_like(s, t))
            uv, _ = cam.project(np.column_stack([x, y, z]))
            ok = (uv[:, 0] > 0) & (uv[:, 0] < cam.width) & (uv[:, 1] > 0) & \
                (uv[:, 1] < cam.height)
            return grey[uv[ok, 1].astype(int), uv[ok, 0].astype(int)], ok

        on, ok = at(-0.3)
        assert ok.sum() > 100
        beside = 0.5 * (at(-0.26)[0] + at(-0.34)[0])
        ratios[name] = float(np.median(on / beside))
    assert ratios["crack"] == pytest.approx(1 - CRACK_DARKNESS, abs=0.1)
    assert ratios["none"] == pytest.approx(1.0, abs=0.05)
