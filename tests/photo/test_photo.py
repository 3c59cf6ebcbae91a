# SPDX-License-Identifier: BSD-3-Clause
"""`roadmetry photo` on a rendered drone survey: the renderer's truth, the fused cloud
with the true poses against the noise-free surface, and the chain images -> photo -> run
against the same run on the true surface.

The survey: the photo-street-short preset (photo-street flown over stations 12-17 m: 3
strips of 5 nadir images, 1400 x 933 px from 15 m, 5 mm GSD, 75 % forward / 60 % side
overlap), a parked car on the right edge and two driving ones, painted targets every
1.5 m. With the true poses the vehicles are masked by the YOLOv8n of tests/data/detector
(trained on other rendered surveys, see its PROVENANCE.txt); the SfM route has no masks
(fusion's checks alone)."""


import json

import laspy
import numpy as np
import pytest
from conftest import DATA
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.photo.camera import read_cameras
from roadmetry.simulate.imagery import world_to_frame
from roadmetry.simulate.presets import photo_street_short
from roadmetry.simulate.run import write_survey
from roadmetry.simulate.score import photo_cloud, photo_ortho

PIL = pytest.importorskip("PIL.Image")
DETECTOR = DATA / "detector" / "vehicles-yolov8n.pt"


def scenario():
    return photo_street_short(0)


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    sc = scenario()
    folder = tmp_path_factory.mktemp("photo") / "sim"
    folder.mkdir()
    write_survey(sc, folder, seed=0)
    return sc, folder


@pytest.fixture(scope="module")
def photo(survey):
    sc, sim = survey
    out = sim.parent / "photo"
    r = CliRunner().invoke(app, ["photo", str(sim / "images"), "--poses",
                                 str(sim / "cameras_true.csv"), "--gcp", str(sim / "gcps.csv"),
                                 "-o", str(out), "--crs", "EPSG:28992",
                                 "--detector", f"yolo:{DETECTOR}"])
    assert r.exit_code == 0, r.output
    return out


def test_rendered_depth_is_the_surface(survey):
    sc, sim = survey
    cams = read_cameras(sim / "cameras_true.csv")
    assert len(cams) == 15
    cam = cams[7]
    depth = np.load(sim / "truth" / "depth" / f"{cam.name}.npy")
    mask = np.asarray(PIL.open(sim / "truth" / "masks" / f"{cam.name}.png")) > 0
    rng = np.random.default_rng(1)
    vv = rng.integers(0, cam.height, 400)
    uu = rng.integers(0, cam.width, 400)
    keep = ~mask[vv, uu]
    vv, uu = vv[keep], uu[keep]
    d = cam.rays(np.column_stack([uu + 0.5, vv + 0.5]))
    X = cam.C + (depth[vv, uu] / (d @ cam.R[2]))[:, None] * d
    s, t = world_to_frame(sc.alignment, sc.length_m, X[:, 0], X[:, 1])
    # the depth is the mean of a pixel's 2 x 2 samples, the renderer's heights bilinear on
    # a 1 GSD grid: exact but where the simulator's roughness steps from one 5 cm sample
    # to the next (it is sampled, not interpolated, along the road): there within 0.6 mm
    e = np.abs(X[:, 2] - sc.surface.height(s, t))
    assert np.median(e) < 1e-5
    assert e.max() < 6e-4


def test_targets_and_vehicles_where_the_truth_says(survey):
    sc, sim = survey
    import csv

    obs = list(csv.DictReader(open(sim / "gcp_observations.csv")))
    assert len(obs) >= 10
    good = seen = 0
    for o in obs:
        img = np.asarray(PIL.open(sim / "images" / f"{o['image']}.png").convert("L"), float)
        u, v = float(o["u"]), float(o["v"])
        if not (12 <= u < img.shape[1] - 12 and 12 <= v < img.shape[0] - 12):
            continue
        seen += 1
        q = [img[int(v + dv), int(u + du)] for du, dv in ((-8, -8), (8, 8), (-8, 8), (8, -8))]
        # quartered black and white: the diagonals agree, the two differ by > 100 levels
        # (unless a vehicle or its shadow lies over the target in that image)
        good += (abs(q[0] - q[1]) < 60 and abs(q[2] - q[3]) < 60
                 and abs((q[0] + q[1]) - (q[2] + q[3])) > 200)
    assert seen >= 8 and good >= 0.75 * seen
    boxes = list(csv.DictReader(open(sim / "truth" / "boxes.csv")))
    kinds = {b["kind"] for b in boxes}
    assert kinds == {"parked", "moving"}
    # GPS with metre-level noise: 1 m horizontal sigma
    gps = list(csv.DictReader(open(sim / "gps.csv")))
    cams = {c.name: c for c in read_cameras(sim / "cameras_true.csv")}
    err = [np.hypot(float(g["x"]) - cams[g["image"]].C[0], float(g["y"]) - cams[g["image"]].C[1])
           for g in gps]
    assert 0.4 < np.median(err) < 2.5


def test_trained_detector_masks_the_rendered_vehicles(survey):
    from roadmetry.photo.detect import YoloMasks
    from roadmetry.photo.train import survey_mask_scores

    _, sim = survey
    m = YoloMasks(DETECTOR, classes=("vehicle",))
    assert m.imgsz == 256  # the size it was trained at
    s = survey_mask_scores(m, [sim])
    # against the renderer's masks (bench/RESULTS.md: 96.6 %, 0.84 %, 8 of 10)
    assert s["vehicle_masked_pct"] >= 93.0, s
    assert s["road_masked_pct"] <= 1.5, s
    assert s["vehicles_seen"] == 10 and s["vehicles_found"] >= 8, s


def test_fused_cloud_with_true_poses(survey, photo):
    sc, sim = survey
    score = photo_cloud(sc, photo / "cloud.laz")
    assert score["height_rmse_mm"] <= 1.0, score
    assert abs(score["height_mean_mm"]) <= 0.3, score
    assert score["completeness_pct"] >= 85.0, score
    # where a moving car was in some views, the pavement comes from the others (98 %)
    assert score["completeness_under_moving_pct"] >= 90.0, score
    # nothing of the vehicles stands in the cloud
    assert score["raised_pct"] <= 0.01, score
    summary = json.loads((photo / "photo_summary.json").read_text())
    assert summary["masks"] == f"detector yolo:{DETECTOR}"
    import csv

    quality = {r["image"]: r for r in csv.DictReader(open(photo / "quality.csv"))}
    for name, q in quality.items():  # masked where the truth has a vehicle, only there
        truth = np.asarray(PIL.open(sim / "truth" / "masks" / name)) > 0
        assert float(q["masked_pct"]) <= 100 * truth.mean() + 3.0
        if truth.mean() > 0.05:
            assert float(q["masked_pct"]) >= 0.8 * 100 * truth.mean()
    assert summary["forward_overlap"] == pytest.approx(0.75, abs=0.03)
    assert summary["gsd_mm_median"] == pytest.approx(5.0, abs=0.1)
    las = laspy.read(photo / "cloud.laz")
    assert las.header.parse_crs().to_epsg() == 28992
    assert np.asarray(las.red).max() > 0


def test_true_orthophoto_with_the_vehicles_removed(survey, photo):
    # the orthophoto at the images' 5 mm, each pixel from the views that see it on the
    # fused surface: the pavement's true colour (its material's and the renderer's grain;
    # the images add shadows, vignetting, blur and noise) at r 0.98 (0.977 when written),
    # and under the moving cars, taken from the views where they were elsewhere, 0.94
    import rasterio

    sc, _ = survey
    with rasterio.open(photo / "orthophoto.tif") as src:
        assert src.crs.to_epsg() == 28992 and src.count == 4
        assert src.res == pytest.approx((0.005, 0.005), abs=1e-4)
    score = photo_ortho(sc, photo / "orthophoto.tif")
    assert score["seen_pct"] >= 99.0, score
    assert score["grey_r"] >= 0.95, score
    assert score["grey_mad"] <= 4.0, score  # grey levels of 255
    assert score["under_moving_pixels"] > 100_000
    assert score["under_moving_grey_r"] >= 0.9, score
    summary = json.loads((photo / "photo_summary.json").read_text())
    assert summary["orthophoto_gsd_m"] == pytest.approx(0.005, abs=1e-4)


def test_photo_refuses_bad_input(survey, tmp_path):
    sc, sim = survey
    r = CliRunner().invoke(app, ["photo", str(tmp_path), "-o", str(tmp_path / "o")])
    assert r.exit_code != 0 and "image(s)" in r.output
    bad = tmp_path / "cams.csv"
    lines = (sim / "cameras_true.csv").read_text().splitlines()
    bad.write_text("\n".join(lines[:-2]) + "\n")
    r = CliRunner().invoke(app, ["photo", str(sim / "images"), "--poses", str(bad), "-o",
                                 str(tmp_path / "o")])
    assert r.exit_code != 0 and "no pose for 2 image(s)" in r.output
    assert not (tmp_path / "o").exists()
    # two images 100 m apart: no overlap
    import shutil

    from roadmetry.photo.camera import write_cameras

    two = tmp_path / "two"
    two.mkdir()
    cams = read_cameras(sim / "cameras_true.csv")[:2]
    for c in cams:
        shutil.copy(sim / "images" / f"{c.name}.png", two)
    far = [cams[0], cams[1].with_pose(cams[1].R, cams[1].C + [100.0, 0, 0])]
    write_cameras(far, tmp_path / "far.csv")
    r = CliRunner().invoke(app, ["photo", str(two), "--poses", str(tmp_path / "far.csv"),
                                 "-o", str(tmp_path / "o")])
    assert r.exit_code != 0 and "no other image overlaps it" in r.output
    # an image of another camera (size) among them
    PIL.open(two / f"{cams[1].name}.png").resize((700, 466)).save(two / f"{cams[1].name}.png")
    write_cameras(cams, tmp_path / "near.csv")
    r = CliRunner().invoke(app, ["photo", str(two), "--poses", str(tmp_path / "near.csv"),
                                 "-o", str(tmp_path / "o")])
    assert r.exit_code != 0 and "mixed cameras" in r.output
    # a GPU asked for where torch sees none: refused before any work
    torch = pytest.importorskip("torch")
    if not torch.cuda.is_available():
        r = CliRunner().invoke(app, ["photo", str(sim / "images"), "--device", "cuda", "-o",
                                     str(tmp_path / "o")])
        assert r.exit_code == 2 and "torch sees no CUDA device" in r.output
    # ground control observations naming an image the folder does not hold
    (tmp_path / "gcp").mkdir()
    shutil.copy(sim / "gcps.csv", tmp_path / "gcp")
    (tmp_path / "gcp" / "gcp_observations.csv").write_text(
        "image,name,u,v\nIMG_9999,GCP01,10,10\n")
    pytest.importorskip("pycolmap")
    r = CliRunner().invoke(app, ["photo", str(sim / "images"), "--gcp",
                                 str(tmp_path / "gcp" / "gcps.csv"), "-o", str(tmp_path / "o")])
    assert r.exit_code != 0 and "IMG_9999" in r.output and "not in the image folder" in r.output
    assert not (tmp_path / "o").exists()
    # ground control to find in the images, the images' EXIF GPS but no CRS to put it in
    (tmp_path / "exif" / "images").mkdir(parents=True)
    for c in read_cameras(sim / "cameras_true.csv")[:3]:
        shutil.copy(sim / "images" / f"{c.name}.png", tmp_path / "exif" / "images")
    (tmp_path / "gcp" / "gcp_observations.csv").unlink()
    r = CliRunner().invoke(app, ["photo", str(tmp_path / "exif" / "images"), "--gcp",
                                 str(tmp_path / "gcp" / "gcps.csv"), "-o", str(tmp_path / "o")])
    assert r.exit_code == 2 and "told apart by the image GPS" in r.output
    assert "give --crs" in r.output and not (tmp_path / "o").exists()


def test_targets_found_in_the_rendered_images(survey):
    """The painted targets found (and told apart) in the images through cameras placed
    roughly by the image GPS, against where the renderer says their centres are."""
    import csv

    from scipy.spatial.transform import Rotation

    from roadmetry.photo.images import read_gcps, read_image
    from roadmetry.photo.mvs import grey
    from roadmetry.photo.sfm import level_on_gps, read_gps
    from roadmetry.photo.targets import observe

    sc, sim = survey
    cams = read_cameras(sim / "cameras_true.csv")
    gps = read_gps(sim / "gps.csv", [c.name for c in cams])
    # an SfM model's frame: the cameras turned, scaled and shifted anyhow
    R = Rotation.from_euler("xyz", [0.3, -0.5, 2.0]).as_matrix()
    model = [c.with_pose(c.R @ R.T, 0.37 * R @ c.C + [5.0, 6.0, 7.0]) for c in cams]
    s, Rr, t = level_on_gps(model, [gps[c.name] for c in cams])
    rough = [c.with_pose(c.R @ Rr.T, s * Rr @ c.C + t) for c in model]
    off = np.sqrt(np.mean([np.sum((a.C - b.C) ** 2) for a, b in zip(rough, cams)]))
    assert 0.1 < off < 1.5  # metres off, as the GPS leaves them
    greys = [grey(read_image(sim / "images" / f"{c.name}.png")) for c in cams]
    found, placed = observe(rough, greys, read_gcps(sim / "gcps.csv"), size_m=0.5)
    truth = {(r["image"], r["name"]): (float(r["u"]), float(r["v"]))
             for r in csv.DictReader(open(sim / "gcp_observations.csv"))}
    assert all((img, n) in truth for img, n, _, _ in found)  # no target taken for another
    err = [np.hypot(u - truth[img, n][0], v - truth[img, n][1]) for img, n, u, v in found]
    # 16 of the 20 views (a car or its shadow lies over the other four), to 0.03 px
    # typically (0.15 mm at 5 mm GSD)
    assert len(found) >= 0.75 * len(truth)
    assert np.median(err) < 0.05 and max(err) < 0.25
    assert placed is not None and len({n for _, n, _, _ in found}) == 3


@pytest.fixture(scope="module")
def photo_sfm(survey):
    """SfM with the focal length of the images' EXIF and the targets found in the images
    (the GCP file alone, without the renderer's observations beside it)."""
    import shutil

    sc, sim = survey
    out = sim.parent / "photo_sfm"
    gcp = sim.parent / "control"
    gcp.mkdir()
    shutil.copy(sim / "gcps.csv", gcp)
    r = CliRunner().invoke(app, ["photo", str(sim / "images"), "--gcp", str(gcp / "gcps.csv"),
                                 "--crs", "EPSG:28992", "-o", str(out)])
    assert r.exit_code == 0, r.output
    return out


def test_sfm_poses_georeferenced_by_ground_control(survey, photo_sfm):
    sc, sim = survey
    true = {c.name: c for c in read_cameras(sim / "cameras_true.csv")}
    got = read_cameras(photo_sfm / "cameras.csv")
    assert len(got) == len(true)  # every image registered
    err = np.array([c.C - true[c.name.rsplit(".", 1)[0]].C for c in got])
    # camera centres within 1 cm: three targets 3-5 m apart, each triangulated to 1-1.5 mm
    # in height from nadir views, tilt the model by about 0.4 mrad, 6 mm at 15 m up
    # (measured: 5.1, 6.0, 1.1 mm RMS in x, y, z); the cloud on the ground far less
    assert np.sqrt(np.mean(err ** 2)) < 0.01
    summary = json.loads((photo_sfm / "photo_summary.json").read_text())
    assert "3 ground control points" in summary["poses"]
    assert summary["sfm"]["targets"].startswith("3 of 3 found in the images")
    assert summary["sfm"]["focal_from"] == "EXIF"
    assert summary["sfm"]["focal_px"] == pytest.approx(3000.0, rel=1e-6)
    assert summary["sfm"]["pairing"] == "exhaustive"  # 15 images: under 50
    # then adjusted with the three GCPs held fixed (a similarity fits three exactly: the
    # adjustment moves little here; tests/photo/test_sfm_gcp.py shows it moving a model)
    assert summary["sfm"]["gcp_bundle"]["points"] == 3
    assert summary["sfm"]["gcp_bundle"]["termination"] == "CONVERGENCE"
    assert summary["sfm"]["gcp_bundle"]["gcp_rmse_m"] < 0.002
    sfm_seconds = summary["sfm"]["seconds"]  # the SfM's stages, within the job's poses
    assert set(sfm_seconds) == {"features", "matching", "mapping"}
    assert 0 < sum(sfm_seconds.values()) <= summary["seconds"]["poses"]
    score = photo_cloud(sc, photo_sfm / "cloud.laz")
    assert score["height_rmse_mm"] <= 3.0, score
    assert abs(score["height_mean_mm"]) <= 1.0, score
    assert score["completeness_pct"] >= 85.0, score


def _truth_cloud(sc, path, s_range, half_m=4.5, step=0.015):
    """The noise-free surface sampled every 1.5 cm (what a perfect reconstruction gives),
    less what lies under the parked car, coloured by material."""
    from roadmetry.io.base import PointChunk
    from roadmetry.simulate.objects import footprint_mask, place
    from roadmetry.simulate.sensors import RGB, write_laz

    ss, tt = np.meshgrid(np.arange(*s_range, step), np.arange(-half_m, half_m, step),
                         indexing="ij")
    s, t = ss.ravel(), tt.ravel()
    x, y = sc.alignment.to_world(s, t)
    world = place([ob for ob in sc.obstacles if ob.pass_id == 0], sc.surface, sc.alignment)
    keep = ~footprint_mask(world, x, y)
    s, t, x, y = s[keep], t[keep], x[keep], y[keep]
    rgb = np.array([RGB[int(m)] for m in sc.surface.material(s, t)], float)
    attrs = {"red": (rgb[:, 0] * 257).astype(np.uint16),
             "green": (rgb[:, 1] * 257).astype(np.uint16),
             "blue": (rgb[:, 2] * 257).astype(np.uint16),
             "intensity": (rgb.mean(axis=1) * 257).astype(np.uint16),
             "point_source_id": np.ones(len(s), np.uint16),
             "classification": np.full(len(s), 11, np.uint8)}
    write_laz(PointChunk(x, y, sc.surface.height(s, t), attrs), path, crs=None,
              offsets=(np.floor(x.min()), np.floor(y.min()), 0.0))


def _run(cloud, path, out):
    # measured the same way: the rut on each section's median profile for both (the true
    # cloud's quiet stations would otherwise take each station's own)
    r = CliRunner().invoke(app, ["run", str(cloud), "--path", str(path), "-o", str(out),
                                 "--lanes=-3.5,0,3.5", "--crs", "EPSG:28992",
                                 "--set", "profiles.station_noise_mm=0"])
    assert r.exit_code == 0, r.output
    import csv

    return (list(csv.DictReader(open(out / "sections.csv"))),
            list(csv.DictReader(open(out / "deformation_regions.csv"))))


def test_chain_images_to_rut_and_settlement_depth(survey, photo):
    # images -> photo -> run against run on the true surface, measured the same way
    sc, sim = survey
    truth = sim.parent / "truth_cloud.laz"
    _truth_cloud(sc, truth, (9.0, 20.0))
    ours, our_regions = _run(photo / "cloud.laz", photo / "path.csv", sim.parent / "run")
    ref, ref_regions = _run(truth, photo / "path.csv", sim.parent / "run_truth")
    pairs = 0
    for a, b in zip(ours, ref):
        for k in ("rut_left_mm", "rut_right_mm"):
            if a[k] and b[k]:
                # within about a millimetre (1.0 mm measured at worst on this road)
                assert float(a[k]) == pytest.approx(float(b[k]), abs=1.2), (k, a, b)
                pairs += 1
    assert pairs >= 4
    # the deepest rut the truth measures is the 12-18 mm one: ours finds it too
    assert max(float(b["rut_max_mm"] or 0) for b in ref) > 8.0

    def settlement(regions):
        deep = [r for r in regions if r["kind"] in ("depression", "settlement")]
        return max(deep, key=lambda r: float(r["max_depth_mm"]))

    a, b = settlement(our_regions), settlement(ref_regions)
    assert float(b["max_depth_mm"]) > 20.0  # the 30 mm settlement, against its reference
    assert float(a["max_depth_mm"]) == pytest.approx(float(b["max_depth_mm"]), abs=1.0)
    assert float(a["area_m2"]) == pytest.approx(float(b["area_m2"]), rel=0.2)
    # no vehicle stands in our cloud as a deformation: no heave region
    assert not [r for r in our_regions if r["kind"] == "heave"]


def _true_heights(cam, depth):
    """World heights of every pixel of ``cam`` from its rendered depth (along the axis)."""
    vv, uu = np.mgrid[0:cam.height, 0:cam.width]
    d = cam.rays(np.column_stack([uu.ravel() + 0.5, vv.ravel() + 0.5]))
    return (cam.C[2] + depth.ravel() / (d @ cam.R[2]) * d[:, 2]).reshape(depth.shape)


def test_guided_sweep_keeps_the_full_sweeps_heights(survey):
    """Coarse to fine (the default: the band at half size, then +-1.5 cm at full size)
    gives the heights of the sweep over all 64 surfaces at full size; depth maps on the
    images shrunk twice (--depth-scale 2) are coarser: noisier per pixel."""
    from roadmetry.photo import mvs
    from roadmetry.photo.images import read_image

    sc, sim = survey
    cams = read_cameras(sim / "cameras_true.csv")
    ref = 7
    nb = mvs.neighbours(cams, ref, count=4)
    imgs = {k: read_image(sim / "images" / f"{cams[k].name}.png") for k in [ref] + nb}
    truth = _true_heights(cams[ref], np.load(sim / "truth" / "depth" /
                                             f"{cams[ref].name}.npy"))
    road = np.asarray(PIL.open(sim / "truth" / "masks" / f"{cams[ref].name}.png")) == 0
    z_guess = cams[ref].C[2] - 15.0
    maps = {g: mvs.sweep(cams[ref], imgs[ref], [cams[k] for k in nb], [imgs[k] for k in nb],
                         z_guess=z_guess, guide=g) for g in (2, 1)}
    assert [len(maps[g].deltas_m) for g in (2, 1)] == [17, 64]
    err = {g: np.abs(maps[g].z - truth)[np.isfinite(maps[g].z) & road] for g in (2, 1)}
    kept = {g: np.mean(np.isfinite(maps[g].z)[road]) for g in (2, 1)}
    assert kept[1] > 0.8 and kept[2] >= kept[1] - 0.02, kept
    assert np.median(err[2]) <= 1.10 * np.median(err[1]) + 1e-5, (np.median(err[2]),
                                                                   np.median(err[1]))
    both = np.isfinite(maps[2].z) & np.isfinite(maps[1].z) & road
    assert np.median(np.abs(maps[2].z - maps[1].z)[both]) < 2e-4  # m
    # shrunk twice: each pixel the mean of a 2 x 2 block, heights against the blocks' truth
    small = mvs.scaled(cams[ref], 2)
    half = mvs.sweep(small, mvs.shrink_image(imgs[ref], 2), [mvs.scaled(cams[k], 2) for k in nb],
                     [mvs.shrink_image(imgs[k], 2) for k in nb], z_guess=z_guess)
    h, w = half.z.shape
    t2 = truth[:2 * h, :2 * w].reshape(h, 2, w, 2).mean(axis=(1, 3))
    r2 = road[:2 * h, :2 * w].reshape(h, 2, w, 2).all(axis=(1, 3))
    e2 = np.abs(half.z - t2)[np.isfinite(half.z) & r2]
    assert np.mean(np.isfinite(half.z)[r2]) > 0.8
    assert 1.3 * np.median(err[1]) < np.median(e2) < 3.0 * np.median(err[1])


def test_torch_sweep_is_the_numba_sweep(survey):
    """The torch backend (here on the CPU; on a GPU with --device cuda) computes the same
    depth map as the numba one: same pixels kept, heights alike to hundredths of a mm
    (float32 box sums against float64 ones move a few winners by a fraction of a plane)."""
    pytest.importorskip("torch")
    from roadmetry.photo import mvs
    from roadmetry.photo.images import read_image

    sc, sim = survey
    cams = read_cameras(sim / "cameras_true.csv")
    ref = 7
    nb = mvs.neighbours(cams, ref, count=4)
    small = [mvs.scaled(c, 2) for c in cams]  # 700 x 466: a quarter of the work

    def img(k):
        return mvs.shrink(mvs.grey(read_image(sim / "images" / f"{cams[k].name}.png")), 2)

    maps = {be: mvs.sweep(small[ref], img(ref), [small[k] for k in nb], [img(k) for k in nb],
                          z_guess=cams[ref].C[2] - 15.0, backend=be)
            for be in ("numba", "torch")}
    a, b = maps["numba"].z, maps["torch"].z
    assert np.isfinite(a).mean() > 0.85
    assert np.mean(np.isfinite(a) != np.isfinite(b)) < 1e-3
    both = np.isfinite(a) & np.isfinite(b)
    dz = np.abs(a - b)[both]
    assert np.median(dz) < 2e-5 and np.percentile(dz, 99) < 3e-4  # m
    from roadmetry.errors import ConfigError

    with pytest.raises(ConfigError, match="numba backend runs on the CPU"):
        mvs.sweep(small[ref], img(ref), [small[nb[0]]], [img(nb[0])], z_guess=0.0,
                  device="cuda")


def test_depth_maps_on_a_cluster_are_those_of_one_process(survey, tmp_path):
    """`photo --workers 2`: every depth map a Dask task whose worker reads its images
    itself; the fused cloud and the quality rows are those of one process."""
    import shutil

    import laspy

    pytest.importorskip("distributed")
    sc, sim = survey
    images = tmp_path / "images"
    images.mkdir()
    for f in sorted((sim / "images").glob("*.png"))[:6]:
        shutil.copy(f, images / f.name)
    args = ["photo", str(images), "--poses", str(sim / "cameras_true.csv"), "--gcp",
            str(sim / "gcps.csv"), "--crs", "EPSG:28992", "--depth-scale", "4"]
    one = CliRunner().invoke(app, args + ["-o", str(tmp_path / "one")])
    assert one.exit_code == 0, one.output
    two = CliRunner().invoke(app, args + ["-o", str(tmp_path / "two"), "--workers", "2"])
    assert two.exit_code == 0, two.output
    a, b = laspy.read(tmp_path / "one" / "cloud.laz"), laspy.read(tmp_path / "two" / "cloud.laz")
    assert len(a.points) > 10_000
    for dim in ("X", "Y", "Z", "red", "green", "blue"):
        np.testing.assert_array_equal(np.asarray(a[dim]), np.asarray(b[dim]))
    assert (tmp_path / "one" / "quality.csv").read_text() == \
        (tmp_path / "two" / "quality.csv").read_text()
