"""The command line: every subcommand, and every bad-input case of the core issue."""

import json
import subprocess
import sys

import laspy
import numpy as np
import pytest
import yaml
from conftest import AMSTERDAM, AMSTERDAM_PATH, AUTZEN
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.config import RoadmetryConfig

runner = CliRunner()


def cli(*args):
    return runner.invoke(app, [str(a) for a in args])


def assert_one_line_error(result, *fragments):
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("roadmetry: error: ")
    for f in fragments:
        assert f in lines[0], lines[0]


def assert_nothing_left(folder, keep=()):
    left = sorted(p.name for p in folder.iterdir() if p.name not in keep)
    assert left == [], left


AMS = ["--crs", "EPSG:7415"]


def test_help_and_config_dump():
    assert cli("--help").exit_code == 0
    result = cli("config", "dump")
    assert result.exit_code == 0
    assert yaml.safe_load(result.stdout) == RoadmetryConfig().model_dump(mode="json")
    assert "cell_t_m: 0.05" in result.stdout


def test_info_reports_points_crs_units_density():
    result = cli("info", AUTZEN)
    assert result.exit_code == 0, result.output
    out = result.stdout
    assert "110,000" in out and "Lambert" in out and "0.3048" in out and "points/m²" in out


def test_frame_writes_station_and_offset(tmp_path):
    out = tmp_path / "frame.laz"
    result = cli("frame", AMSTERDAM, "--path", AMSTERDAM_PATH, *AMS, "-o", out)
    assert result.exit_code == 0, result.output
    las = laspy.read(out)
    assert {"station_m", "offset_m", "label"} <= set(las.point_format.dimension_names)
    from roadmetry.io import open_cloud
    from roadmetry.pipeline.survey import build_frame, load_path

    cfg = RoadmetryConfig()
    info = open_cloud(AMSTERDAM, crs="EPSG:7415").info()
    frame = build_frame(load_path(AMSTERDAM_PATH, info, cfg).passes[0], cfg)
    s, t, ok = frame.to_road(np.asarray(las.x), np.asarray(las.y))
    assert ok.all()
    np.testing.assert_allclose(las.station_m, s, atol=2e-3)  # coordinates stored at 1 mm
    np.testing.assert_allclose(las.offset_m, t, atol=2e-3)
    assert len(las) == int(ok.sum()) and abs(las.offset_m).max() <= 10.005
    original = laspy.read(AMSTERDAM)
    assert las.header.parse_crs().to_epsg() == 7415
    assert len(las) < len(original)
    # every dimension of the input comes through, point for point
    inside = np.isin(np.asarray(original.gps_time), np.asarray(las.gps_time))
    for name in ("intensity", "return_number", "classification", "point_source_id", "label"):
        np.testing.assert_array_equal(np.sort(np.asarray(las[name])),
                                      np.sort(np.asarray(original[name])[inside]))
    np.testing.assert_allclose(np.sort(np.asarray(las.scan_angle) * 0.006),
                               np.sort(np.asarray(original.scan_angle_rank)[inside]),
                               atol=0.0031)
    assert (out.parent / "frame.laz.config.yaml").exists()


def test_grid_and_run_outputs(tmp_path):
    out = tmp_path / "grid"
    result = cli("grid", AMSTERDAM, "--path", AMSTERDAM_PATH, *AMS, "-o", out, "--cell-t", "0.1")
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == ["config.yaml", "grid.csv", "grid.tif"]
    assert yaml.safe_load((out / "config.yaml").read_text())["grid"]["cell_t_m"] == 0.1
    run_out = tmp_path / "run"
    result = cli("run", AMSTERDAM, "--path", AMSTERDAM_PATH, *AMS, "-o", run_out)
    assert result.exit_code == 0, result.output
    summary = json.loads((run_out / "summary.json").read_text())
    assert summary["points"] == 293_074
    assert 0 < summary["points_in_frame"] < 293_074
    assert summary["crs"] == "EPSG:7415" and summary["grid_shape"][1] == 400
    import rasterio

    with rasterio.open(run_out / "grid.tif") as ds:
        assert int(np.nansum(ds.read(1))) == summary["points_in_frame"]
        z = ds.read(2)
    # NAP heights of an Amsterdam street: about -1.2 to -0.5 m (PROVENANCE.txt)
    assert -1.3 < np.nanmin(z) and np.nanmax(z) < -0.4


def test_per_pass_grids_from_point_source_id(tmp_path, rng):
    # Two passes over a straight 40 m road, the second 2 cm higher.
    n = 40_000
    f = tmp_path / "two.laz"
    header = laspy.LasHeader(point_format=1, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.001])
    las = laspy.LasData(header)
    las.x = rng.uniform(0, 40, n)
    las.y = rng.uniform(-3, 3, n)
    pid = rng.integers(1, 3, n)
    las.z = 0.02 * (pid - 1) + rng.normal(0, 0.002, n)
    las.point_source_id = pid
    las.write(f)
    line = tmp_path / "line.csv"
    line.write_text("x,y\n0,0\n40,0\n")
    out = tmp_path / "out"
    result = cli("grid", f, "--path", line, "-o", out, "--per-pass", "--half-width", "3")
    assert result.exit_code == 0, result.output
    from roadmetry.export.grid import read_grid_tiff

    g1 = read_grid_tiff(out / "grid_pass_1.tif")
    g2 = read_grid_tiff(out / "grid_pass_2.tif")
    assert np.nanmean(g2["z_mean_m"] - g1["z_mean_m"]) == pytest.approx(0.02, abs=5e-4)
    rows = np.loadtxt(out / "grid_passes.csv", delimiter=",", skiprows=1)
    assert set(rows[:, 0].astype(int)) == {1, 2}


def test_derived_centreline_without_path(tmp_path, rng):
    n = 60_000
    f = tmp_path / "road.xyz"
    s = rng.uniform(0, 80, n)
    np.savetxt(f, np.column_stack([s, rng.uniform(-3, 3, n) + 0.1 * s, rng.normal(0, 0.01, n)]))
    out = tmp_path / "out"
    result = cli("run", f, "-o", out, "--half-width", "4")
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["path_kind"] == "centreline" and summary["frame_length_m"] > 70
    assert summary["points_in_frame"] > 0.95 * n


def test_console_script_runs_as_a_process():
    result = subprocess.run([sys.executable, "-m", "roadmetry.cli", "info", str(AUTZEN)],
                            capture_output=True, text=True)
    assert result.returncode == 0 and "110,000" in result.stdout
    bad = subprocess.run([sys.executable, "-m", "roadmetry.cli", "info", "missing.laz"],
                         capture_output=True, text=True)
    assert bad.returncode == 2
    assert bad.stderr.strip() == "roadmetry: error: missing.laz: no such file; check the path"


# --------------------------------------------------------------------------- bad input


@pytest.fixture
def line_csv(tmp_path):
    f = tmp_path / "line.csv"
    f.write_text("x,y\n114650,484942\n114672,484949\n")
    return f


def test_missing_file(tmp_path, line_csv):
    result = cli("run", tmp_path / "nope.laz", "--path", line_csv, "-o", tmp_path / "o")
    assert_one_line_error(result, "nope.laz", "no such file")
    assert_nothing_left(tmp_path, keep={"line.csv"})


def test_unknown_format(tmp_path, line_csv):
    f = tmp_path / "cloud.abc"
    f.write_bytes(b"\x07" * 100)
    assert_one_line_error(cli("run", f, "--path", line_csv, "-o", tmp_path / "o"),
                          "cloud.abc", "unknown point-cloud format")
    assert_nothing_left(tmp_path, keep={"line.csv", "cloud.abc"})


def test_truncated_las(tmp_path, line_csv):
    las = laspy.read(AMSTERDAM)
    f = tmp_path / "cut.las"
    las.write(f)
    f.write_bytes(f.read_bytes()[:-5000])
    assert_one_line_error(cli("run", f, "--path", line_csv, *AMS, "-o", tmp_path / "o"),
                          "cut.las", "truncated")
    assert_nothing_left(tmp_path, keep={"line.csv", "cut.las"})


def test_corrupt_laz(tmp_path, line_csv):
    raw = bytearray(AMSTERDAM.read_bytes())
    raw[len(raw) // 2:len(raw) // 2 + 50_000] = bytes(50_000)
    f = tmp_path / "bad.laz"
    f.write_bytes(bytes(raw[: len(raw) * 3 // 4]))
    result = cli("run", f, "--path", line_csv, *AMS, "-o", tmp_path / "o")
    assert_one_line_error(result, "bad.laz")
    assert "truncated or corrupt" in result.stderr or "truncated" in result.stderr
    assert_nothing_left(tmp_path, keep={"line.csv", "bad.laz"})


def test_empty_cloud(tmp_path, line_csv):
    f = tmp_path / "empty.las"
    laspy.LasData(laspy.LasHeader(point_format=3, version="1.2")).write(f)
    assert_one_line_error(cli("run", f, "--path", line_csv, "-o", tmp_path / "o"),
                          "empty.las", "no points")
    g = tmp_path / "empty.xyz"
    g.write_text("")
    assert_one_line_error(cli("info", g), "empty.xyz", "empty")


def test_nan_coordinates(tmp_path):
    f = tmp_path / "nan.xyz"
    rows = [f"{x / 2:g} {y:g} 0" for x in range(21) for y in (-1, 0, 1)]
    f.write_text("\n".join(rows[:4] + ["1 nan 0"] + rows[4:]) + "\n")
    line = tmp_path / "l.csv"
    line.write_text("x,y\n0,0\n10,0\n")
    result = cli("run", f, "--path", line, "-o", tmp_path / "o")
    assert_one_line_error(result, "nan.xyz", "NaN or infinite", "--drop-invalid")
    assert not (tmp_path / "o").exists()
    ok = cli("run", f, "--path", line, "-o", tmp_path / "o", "--drop-invalid")
    assert ok.exit_code == 0, ok.output


def test_path_with_fewer_than_two_poses(tmp_path):
    f = tmp_path / "stuck.txt"
    np.savetxt(f, [[0, 114660, 484945, 0, 0, 0, 0, 1], [1, 114660.2, 484945, 0, 0, 0, 0, 1]])
    assert_one_line_error(cli("run", AMSTERDAM, "--path", f, *AMS, "-o", tmp_path / "o"),
                          "stuck.txt", "fewer than 2 distinct poses")
    assert not (tmp_path / "o").exists()


def test_path_that_misses_the_cloud(tmp_path):
    f = tmp_path / "far.csv"
    f.write_text("x,y\n0,0\n100,0\n")
    assert_one_line_error(cli("run", AMSTERDAM, "--path", f, *AMS, "-o", tmp_path / "o"),
                          "far.csv", "does not overlap the cloud", "same CRS and units")
    assert not (tmp_path / "o").exists()


def test_path_in_feet_for_a_cloud_in_metres(tmp_path):
    # The same line in feet: its numbers lie 3.3 times further out, beside the cloud.
    f = tmp_path / "feet.csv"
    f.write_text(f"x,y\n{114650 / 0.3048},{484942 / 0.3048}\n{114672 / 0.3048},"
                 f"{484949 / 0.3048}\n")
    assert_one_line_error(cli("run", AMSTERDAM, "--path", f, *AMS, "-o", tmp_path / "o"),
                          "does not overlap", "units")


def test_path_and_cloud_in_different_crs(tmp_path):
    import pyogrio.raw
    import shapely

    f = tmp_path / "wgs84.geojson"
    line = shapely.LineString([(4.9, 52.37), (4.91, 52.371)])
    pyogrio.raw.write(f, np.array([shapely.to_wkb(line)], dtype=object), {}, [], [],
                      driver="GeoJSON", geometry_type="LineString", crs="EPSG:4326")
    result = cli("run", AMSTERDAM, "--path", f, *AMS, "-o", tmp_path / "o")
    assert_one_line_error(result, "wgs84.geojson", "EPSG:4326", "EPSG:7415", "reproject")
    assert not (tmp_path / "o").exists()


def test_existing_output_needs_overwrite(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    result = cli("run", AMSTERDAM, "--path", AMSTERDAM_PATH, *AMS, "-o", out)
    assert_one_line_error(result, "exists", "--overwrite")
    assert (out / "keep.txt").read_text() == "mine"
    f = tmp_path / "f.laz"
    f.write_bytes(b"x")
    assert_one_line_error(cli("frame", AMSTERDAM, "--path", AMSTERDAM_PATH, *AMS, "-o", f),
                          "f.laz", "exists", "--overwrite")
    assert f.read_bytes() == b"x"
    ok = cli("run", AMSTERDAM, "--path", AMSTERDAM_PATH, *AMS, "-o", out, "--overwrite")
    assert ok.exit_code == 0 and not (out / "keep.txt").exists()
    assert_nothing_left(tmp_path, keep={"o", "f.laz"})


def test_bad_setting():
    result = cli("config", "dump", "--set", "grid.cell_s_m=-1")
    assert_one_line_error(result, "grid.cell_s_m", "greater than 0")


def test_per_pass_grids_from_a_round_trip_trajectory(tmp_path, rng):
    # Out along y = -1.75 at 5 m/s, a U-turn, back along y = +1.75; points timed by pass.
    t_out = np.arange(0, 20, 0.1)
    out = np.column_stack([5 * t_out, np.full_like(t_out, -1.75)])
    th = np.linspace(-np.pi / 2, np.pi / 2, 12)
    turn = np.column_stack([100 + 1.75 * np.cos(th), 1.75 * np.sin(th)])
    back = np.column_stack([100 - 5 * t_out, np.full_like(t_out, 1.75)])
    xy = np.vstack([out, turn, back])
    times = np.arange(len(xy)) * 0.1
    traj = tmp_path / "traj.txt"
    np.savetxt(traj, np.column_stack([times, xy, np.zeros(len(xy)), np.tile([0, 0, 0, 1],
                                                                           (len(xy), 1))]))
    n = 30_000
    pass2 = rng.random(n) < 0.5
    gps = np.where(pass2, rng.uniform(21.5, 41.0, n), rng.uniform(0.0, 19.9, n))
    header = laspy.LasHeader(point_format=1, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.001])
    las = laspy.LasData(header)
    las.x = rng.uniform(2, 98, n)
    las.y = rng.uniform(-5, 5, n)
    las.z = np.where(pass2, 0.01, 0.0) + rng.normal(0, 0.001, n)  # the return pass reads 1 cm up
    las.gps_time = gps
    f = tmp_path / "two.las"
    las.write(f)
    out_dir = tmp_path / "o"
    result = cli("run", f, "--path", traj, "-o", out_dir, "--per-pass", "--half-width", "8")
    assert result.exit_code == 0, result.output
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["passes"] == 2 and summary["pass_ids"] == [0, 1]
    from roadmetry.export.grid import read_grid_tiff

    g0 = read_grid_tiff(out_dir / "grid_pass_0.tif")
    g1 = read_grid_tiff(out_dir / "grid_pass_1.tif")
    assert g0["count"].sum() + g1["count"].sum() == summary["points_in_frame"]
    assert np.nanmean(g1["z_mean_m"] - g0["z_mean_m"]) == pytest.approx(0.01, abs=5e-4)


def test_iri_command_single_and_two_tracks(tmp_path):
    from conftest import DATA

    profile = DATA / "profiles" / "profile_1.txt"
    out = tmp_path / "iri.csv"
    result = cli("iri", profile, "--segment", "100", "-o", out)
    assert result.exit_code == 0, result.output
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    assert out.read_text().splitlines()[0] == "start_m,end_m,valid_m,iri_m_per_km"
    from roadmetry.measures.iri import iri

    d, h = np.loadtxt(profile).T
    np.testing.assert_allclose(rows[:, 3], iri(h, 0.25, start_m=d[0]).iri_m_per_km, atol=1e-4)
    two = tmp_path / "two.csv"
    np.savetxt(two, np.column_stack([d, h, h + 0.001 * np.sin(d)]), delimiter=",",
               header="distance,left,right", comments="")
    out2 = tmp_path / "iri2.csv"
    result = cli("iri", two, "--units", "in/mi", "-o", out2)
    assert result.exit_code == 0, result.output
    header = out2.read_text().splitlines()[0].split(",")
    assert header == ["start_m", "end_m", "valid_m", "iri_left_in_per_mi",
                      "iri_right_in_per_mi", "mri_in_per_mi", "hri_in_per_mi"]
    table = np.loadtxt(out2, delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 3], rows[:, 3] * 63.36, atol=1e-2)
    assert_one_line_error(cli("iri", profile, "-o", out), "exists", "--overwrite")
    assert_one_line_error(cli("iri", tmp_path / "none.txt"), "no such profile file")
    assert_one_line_error(cli("iri", profile, "--units", "m/m"), "use m/km or in/mi")
    tenth = cli("iri", profile, "--segment", "0.1mi", "-o", tmp_path / "mi.csv")
    assert tenth.exit_code == 0, tenth.output
    ends = np.loadtxt(tmp_path / "mi.csv", delimiter=",", skiprows=1)[:, 1]
    assert ends[0] == pytest.approx(478.0 + 160.934, abs=1e-3)
    assert_one_line_error(cli("iri", profile, "--segment", "ten"), "--segment")


def test_rut_command_on_profiles_by_station(tmp_path):
    t = np.round(np.arange(-3.5, 3.5 + 1e-9, 0.05), 6)
    rows = []
    for s, depth in ((0.5, 0.010), (1.5, 0.020)):
        z = 0.02 * t + np.where(np.abs(t - 0.9) < 0.4, -depth * (1 - ((t - 0.9) / 0.4) ** 2),
                                0.0)
        rows += [(s, ti, zi) for ti, zi in zip(t, z)]
    f = tmp_path / "profiles.csv"
    np.savetxt(f, np.array(rows), delimiter=",", header="s_m,t_m,z_mean_m", comments="")
    out = tmp_path / "rut.csv"
    result = cli("rut", f, "--lane", "0:3.5", "--lane", "-3.5:0", "-o", out)
    assert result.exit_code == 0, result.output
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    assert out.read_text().splitlines()[0].startswith("s_m,lane_t0_m,lane_t1_m,rut_low_mm")
    left = table[table[:, 1] == 0.0]
    np.testing.assert_allclose(left[:, 5], [10.0, 20.0], atol=0.1)
    right = table[table[:, 1] == -3.5]
    np.testing.assert_allclose(right[:, 5], 0.0, atol=1e-9)
    np.testing.assert_allclose(right[:, 12], 2.0, atol=1e-3)  # the rut-free lane
    se = cli("rut", f, "--lane", "0:3.5", "--method", "straightedge")
    assert se.exit_code == 0 and "20.0" in se.stdout
    assert_one_line_error(cli("rut", f, "--lane", "0-3.5"), "--lane", "T0:T1")
    assert_one_line_error(cli("rut", f, "--lane", "0:3.5", "--method", "laser"),
                          "use wire, straightedge, r48, 3point or mlit")
    # the rut at 0.9 m lies under the 5-point bar's sensor at 0.875 m (10 mm x (1 - 0.0039))
    for method in ("r48", "mlit"):
        out_m = tmp_path / f"rut_{method}.csv"
        assert cli("rut", f, "--lane", "0:3.5", "--method", method, "-o", out_m).exit_code == 0
        got = np.loadtxt(out_m, delimiter=",", skiprows=1)[:, 5]
        expected = [10.0, 20.0] if method == "mlit" else \
            [d * (1 - (0.025 / 0.4) ** 2) for d in (10.0, 20.0)]
        np.testing.assert_allclose(got, expected, atol=0.1)
