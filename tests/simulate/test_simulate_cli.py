"""roadmetry simulate: files, determinism by seed, read back by the project's readers."""

import json

import laspy
import numpy as np
import pyogrio.raw
import pytest
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.io import open_cloud
from roadmetry.road.path import read_path
from roadmetry.simulate.presets import preset
from roadmetry.simulate.run import write_survey


def _coarse(seed):
    sc = preset("demo", seed)
    sc.spacing_m = 0.08  # fast: about 150 k points
    return sc


def test_write_survey_files_and_truth(tmp_path):
    folder = tmp_path / "a"
    folder.mkdir()
    summary = write_survey(_coarse(3), folder, seed=3)
    cloud = open_cloud(folder / "cloud.laz")
    info = cloud.info()
    assert info.point_count == summary["points"] > 100_000
    assert info.crs.to_epsg() == 28992
    pts = cloud.read()
    assert set(np.unique(pts.attrs["point_source_id"])) == {1}
    assert np.all(np.diff(pts.attrs["gps_time"]) >= -0.01)  # acquisition order
    line = read_path(folder / "centreline.csv")
    assert line.kind == "centreline" and line.length_m == pytest.approx(120.0, abs=0.01)
    rut = np.loadtxt(folder / "truth" / "rut.csv", delimiter=",", skiprows=1)
    assert rut.shape == (240, 9)
    right = rut[rut[:, 1] == 0]
    # the right wheel path's rut grows from 5 to 20 mm (plus 2 mm heave, and roughness:
    # the lane's two wheel paths rough in their own ways tilt the wire over 10 m by a
    # millimetre or so): from 5.6 mm over the first 10 m to 19.4 mm over the last
    assert right[-10:, 2].mean() - right[:10, 2].mean() == pytest.approx(13.75, abs=3.0)
    iri = np.loadtxt(folder / "truth" / "iri.csv", delimiter=",", skiprows=1)
    assert set(iri[:, 0]) == {20.0, 100.0} and np.all((iri[:, 6] > 1) & (iri[:, 6] < 10))
    meta, _, geometry, fields = pyogrio.raw.read(folder / "truth" / "depressions.gpkg")
    assert len(geometry) == 2 and meta["crs"] == "EPSG:28992"
    truth = json.loads((folder / "truth" / "truth.json").read_text())
    assert truth["markings_m"] == [-3.5, 0.0, 3.5]
    assert truth["depressions"][1]["max_depth_mm"] == 35.0


def test_same_seed_same_survey(tmp_path):
    runs = []
    for name, seed in (("a", 7), ("b", 7), ("c", 8)):
        folder = tmp_path / name
        folder.mkdir()
        write_survey(_coarse(seed), folder, seed=seed)
        runs.append(laspy.read(folder / "cloud.laz"))
    assert np.array_equal(runs[0].z, runs[1].z) and np.array_equal(runs[0].x, runs[1].x)
    assert not np.array_equal(runs[0].z, runs[2].z)


def test_simulate_command(tmp_path):
    runner = CliRunner()
    bad = runner.invoke(app, ["simulate", "nowhere", "-o", str(tmp_path / "x")])
    assert bad.exit_code == 2 and "unknown preset 'nowhere'" in bad.stderr
    out = tmp_path / "sim"
    ok = runner.invoke(app, ["simulate", "demo", "-o", str(out), "--seed", "1"])
    assert ok.exit_code == 0, ok.output
    assert (out / "cloud.laz").exists() and (out / "truth" / "rut.csv").exists()
    again = runner.invoke(app, ["simulate", "demo", "-o", str(out)])
    assert again.exit_code == 2 and "--overwrite" in again.stderr


def test_car_roof_lidar_survey_two_round_trips(tmp_path):
    from dataclasses import replace

    sc = preset("demo", 2)
    sc.length_m = 12.0  # a short stretch, coarse azimuth steps: fast
    sc.lidar = replace(sc.lidar, azimuth_step_deg=2.0)
    folder = tmp_path / "v"
    folder.mkdir()
    summary = write_survey(sc, folder, seed=2, sensor="vlp16")
    las = laspy.read(folder / "cloud.laz")
    assert len(las) == summary["points"] > 10_000
    assert sorted(set(np.asarray(las.point_source_id))) == [1, 2, 3, 4]
    assert int(np.max(las.ring)) <= 7  # only downward beams reach the road
    for k in range(1, 5):
        true = read_path(folder / "trajectories" / f"pass{k}_true.txt")
        est = read_path(folder / "trajectories" / f"pass{k}_estimated.txt")
        offset = np.hypot(*(est.xy - true.xy).T)
        assert true.kind == "trajectory" and 0 < offset.mean() < 0.2  # cm-level pose error
    t = np.asarray(las.gps_time)
    by_pass = [t[np.asarray(las.point_source_id) == k] for k in range(1, 5)]
    assert all(a.max() < b.min() for a, b in zip(by_pass, by_pass[1:]))  # passes in turn


def test_scenario_from_yaml(tmp_path):
    f = tmp_path / "road.yaml"
    f.write_text("""
name: bend
length_m: 60
alignment:
  - {straight: 20}
  - {clothoid: [20, 0, 0.01]}
  - {arc: [30, 100]}
lanes_m: [-3.5, 0, 3.5]
vertical: [[0, 5], [60, 6]]
cross_slope_pct: 2.0
ruts: [{offset_m: -2.625, stations_m: [0, 60], depth_mm: [10, 10], width_m: 0.8}]
depressions: [{station_m: 30, offset_m: 1.5, radius_m: 0.8, depth_mm: 20, irregularity: 0}]
survey: {spacing_m: 0.1, noise_mm: 2}
""")
    sc = preset(str(f), seed=4)
    assert sc.name == "bend" and sc.length_m == 60 and sc.spacing_m == 0.1
    assert sc.alignment.length_m == pytest.approx(70.0)
    assert sc.surface.vertical_m(np.array([30.0]))[0] == pytest.approx(5.5)
    from roadmetry.simulate.truth import depression_truth, rut_truth

    ruts = rut_truth(sc.surface, length_m=20.0)
    np.testing.assert_allclose(ruts["wire_low_mm"][ruts["lane"] == 0], 10.0, atol=0.1)
    assert depression_truth(sc.surface)[0]["area_m2"] == pytest.approx(np.pi * 0.64, rel=1e-3)
    bad = tmp_path / "bad.yaml"
    bad.write_text("alignment: [{spiral: 10}]\n")
    runner = CliRunner()
    result = runner.invoke(app, ["simulate", str(bad), "-o", str(tmp_path / "o")])
    assert result.exit_code == 2 and "unknown alignment element 'spiral'" in result.stderr
    result = runner.invoke(app, ["simulate", str(tmp_path / "none.yaml"), "-o",
                                 str(tmp_path / "o")])
    assert result.exit_code == 2 and "no such scenario file" in result.stderr
    # roughness per wheel path from the file, and its bad values, named with the file
    rough = tmp_path / "rough.yaml"
    body = "alignment: [{straight: 50}]\nroughness: {wheel_paths: %s, shared: 0.5}\n"
    rough.write_text(body % "[B, C, A, 64e-6]")
    surf = preset(str(rough)).surface
    assert surf.wheel_path_gd0 == (64e-6, 256e-6, 16e-6, 64e-6) and surf.wheel_path_shared == 0.5
    for value, message in (("[B, X, B, B]", "ISO 8608 class 'X': use A to E"),
                           ("[B, C]", "give two a lane")):
        rough.write_text(body % value)
        result = runner.invoke(app, ["simulate", str(rough), "-o", str(tmp_path / "r")])
        assert result.exit_code == 2 and f"{rough}: " in result.stderr \
            and message in result.stderr, result.output
        assert not (tmp_path / "r").exists()
    # a parabolic crown and the superelevation's design radius from the file
    crown = tmp_path / "crown.yaml"
    body = ("alignment: [{straight: 20}, {clothoid: [20, 0, 0.01]}, {arc: [20, 100]}]\n"
            "cross_slope_pct: 2.0\ncrown_shape: %s\nsuperelevation_pct: 4\n"
            "design_radius_m: 100\n")
    crown.write_text(body % "parabolic")
    surf = preset(str(crown)).surface
    # chord from the crown to the 3.5 m edge at 2 %: 35 mm below at 1.75 m on a straight
    # crown, 17.5 mm on the parabola; full superelevation (4 %) on the 100 m arc
    assert surf.cross_section_m(0.0, np.array([1.75, 3.5])) == pytest.approx([-0.0175, -0.070])
    assert surf.cross_section_m(50.0, np.array([-3.5, 3.5])) == pytest.approx([0.14, -0.14])
    crown.write_text(body % "round")
    result = runner.invoke(app, ["simulate", str(crown), "-o", str(tmp_path / "c")])
    assert result.exit_code == 2 and f"{crown}: crown_shape 'round'" in result.stderr
    assert not (tmp_path / "c").exists()
    # the car-roof sensor: its lasers and calibration errors from the file
    sensor = tmp_path / "sensor.yaml"
    body = "alignment: [{straight: 30}]\nsurvey: {sensor: vlp16}\nlidar: %s\n"
    sensor.write_text(body % "{beams: 64, elevation_error_deg: 0.1, range_error_m: 0.015}")
    lidar = preset(str(sensor)).lidar
    assert len(lidar.elevations_deg) == 64 and lidar.elevations_deg[0] == -24.9 \
        and lidar.elevations_deg[-1] == 2.0
    assert (lidar.elevation_error_deg, lidar.range_error_m) == (0.1, 0.015)
    assert len(preset(str(f)).lidar.elevations_deg) == 16  # VLP-16 by default
    for value, message in (("{beams: 48}", "lidar beams 48: use one of 16, 32, 64, 128"),
                           ("{lasers: 64}", "lidar has no lasers")):
        sensor.write_text(body % value)
        result = runner.invoke(app, ["simulate", str(sensor), "-o", str(tmp_path / "l")])
        assert result.exit_code == 2 and f"{sensor}: {message}" in result.stderr, result.output
        assert not (tmp_path / "l").exists()
    ok = runner.invoke(app, ["simulate", str(f), "-o", str(tmp_path / "o"), "--seed", "2"])
    assert ok.exit_code == 0, ok.output
    assert json.loads((tmp_path / "o" / "truth" / "truth.json").read_text())["preset"] == "bend"
    assert (tmp_path / "o" / "scenario.yaml").read_text() == f.read_text()


def test_scenario_with_roadside_clutter_and_cracks_from_yaml(tmp_path):
    f = tmp_path / "street.yaml"
    f.write_text("""
name: street
length_m: 40
alignment: [{straight: 40}]
vertical: [[0, 2]]
marking_mm: 2
roadside: {shoulder_m: 0.3, curb_mm: 150, sidewalk_m: 2}
patches: [{s0_m: 10, s1_m: 14, t0_m: -3, t1_m: -1, step_mm: 5}]
cracks: {random: {longitudinal: 3, transverse: 2, alligator: 1}}
clutter:
  random: {parked_per_100m: 0, moving_per_pass: 1, debris: 1}
  obstacles: [{kind: vehicle, s_m: 20, t_m: -6.5, length_m: 4.4, width_m: 1.8,
               height_m: 1.5}]
survey: {sensor: drone, spacing_m: 0.05, noise_mm: 6}
""")
    sc = preset(str(f), seed=1)
    assert sc.sensor == "drone" and sc.surface.curb_mm == 150 and sc.surface.cracks
    assert sc.obstacles[0].t_m == -6.5 and len(sc.obstacles) > 5
    out = tmp_path / "o"
    result = CliRunner().invoke(app, ["simulate", str(f), "-o", str(out)])
    assert result.exit_code == 0, result.output
    las = laspy.read(out / "cloud.laz")
    assert las.header.point_format.id == 7  # RGB
    assert {2, 11, 64, 66, 6} <= set(np.unique(las.classification).tolist())
    objects = np.genfromtxt(out / "truth" / "objects.csv", delimiter=",", names=True,
                            dtype=None, encoding="utf-8")
    assert objects["kind"][0] == "vehicle" and objects["t_m"][0] == -6.5
    truth = json.loads((out / "truth" / "truth.json").read_text())
    assert truth["sensor"] == "drone" and truth["curb_mm"] == 150.0
    assert truth["patches"][0]["step_mm"] == 5
    cracks = np.loadtxt(out / "truth" / "cracks.csv", delimiter=",", skiprows=1)
    assert cracks[:, 3].sum() > 5  # metres of crack
    bad = tmp_path / "bad.yaml"
    bad.write_text("alignment: [{straight: 10}]\nclutter: {obstacles: [{kind: ufo, s_m: 1, "
                   "t_m: 0, length_m: 1, width_m: 1, height_m: 1}]}\n")
    result = CliRunner().invoke(app, ["simulate", str(bad), "-o", str(tmp_path / "b")])
    assert result.exit_code == 2 and "obstacle kind 'ufo'" in result.stderr


def test_truth_surface_grid_is_the_noise_free_surface(tmp_path):
    from roadmetry.export.grid import read_grid_tiff

    sc = _coarse(2)
    write_survey(sc, tmp_path, seed=2)
    g = read_grid_tiff(tmp_path / "truth" / "surface.tif")
    s, t = g.spec.s_centres_m, g.spec.t0_m + (np.arange(g.spec.n_t) + 0.5) * g.spec.cell_t_m
    assert g.spec.cell_s_m == 0.25 and g.spec.cell_t_m == 0.05
    assert s[-1] == 120.125  # as a run's grids: the end station gets its cell
    assert t[0] < -3.5 and t[-1] > 3.5
    i, j = np.array([3, 200, 470]), np.array([10, 70, 150])
    np.testing.assert_allclose(g["z_m"][i, j], sc.surface.height(s[i], t[j]), atol=1e-6)
