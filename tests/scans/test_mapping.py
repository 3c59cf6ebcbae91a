# SPDX-License-Identifier: BSD-3-Clause
"""`roadmetry map`: raw car-roof LiDAR scans to a ground-only map and trajectory.

Analytic parts (the similarity fit, the ground filters on synthetic scenes) and the
simulator's raw VLP-16 scans of a 60 m street, two round trips, with an RTK-like GNSS track
(2 cm across, 3 cm in height) and the simulator's own noisy poses withheld: the
trajectory, the ground map and the full chain to rut depth against the simulator's truth."""

import json

import laspy
import numpy as np
import pytest
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.config import load_config
from roadmetry.errors import InputError
from roadmetry.geometry import umeyama
from roadmetry.scans import Track
from roadmetry.scans.ground import above_road, csf_ground, ray_ground, sensor_height
from roadmetry.scans.mapping import PassMap, georeference

pytest.importorskip("kiss_icp")

from conftest import DATA  # noqa: E402

STREET = DATA / "scenarios" / "mapping-street.yaml"


def test_umeyama_recovers_a_similarity(rng):
    src = rng.normal(0, 10, (50, 3))
    angle = np.deg2rad(30)
    rot = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0],
                    [0, 0, 1]])
    dst = 1.01 * src @ rot.T + [5.0, -3.0, 2.0]
    s, r, t = umeyama(src, dst)
    assert s == pytest.approx(1.01, abs=1e-12)
    np.testing.assert_allclose(r, rot, atol=1e-12)
    np.testing.assert_allclose(t, [5.0, -3.0, 2.0], atol=1e-10)


def test_georeference_removes_scale_heading_and_drift(rng):
    # the truth: 100 m along x at 0.5 m a scan, the road rising 1 %
    n = 200
    truth = np.column_stack([np.arange(n) * 0.5, np.zeros(n), np.arange(n) * 0.005])
    # the odometry: 1 % short, turned by 2 degrees, climbing 0.3 degrees too steeply
    a = np.deg2rad(2.0)
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    odo = (0.99 * truth) @ rz.T
    odo[:, 2] += np.arange(n) * 0.5 * np.tan(np.deg2rad(0.3))
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, 3] = odo
    stamps = np.arange(n) * 0.1
    pm = PassMap("odo", stamps, poses, [None] * n)
    fixes = truth + rng.normal(0, 1, (n, 3)) * [0.02, 0.02, 0.03]
    out = georeference(pm, Track(stamps, fixes), load_config().mapping)
    err = out.positions - truth
    assert out.georef["scale"] == pytest.approx(1 / 0.99, abs=2e-3)
    assert np.abs(err[5:-5]).max() < 0.03  # within the fixes' noise
    # what is left to the fixes is their own noise (4.1 cm in 3D)
    assert out.georef["rms_m"] < 0.045 and out.georef["largest_window_rotation_deg"] > 0.2


def test_track_files(tmp_path):
    from roadmetry.scans.mapping import read_track

    t = np.arange(5) * 0.1
    xyz = np.column_stack([t * 5, t, np.full(5, 2.0)])
    np.savetxt(tmp_path / "fixes.txt", np.column_stack([t, xyz]))
    (tmp_path / "kitti").mkdir()
    kitti = np.zeros((5, 12))
    kitti[:, [0, 5, 10]] = 1.0
    kitti[:, [3, 7, 11]] = xyz
    np.savetxt(tmp_path / "kitti" / "poses.txt", kitti)
    with pytest.raises(InputError, match=r"poses.txt: KITTI poses carry no times; put"):
        read_track(tmp_path / "kitti" / "poses.txt")
    np.savetxt(tmp_path / "kitti" / "times.txt", t + 100.0)
    a = read_track(tmp_path / "fixes.txt", time_offset_s=100.0)
    b = read_track(tmp_path / "kitti" / "poses.txt")
    np.testing.assert_allclose(a.time_s, b.time_s)
    np.testing.assert_allclose(a.xyz, b.xyz)
    (tmp_path / "bad.txt").write_text("1 2 3\n4 5 6\n")
    with pytest.raises(InputError, match="3 values a line"):
        read_track(tmp_path / "bad.txt")


def _flat_scan(height=1.9, *, wall_at=None, box=None):
    # a VLP-16 revolution over flat ground, optionally a wall across x = wall_at and a box
    az = np.deg2rad(np.arange(0, 360, 0.2))
    pts, label = [], []
    for el in np.deg2rad(np.arange(-15, 16, 2)):
        d = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az),
                             np.full(az.shape, np.sin(el))])
        r = np.full(len(d), np.inf)
        lab = np.zeros(len(d), dtype=int)
        down = d[:, 2] < 0
        r[down] = height / -d[down, 2]
        if wall_at is not None:
            rw = np.where(d[:, 0] > 0, wall_at / np.maximum(d[:, 0], 1e-9), np.inf)
            hit = rw < r
            r[hit], lab[hit] = rw[hit], 1
        if box is not None:  # an axis-aligned box (x0, x1, y0, y1, top) on the ground
            x0, x1, y0, y1, top = box
            with np.errstate(divide="ignore", invalid="ignore"):
                t1 = np.where(d[:, 0] != 0, (np.array(x0) - 0) / d[:, 0], np.inf)
            p = t1[:, None] * d
            inside = (t1 > 0) & (p[:, 1] >= y0) & (p[:, 1] <= y1) & (p[:, 2] >= -height) \
                & (p[:, 2] <= -height + top)
            hit = inside & (t1 < r)
            r[hit], lab[hit] = t1[hit], 2
        ok = np.isfinite(r) & (r < 100)
        pts.append(d[ok] * r[ok, None])
        label.append(lab[ok])
    return np.concatenate(pts), np.concatenate(label)


def test_ray_filter_on_flat_ground_with_a_wall_and_a_car():
    xyz, label = _flat_scan(wall_at=25.0, box=(12.0, 16.5, -1.0, 1.0, 1.5))
    assert sensor_height(xyz) == pytest.approx(1.9, abs=1e-6)
    g = ray_ground(xyz, height_m=1.9)
    lost = (label == 0) & ~g
    assert lost.mean() < 0.005
    # the only ground points taken are the objects' feet, 0.2 m before the wall or the car
    x = xyz[lost, 0]
    assert np.all(((x > 24.75) & (x < 25.0)) | ((x > 11.75) & (x < 12.0)))
    assert not g[label == 1].any() and not g[label == 2].any()


def test_cloth_filter_and_what_stands_on_the_road(rng):
    pytest.importorskip("CSF")
    n = 40000
    xy = rng.uniform(0, 40, (n, 2))
    z = 0.01 * xy[:, 0] + rng.normal(0, 0.005, n)  # a 1 % grade
    car = (xy[:, 0] > 10) & (xy[:, 0] < 14.5) & (xy[:, 1] > 5) & (xy[:, 1] < 7)
    z[car] += rng.uniform(0.3, 1.5, car.sum())
    g = csf_ground(np.column_stack([xy, z]), cloth_resolution_m=0.5, class_threshold_m=0.2)
    assert g[~car].mean() > 0.99 and g[car].mean() < 0.01
    # above_road: what a filter left standing (a box 0.5 m square, 0.12-0.4 m tall, among
    # the ground points) against the local surface in road-frame cells
    box = (xy[:, 0] > 20) & (xy[:, 0] < 20.5) & (xy[:, 1] > 20) & (xy[:, 1] < 20.5)
    z2 = 0.01 * xy[:, 0] + rng.normal(0, 0.005, n)
    z2[box] += rng.uniform(0.12, 0.4, box.sum())
    standing = above_road(xy[:, 0], xy[:, 1], z2, cell_m=0.5, object_height_m=0.1)
    assert standing[box].all() and not standing[~box].any()


def test_a_recording_without_motion_is_refused(tmp_path):
    xyz, _ = _flat_scan(wall_at=20.0)
    scans = tmp_path / "scans"
    scans.mkdir()
    for k in range(20):
        np.column_stack([xyz, np.ones(len(xyz))]).astype(np.float32).tofile(
            scans / f"{k:06d}.bin")
    result = CliRunner().invoke(app, ["map", str(scans), "-o", str(tmp_path / "out")])
    assert result.exit_code == 2 and "show no motion" in result.stderr
    assert not (tmp_path / "out").exists()


def test_the_static_vlp16_bag_is_refused(tmp_path):
    """The real VLP-16 bag was recorded standing in a room: 3 cm in 0.3 s is no drive."""
    result = CliRunner().invoke(app, ["map", str(DATA / "vlp16" / "rosbag2_vlp16"), "-o",
                                      str(tmp_path / "m")])
    assert result.exit_code == 2 and "show no motion (0.0" in result.stderr
    assert not (tmp_path / "m").exists()


# ---- the simulated street ---------------------------------------------------------


@pytest.fixture(scope="module")
def street(tmp_path_factory):
    """The street simulated with raw scans (each pass in its own folder) and mapped with the
    GNSS tracks and the IMU records given; the map written as `roadmetry map` writes it and
    run by `roadmetry run`. Also returns each mapped point's label (what the beam hit) and
    ground mask."""
    from roadmetry.scans.job import map_inputs, write_outputs
    from roadmetry.simulate.presets import from_yaml
    from roadmetry.simulate.run import write_survey

    folder = tmp_path_factory.mktemp("street")
    sc = from_yaml(STREET)
    sim = folder / "sim"
    sim.mkdir()
    write_survey(sc, sim, seed=0, raw_scans=True)
    gnss = sorted((sim / "trajectories").glob("pass*_gnss.txt"))
    imu = sorted((sim / "trajectories").glob("pass*_imu.txt"))
    cfg = load_config()
    result, masks, track = map_inputs([sim / "scans"], cfg, gnss=gnss, imu=imu)
    write_outputs(result, masks, track, folder / "map", cfg)
    labels = np.concatenate([s.label for pm in result.passes for s in pm.scans])
    ground = np.concatenate([m for mk in masks for m in mk])
    run = CliRunner().invoke(app, ["run", str(folder / "map" / "ground.laz"), "--path",
                                   str(folder / "map" / "trajectory.tum"), "-o",
                                   str(folder / "run"), "--set", "report.html=false"])
    assert run.exit_code == 0, run.output
    return sc, sim, folder / "map", folder / "run", (labels, ground)


def test_street_outputs(street):
    sc, sim, out, _, _ = street
    for name in ("ground.laz", "nonground.laz", "trajectory.tum", "quality.csv",
                 "map_summary.json", "config.yaml", "passes/pass4.tum"):
        assert (out / name).exists(), name
    las = laspy.read(out / "ground.laz")
    assert set(np.unique(las.point_source_id)) == {1, 2, 3, 4}
    assert {"ring", "range_m"} <= set(las.point_format.extra_dimension_names)
    assert np.all(np.asarray(las.range_m) >= 1.5) and np.asarray(las.ring).max() <= 15
    assert las.header.parse_crs() is None  # the GNSS files carry no CRS
    summary = json.loads((out / "map_summary.json").read_text())
    assert len(summary["passes"]) == 4 and summary["ground_filter"] == "ray"
    for row in summary["passes"]:
        # the fixes carry 4.1 cm of noise (3D); the rest is the odometry within 0.3 s
        assert row["scans"] == 108 and row["gnss_rms_m"] < 0.07
        # the IMU levelled the odometry's pitch drift (1.5-2.9 degrees on these passes)
        assert row["imu_levelling_deg"] > 0.5
    assert all(p["velocity"] == "gnss" for p in summary["imu"])


def test_street_trajectory_within_half_a_percent(street):
    from roadmetry.simulate.score import trajectory_error

    _, sim, out, _, _ = street
    for k in range(1, 5):
        err, travelled = trajectory_error(sim, out / "passes" / f"pass{k}.tum", k)
        assert travelled == pytest.approx(59.6, abs=1.0)
        assert err / travelled < 0.005, k


def test_street_ground_map_heights(street):
    sc, sim, out, _, _ = street
    from roadmetry.simulate.score import ground_heights

    dz, cells = ground_heights(sc, sim, out / "ground.laz")
    assert len(cells) > 1300
    # measured: 0.92 cm RMS of the 0.5 m cell means, the points 1.4 cm (without the IMU 1.1
    # and 1.6 cm; placed by the true poses the simulated sensor's points are 1.25 cm; the
    # simulator's own georeferenced cloud, with its 2 cm pose errors, 1.8 cm)
    assert np.sqrt(np.mean(cells ** 2)) < 0.015
    assert np.sqrt(np.mean(dz ** 2)) < 0.02 and abs(np.median(dz)) < 0.012


def test_street_ground_filter_removes_what_stands(street):
    labels, ground = street[4]
    kept = {c: ground[labels == c].mean() for c in (11, 64, 65, 6)}
    assert (labels == 64).sum() > 500_000 and (labels == 6).sum() > 5_000_000
    assert kept[11] >= 0.98  # the road (asphalt, markings)
    for c in (64, 65, 6):  # vehicles, pedestrians, walls: 99 % removed
        assert kept[c] <= 0.01, c


def test_run_maps_raw_scans_first(street, tmp_path):
    """`roadmetry run` on one pass's scan folder maps it, then runs; the map stays in map/."""
    _, sim, _, _, _ = street
    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["run", str(sim / "scans" / "pass1"), "--gnss",
                                      str(sim / "trajectories" / "pass1_gnss.txt"), "-o",
                                      str(out), "--set", "report.html=false", "--crs",
                                      "EPSG:28992"])
    assert result.exit_code == 0, result.output
    assert (out / "map" / "ground.laz").exists() and (out / "sections.csv").exists()
    # the GNSS file's coordinates are in the CRS given: the map carries it
    crs = laspy.read(out / "map" / "ground.laz").header.parse_crs()
    assert crs is not None and crs.to_epsg() == 28992
    assert not list(tmp_path.glob(".*.map"))


def test_gnss_in_another_time_base_is_refused(street, tmp_path):
    _, sim, _, _, _ = street
    g = np.loadtxt(sim / "trajectories" / "pass1_gnss.txt")
    g[:, 0] += 1_000_000_000.0  # Unix time against the scans' own clock
    np.savetxt(tmp_path / "gnss.txt", g)
    result = CliRunner().invoke(app, ["map", str(sim / "scans" / "pass1"), "--gnss",
                                      str(tmp_path / "gnss.txt"), "-o", str(tmp_path / "m")])
    assert result.exit_code == 2 and "another time base" in result.stderr
    assert not (tmp_path / "m").exists()


def test_odometry_without_gnss_levelled_by_the_imu(street):
    """Without GNSS, KISS-ICP alone tilts by degrees over the pass; the IMU's gravity holds
    the tilt to a tenth of a degree and halves the climb it caused."""
    from roadmetry.scans import open_scans
    from roadmetry.scans.inertial import Orientation, level_by_gravity, read_imu
    from roadmetry.scans.mapping import odometry

    _, sim, _, _, _ = street
    cfg = load_config().mapping
    o = Orientation(read_imu(sim / "trajectories" / "pass1_imu.txt"))
    pm = odometry(open_scans(sim / "scans" / "pass1"), cfg, orientation=o)
    true = np.loadtxt(sim / "trajectories" / "pass1_true.txt")

    def errors():
        inside = pm.stamp_s <= true[-1, 0]
        ti = np.column_stack([np.interp(pm.stamp_s[inside], true[:, 0], true[:, j])
                              for j in (1, 2, 3)])
        _, rot, shift = umeyama(pm.positions[inside], ti, scale=False)
        dz = (pm.positions[inside] @ rot.T + shift - ti)[:, 2]
        # the simulated sensor is level: any tilt of a pose is the odometry's error
        tilt = np.degrees(np.arcsin(np.hypot(pm.poses[:, 2, 0], pm.poses[:, 2, 1])))
        return tilt.max(), np.abs(dz).max()

    tilt0, dz0 = errors()
    info = level_by_gravity(pm, o, window_s=cfg.gravity_window_s)
    tilt1, dz1 = errors()
    # measured: 2.25 degrees and 0.18 m before; 0.15 degrees and 0.12 m after
    assert info["velocity"] == "odometry" and info["scans"] == 108
    assert tilt0 > 1.0 and tilt1 < 0.25
    assert dz1 < 0.8 * dz0


def test_imu_in_another_time_base_is_refused(street, tmp_path):
    _, sim, _, _, _ = street
    a = np.loadtxt(sim / "trajectories" / "pass1_imu.txt")
    a[:, 0] += 1_000_000_000.0
    np.savetxt(tmp_path / "imu.txt", a)
    result = CliRunner().invoke(app, ["map", str(sim / "scans" / "pass1"), "--imu",
                                      str(tmp_path / "imu.txt"), "-o", str(tmp_path / "m")])
    assert result.exit_code == 2 and "imu_time_offset_s" in result.stderr
    assert not (tmp_path / "m").exists()


def test_street_rut_depth_within_3_mm(street):
    from roadmetry.simulate.score import score

    sc, sim, _, run, _ = street
    s = score(sc, sim, run)
    assert s["rut_sections"] >= 16
    assert s["rut_mae_mm"] < 3.0


def test_ouster_capture_mapped_as_its_poses_say(tmp_path):
    """The real OS-1-128 capture (3 frames, no GNSS) mapped; its KITTI poses (frame 0 the
    identity, then +0.245 m and +0.498 m along x) against ours. Deskewing is off: the first
    two frames cannot be deskewed (no velocity yet), and the third, deskewed against a map of
    the two skewed ones, lands 11 cm ahead."""
    pytest.importorskip("ouster.sdk")
    from roadmetry.road.path import read_kitti

    pcap = DATA / "ouster" / "OS-1-128_v2.3.0_1024x10_lb_n3.pcap"
    result = CliRunner().invoke(app, ["map", str(pcap), "-o", str(tmp_path / "m"), "--set",
                                      "mapping.deskew=false"])
    assert result.exit_code == 0, result.output
    ours = np.loadtxt(tmp_path / "m" / "trajectory.tum")[:, 1:4]
    theirs = read_kitti(DATA / "ouster" / "OS-1-128_v2.3.0_1024x10_lb_n3_poses_kitti.txt")
    np.testing.assert_allclose(ours[:, :2] - ours[0, :2], theirs.xy - theirs.xy[0], atol=0.015)
    q = (tmp_path / "m" / "quality.csv").read_text().splitlines()
    assert len(q) == 2 and q[1].split(",")[2] == "3"  # one pass of three scans
    ground = np.asarray(laspy.read(tmp_path / "m" / "ground.laz").z)
    other = np.asarray(laspy.read(tmp_path / "m" / "nonground.laz").z)
    # the street 2 m under the sensor (its crossfall, curbs and sidewalks within 0.3 m);
    # the building walls on either side above it
    assert -2.3 < np.percentile(ground, 5) and np.percentile(ground, 95) < -1.7
    assert np.median(other) > 0.5


# ---- an open road: nothing beside it but a verge ----------------------------------------

OPEN_ROAD = DATA / "scenarios" / "open-road.yaml"


@pytest.fixture(scope="module")
def open_road(tmp_path_factory):
    """The open road (25 m straight, 35 m of 200 m-radius arc, a grass verge, no walls or
    poles) simulated with raw scans, one round trip, mapped with each pass's GNSS track and
    IMU; the map and the simulator's pre-mapped cloud both run along the map's trajectory,
    so that the two differ only in the cloud."""
    from roadmetry.scans.job import map_inputs, write_outputs
    from roadmetry.simulate.presets import from_yaml
    from roadmetry.simulate.run import write_survey

    folder = tmp_path_factory.mktemp("open")
    sc = from_yaml(OPEN_ROAD)
    sim = folder / "sim"
    sim.mkdir()
    write_survey(sc, sim, seed=0, raw_scans=True)
    tr = sim / "trajectories"
    cfg = load_config()
    result, masks, track = map_inputs([sim / "scans" / "pass1", sim / "scans" / "pass2"], cfg,
                                      gnss=[tr / "pass1_gnss.txt", tr / "pass2_gnss.txt"],
                                      imu=[tr / "pass1_imu.txt", tr / "pass2_imu.txt"])
    write_outputs(result, masks, track, folder / "map", cfg)
    runs = {}
    for name, cloud in (("map", folder / "map" / "ground.laz"), ("pre", sim / "cloud.laz")):
        runs[name] = folder / f"run_{name}"
        run = CliRunner().invoke(app, ["run", str(cloud), "--path",
                                       str(folder / "map" / "trajectory.tum"), "-o",
                                       str(runs[name]), "--set", "report.html=false"])
        assert run.exit_code == 0, run.output
    return sc, sim, folder / "map", runs


def test_open_road_mapped_with_gnss_and_imu(open_road):
    """Scan matching slides along the open road (most scans depart from the track by more
    than the tolerance); the track carries the plan position, the IMU the heading: each pass
    is one pass of the road's 60 m, within 0.5 % of the true trajectory, its poses proper
    rotations; the mapped cloud's rut depths are as good as the pre-mapped cloud's."""
    from scipy.spatial.transform import Rotation

    from roadmetry.simulate.score import score, trajectory_error

    sc, sim, out, runs = open_road
    summary = json.loads((out / "map_summary.json").read_text())
    assert len(summary["passes"]) == 2
    for row in summary["passes"]:
        assert row["track_carried_pct"] > 30
        assert row["length_m"] == pytest.approx(59.5, abs=1.5)
    for k in (1, 2):
        err, travelled = trajectory_error(sim, out / "passes" / f"pass{k}.tum", k)
        assert travelled == pytest.approx(59, abs=1.5) and err / travelled < 0.005, (k, err)
        q = np.loadtxt(out / "passes" / f"pass{k}.tum")[:, 4:8]
        m = Rotation.from_quat(q).as_matrix()
        np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-9)
    mapped, pre = score(sc, sim, runs["map"]), score(sc, sim, runs["pre"])
    assert mapped["lanes_found"] == 2 and mapped["rut_sections"] == pre["rut_sections"] >= 16
    assert mapped["rut_mae_mm"] < pre["rut_mae_mm"] + 0.5, (mapped, pre)
    assert mapped["rut_worst_mm"] < pre["rut_worst_mm"] + 1.5, (mapped, pre)


def test_open_road_without_gnss_is_refused(open_road, tmp_path):
    """Without the track the odometry slides: the recording (with its IMU) is refused as
    showing no motion, in a line naming --gnss."""
    _, sim, _, _ = open_road
    tr = sim / "trajectories"
    result = CliRunner().invoke(app, ["map", str(sim / "scans" / "pass1"), "--imu",
                                      str(tr / "pass1_imu.txt"), "-o", str(tmp_path / "m")])
    assert result.exit_code == 2 and "no motion" in result.stderr and "--gnss" in \
        result.stderr, result.output
    assert not (tmp_path / "m").exists()
