# SPDX-License-Identifier: BSD-3-Clause
"""Flight planning against the studies' published figures, the camera model, and the
plane-sweep kernels on exact cases."""

import numpy as np
import pytest
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.errors import ConfigError, InputError
from roadmetry.photo import mvs
from roadmetry.photo.camera import (
    Camera,
    look_down,
    quaternion_of,
    read_cameras,
    rotation_of,
    write_cameras,
)
from roadmetry.photo.flight import (
    check_survey,
    distance_for_gsd_m,
    gsd_mm,
    pixel_size_mm,
    plan_flight,
)


def test_sfm_study_eq2_object_distance():
    # the SfM study's Table 2 camera (13.2 mm over 5568 px) with the focal length it used
    # (28 mm, the 35 mm equivalent) for a 1 mm GSD: "an object distance of 11.81 m"
    px = pixel_size_mm(13.2, 5568)
    assert distance_for_gsd_m(1.0, 28.0, px) == pytest.approx(11.81, abs=0.005)
    assert gsd_mm(11.81, 28.0, px) == pytest.approx(1.0, abs=0.001)


def test_drone_study_table1_ground_resolution():
    # the drone study's Table 1: 5472 x 3648 px, 2.4 um pixels (1 in. sensor, 13.2 x 8.8
    # mm), 8.8 mm lens, 15 m flight height: "ground resolution 0.4 cm/pix"
    p = plan_flight(sensor_mm=(13.2, 8.8), image_px=(5472, 3648), focal_mm=8.8,
                    height_m=15.0, overlap=0.75, sidelap=0.75, road_width_m=25.0,
                    speed_m_s=2.0)
    assert round(p.gsd_mm / 10, 1) == 0.4
    assert p.gsd_mm == pytest.approx(15000 * 13.2 / 5472 / 8.8, rel=1e-12)
    assert p.footprint_across_m == pytest.approx(5472 * p.gsd_mm / 1000, rel=1e-12)
    assert p.footprint_along_m == pytest.approx(3648 * p.gsd_mm / 1000, rel=1e-12)
    assert p.spacing_m == pytest.approx(0.25 * p.footprint_along_m, rel=1e-12)
    assert p.interval_s == pytest.approx(p.spacing_m / 2.0, rel=1e-12)
    # 25 m of road, 22.5 m across a strip, strips 5.63 m apart: 2 strips
    assert p.strips == 2
    assert p.minutes_per_km == pytest.approx(2 * 1000 / 2.0 / 60, rel=1e-12)
    assert p.images_per_km == 2 * (int(np.ceil(1000 / p.spacing_m)) + 1)


def test_plan_flight_refuses_bad_input():
    with pytest.raises(ConfigError, match="either the GSD"):
        plan_flight(sensor_mm=(13.2, 8.8), image_px=(5472, 3648), focal_mm=8.8)
    with pytest.raises(ConfigError, match="shares"):
        plan_flight(sensor_mm=(13.2, 8.8), image_px=(5472, 3648), focal_mm=8.8, gsd=4,
                    overlap=75)
    with pytest.raises(ConfigError, match="non-square"):
        plan_flight(sensor_mm=(13.2, 13.2), image_px=(5472, 3648), focal_mm=8.8, gsd=4)


def _strip(n, spacing, height=15.0, f=1000.0, y=0.0):
    base = Camera(1000, 750, f, f, 500, 375)
    return [base.with_pose(look_down(np.pi), [0.0, y + k * spacing, height]) for k in
            range(n)]


def test_check_survey_measures_overlap_and_gsd():
    # footprint along the flight (image height): 750 px * 15 mm = 11.25 m; exposures
    # 2.8125 m apart overlap by exactly 75 %
    cams = _strip(5, 2.8125)
    r = check_survey(cams, 0.0)
    assert r["gsd_mm_median"] == pytest.approx(15.0, rel=1e-9)
    assert r["forward_overlap"] == pytest.approx(0.75, abs=1e-9)
    # a second strip 15 m * 1000 px / 1000 * 0.4 = 6 m to the side: 60 % side overlap
    side = [c.with_pose(c.R, c.C + [6.0, 0, 0]) for c in cams]
    r = check_survey(cams + side, 0.0, strips=[0] * 5 + [1] * 5)
    assert r["side_overlap"] == pytest.approx(0.60, abs=1e-9)
    assert r["strips"] == 2


def test_camera_projection_round_trip(rng):
    c = Camera(800, 600, 1200.0, 1190.0, 401.0, 299.0, k1=-0.05, k2=0.01).with_pose(
        look_down(0.3, np.deg2rad(20)), [10.0, 20.0, 30.0])
    uv = rng.uniform([0, 0], [800, 600], (200, 2))
    X = c.ground_points(uv, 1.5)
    back, depth = c.project(X)
    np.testing.assert_allclose(back, uv, atol=1e-6)
    assert (depth > 0).all()
    np.testing.assert_allclose(X[:, 2], 1.5, atol=1e-12)


def test_quaternions_and_camera_file_round_trip(tmp_path):
    R = look_down(1.1, 0.2)
    np.testing.assert_allclose(rotation_of(*quaternion_of(R)), R, atol=1e-12)
    cams = [c.with_pose(look_down(k), [k, 2 * k, 15.0], name=f"IMG_{k}.png")
            for k, c in enumerate(_strip(3, 1.0))]
    write_cameras(cams, tmp_path / "cameras.csv")
    back = read_cameras(tmp_path / "cameras.csv")
    for a, b in zip(cams, back):
        np.testing.assert_allclose(b.R, a.R, atol=1e-8)
        np.testing.assert_allclose(b.C, a.C, atol=1e-6)
        assert (b.width, b.height, b.name) == (a.width, a.height, a.name)
    (tmp_path / "bad.csv").write_text("image,x\nA,1\n")
    with pytest.raises(InputError, match="columns"):
        read_cameras(tmp_path / "bad.csv")


def test_window_sums_and_best_of_are_exact(rng):
    a = rng.normal(size=(2, 13, 17)).astype(np.float32)
    out = np.empty_like(a)
    mvs.window_means(a, 2, out)
    for c in range(2):
        for i in (0, 6, 12):
            for j in (0, 8, 16):
                win = a[c, max(0, i - 2):i + 3, max(0, j - 2):j + 3]
                assert out[c, i, j] == pytest.approx(win.mean(), abs=1e-5)
    s = rng.random((5, 7, 9)).astype(np.float32)
    best = np.empty((7, 9), np.float32)
    mvs.mean_of_best(s, 2, best)
    np.testing.assert_allclose(best, np.sort(s, axis=0)[-2:].mean(axis=0), atol=1e-6)


def test_shrunk_image_mask_and_camera_agree():
    # 5 x 7 px shrunk twice: the last row and column dropped, each pixel its block's mean
    img = np.arange(35, dtype=np.uint8).reshape(5, 7)
    small = mvs.shrink_image(img, 2)
    assert small.shape == (2, 3) and small.dtype == np.uint8
    assert small[1, 2] == round(np.mean([18, 19, 25, 26]))  # rows 2-3, columns 4-5
    rgb = np.stack([img, 2 * img, img], axis=-1).astype(np.float32)
    assert mvs.shrink_image(rgb, 2)[0, 1, 1] == pytest.approx(2 * np.mean([2, 3, 9, 10]))
    mask = np.zeros((5, 7), bool)
    mask[3, 5] = True  # one pixel of the block at row 1, column 2
    assert mvs.shrink_mask(mask, 2).tolist() == [[False] * 3, [False, False, True]]
    # a ground point seen by the camera at pixel (u, v) is at (u / 2, v / 2) in its shrunk
    # image's camera (pixel centres at .5 both)
    cam = _strip(1, 1.0)[0]
    X = cam.ground_points(np.array([[123.5, 456.5], [0.5, 0.5]]), 0.0)
    uv, _ = mvs.scaled(cam, 2).project(X)
    np.testing.assert_allclose(uv, [[61.75, 228.25], [0.25, 0.25]], atol=1e-9)


def test_sweep_finds_a_textured_plane_exactly(rng):
    # two cameras over a textured level plane at z = 0.037 m: images made by projecting
    # the same texture (2 x 2 samples a pixel, as the renderer does), the sweep must put
    # the plane there to a fraction of its 5 mm step
    from roadmetry.simulate.imagery import grain

    cams = _strip(2, 1.5, height=10.0, f=2000.0)  # 5 mm GSD, 60 % overlap
    z0 = 0.037
    imgs = []
    for c in cams:
        vv, uu = np.mgrid[0:1500, 0:2000] / 2 + 0.25
        X = c.ground_points(np.column_stack([uu.ravel(), vv.ravel()]), z0)
        g = grain(X[:, 0], X[:, 1], 0.005, 3) * 100
        imgs.append(g.reshape(750, 2, 1000, 2).mean(axis=(1, 3)).astype(np.float32))
    for guide in (2, 1):  # coarse to fine (the default), then all 41 surfaces at full size
        dm = mvs.sweep(cams[0], imgs[0], [cams[1]], [imgs[1]], base=(0.0, 0.0, 0.0),
                       band_m=0.1, planes=41, best_of=1, guide=guide)
        ok = np.isfinite(dm.z)
        assert ok.mean() > 0.5  # the share of the image the neighbour sees
        assert np.median(np.abs(dm.z[ok] - z0)) < 0.0015  # steps are 5 mm
        assert abs(np.mean(dm.z[ok]) - z0) < 0.001
        # guided: the full-size band is +-15 mm around the half-size heights, 5 mm apart
        assert len(dm.deltas_m) == (7 if guide == 2 else 41)


def test_plan_flight_cli():
    r = CliRunner().invoke(app, ["plan-flight", "--sensor-mm", "13.2", "8.8", "--image-px",
                                 "5472", "3648", "--focal-mm", "8.8", "--height-m", "15"])
    assert r.exit_code == 0, r.output
    assert "4.11" in r.output
    r = CliRunner().invoke(app, ["plan-flight", "--sensor-mm", "13.2", "8.8", "--image-px",
                                 "5472", "3648", "--focal-mm", "8.8"])
    assert r.exit_code != 0
    assert "either the GSD" in r.output


def test_user_masks_are_read_by_image_name(tmp_path):
    from PIL import Image

    from roadmetry.photo.detect import FolderMasks

    m = np.zeros((30, 40), np.uint8)
    m[5:10, 20:25] = 255
    Image.fromarray(m).save(tmp_path / "IMG_0001.png")
    read_mask = FolderMasks(tmp_path)
    got = read_mask("IMG_0001.jpg", np.zeros((30, 40, 3)))  # by the image's stem
    assert got.sum() == 25 and got[7, 22]
    assert read_mask("IMG_0002.jpg", np.zeros((30, 40, 3))) is None
    with pytest.raises(InputError, match="masks must match their images"):
        read_mask("IMG_0001.png", np.zeros((31, 40, 3)))
    with pytest.raises(InputError, match="not a folder"):
        FolderMasks(tmp_path / "IMG_0001.png")


def test_strips_and_path_from_a_lawnmower_flight():
    from roadmetry.photo.job import road_path, strips_of

    base = Camera(1000, 750, 1000.0, 1000.0, 500, 375)
    cams = []
    for k, y in enumerate((-2.0, 0.0, 2.0)):  # three strips along x, flown back and forth
        xs = np.arange(0.0, 10.1, 1.0)
        for x in (xs if k % 2 == 0 else xs[::-1]):
            cams.append(base.with_pose(look_down(np.pi / 2), [x, y, 15.0]))
    strips = strips_of(cams)
    np.testing.assert_array_equal(strips, np.repeat([0, 1, 2], 11))
    line = road_path(cams, strips, extend_m=1.5)
    # the middle strip (flown backwards), carried on 1.5 m past each end, every metre
    np.testing.assert_allclose(line[:, 1], 0.0, atol=1e-12)
    assert line[0, 0] == pytest.approx(11.5) and line[-1, 0] == pytest.approx(-1.5)
    assert np.allclose(np.hypot(*np.diff(line, axis=0).T)[:-1], 1.0)


def test_image_positions_match_images_named_without_extension(tmp_path):
    from roadmetry.photo.sfm import read_gps

    (tmp_path / "gps.csv").write_text("image,x,y,z\nIMG_0001,1,2,3\nIMG_0002.png,4,5,6\n"
                                      "OTHER,7,8,9\n")
    got = read_gps(tmp_path / "gps.csv", ["IMG_0001.png", "IMG_0002.png"])
    assert sorted(got) == ["IMG_0001.png", "IMG_0002.png"]
    assert got["IMG_0001.png"].tolist() == [1.0, 2.0, 3.0]
    assert sorted(read_gps(tmp_path / "gps.csv")) == ["IMG_0001", "IMG_0002.png", "OTHER"]


def test_feature_masks_for_colmap_one_per_image(tmp_path):
    from PIL import Image

    from roadmetry.photo.sfm import write_masks

    m = np.zeros((6, 8), bool)
    m[1:3, 2:5] = True
    write_masks(tmp_path / "masks", ["a.png", "b.jpg"], [m, None])
    a = np.asarray(Image.open(tmp_path / "masks" / "a.png.png"))
    b = np.asarray(Image.open(tmp_path / "masks" / "b.jpg.png"))
    # COLMAP takes no feature where the mask is 0; an image without a mask file is skipped
    assert (a == 0).sum() == 6 and (a[1:3, 2:5] == 0).all() and (a[~m] == 255).all()
    assert (b == 255).all() and b.shape == (6, 8)


def test_orthophoto_is_the_ground_colour_where_each_view_is_masked_in_part(tmp_path):
    # two cameras over a ramp z = 0.05 x (not a plane at the fit's level: each pixel is
    # lifted onto the surface model before it is projected), each image the ground's
    # colour f(x, y) where its pixels' rays meet the ramp; the first image's left half
    # masked, the second's right half: every orthophoto pixel seen by one view at least
    import rasterio

    from roadmetry.photo.ortho import surface_model, write_orthophoto

    def f(x, y):
        return np.stack([100 + 60 * np.sin(2 * np.pi * x / 0.8), 120 + 50 * np.cos(
            2 * np.pi * y / 0.6), np.full_like(x, 90.0)], axis=-1)

    cams, imgs, masks = [], [], []
    for k, cx in enumerate((1.5, 2.5)):
        cam = Camera(400, 300, 500.0, 500.0, 200.0, 150.0).with_pose(look_down(0.0),
                                                                    [cx, 1.5, 5.0])
        uu, vv = np.meshgrid(np.arange(400) + 0.5, np.arange(300) + 0.5)
        d = cam.rays(np.column_stack([uu.ravel(), vv.ravel()]))
        lam = -cam.C[2] / (d[:, 2] - 0.05 * d[:, 0]) + 0.05 * cam.C[0] / (d[:, 2] - 0.05 * d[:, 0])
        X = cam.C + lam[:, None] * d
        np.testing.assert_allclose(X[:, 2], 0.05 * X[:, 0], atol=1e-9)
        imgs.append(np.clip(f(X[:, 0], X[:, 1]), 0, 255).reshape(300, 400, 3).round()
                    .astype(np.uint8))
        m = np.zeros((300, 400), bool)
        m[:, :200] = k == 0  # the first camera's left half, the second's right half
        m[:, 200:] = k == 1
        masks.append(m)
        cams.append(cam)
    gx, gy = np.meshgrid(np.arange(1.0, 3.0, 0.01), np.arange(0.8, 2.2, 0.01))
    xyz = np.column_stack([gx.ravel(), gy.ravel(), 0.05 * gx.ravel()])
    z, x0, y0 = surface_model(xyz, 0.05, fill_m=0.1)
    assert np.nanmax(np.abs(z - 0.05 * (x0 + 0.05 * (np.arange(z.shape[0])[:, None] + 0.5)
                                        - 0.0025))) < 0.003
    out = tmp_path / "ortho.tif"
    info = write_orthophoto(out, xyz, cams, imgs, masks, gsd_m=0.01, cell_m=0.05,
                            fill_m=0.1, crs="EPSG:28992", tile_px=64)
    with rasterio.open(out) as src:
        bands = src.read().astype(float)
        tr = src.transform
    h, w = bands.shape[1:]
    cols, rows = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    x, y = tr.c + cols * tr.a, tr.f + rows * tr.e
    seen = bands[3] > 0
    inner = seen & (x > 1.1) & (x < 2.9) & (y > 0.9) & (y < 2.1)
    assert inner.sum() > 0.9 * ((x > 1.1) & (x < 2.9) & (y > 0.9) & (y < 2.1)).sum()
    err = np.abs(np.moveaxis(bands[:3], 0, -1) - f(x, y))[inner]
    assert np.median(err) < 1.0 and np.percentile(err, 99) < 4.0  # interpolation, rounding
    assert info["orthophoto_px"] == [w, h]
