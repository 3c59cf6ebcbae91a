"""Pass-to-pass alignment: exact shifts on analytic grids, recovery of known shifts,
heights and rolls, the robust consensus, and a car-roof survey whose passes are
several centimetres apart."""

import json
from dataclasses import replace

import numpy as np
import pytest
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.road.path import read_path
from roadmetry.simulate.presets import from_yaml
from roadmetry.simulate.run import write_survey
from roadmetry.simulate.score import score
from roadmetry.surface.align import align_passes, consensus, match_window, shift_rows

T = -4.0 + 0.05 * (np.arange(160) + 0.5)


def road(t):
    """A crowned two-lane cross-section with four 30 mm ruts."""
    z = -0.02 * np.abs(t)
    for c in (-2.6, -0.9, 0.9, 2.6):
        z = z - 0.03 * np.exp(-0.5 * ((t - c) / 0.25) ** 2)
    return z


def test_shift_rows_exact_on_cells_and_lines():
    z = np.tile(np.arange(10.0), (3, 1))
    t = np.arange(10) * 0.05
    out = shift_rows(z, t, np.array([0.05, -0.1, 0.025]))
    assert np.array_equal(out[0, :9], np.arange(1.0, 10.0)) and np.isnan(out[0, 9])
    assert np.array_equal(out[1, 2:], np.arange(0.0, 8.0)) and np.isnan(out[1, :2]).all()
    assert np.allclose(out[2, :9], np.arange(9) + 0.5)  # linear: exact at half a cell
    h = shift_rows(z, t, np.zeros(3), dz=np.array([1.0, 0, 0]), roll=np.array([0, 2.0, 0]))
    assert np.allclose(h[0], np.arange(10.0) - 1) and np.allclose(h[1], np.arange(10.0) - 2 * t)


@pytest.mark.parametrize("dt", [0.0, 0.02, -0.08, 0.13, -0.275])
def test_match_window_recovers_shift_height_and_roll(dt):
    zc = np.tile(road(T), (20, 1))
    zp = np.tile(road(T - dt) + 0.015 - 0.002 * T, (20, 1))  # features at t + dt, lifted, rolled
    d, dz, roll, before, after, sharp = match_window(zp, zc, T)
    assert d == pytest.approx(dt, abs=5e-4)
    assert dz == pytest.approx(0.015 - 0.002 * dt, abs=2e-4)  # the roll about the shifted axis
    assert roll == pytest.approx(-0.002, abs=1e-4)
    assert after < 2e-4 and (dt == 0.0 or before > 5 * after) and sharp > 0


def test_align_passes_with_noise_drift_and_a_car():
    rng = np.random.default_rng(0)
    s = np.arange(200) + 0.5
    true = {1: (0.05, 0.01, 0.001, 0.0002), 2: (-0.08, -0.02, -0.002, -0.0003),
            3: (0.03, 0.01, 0.001, 0.0)}
    zs, counts = {}, {}
    for p, (dt, dz, roll, drift) in true.items():
        shift = dt + drift * (s - 100)
        zs[p] = road(T[None, :] - shift[:, None]) + dz + roll * T[None, :] \
            + rng.normal(0, 0.005, (len(s), len(T)))
        counts[p] = np.full(zs[p].shape, 3)
    zs[2][50:55, 20:60] += 1.4  # a car beside the road in one pass
    result = align_passes(zs, counts, s, T)
    shift = {p: true[p][0] + true[p][3] * (s - 100) for p in true}
    mean_shift = np.mean(list(shift.values()), axis=0)
    mean_dz = np.mean([v[1] for v in true.values()])
    mean_roll = np.mean([v[2] for v in true.values()])
    for p in true:
        dt, dz, roll = result[p].at(s)
        assert np.max(np.abs(dt - (shift[p] - mean_shift))) < 0.01
        assert np.max(np.abs(dz - (true[p][1] - mean_dz))) < 0.0015
        assert np.max(np.abs(roll - (true[p][2] - mean_roll))) < 0.0005
    assert all(np.nanmedian(c.rms_after_m) < np.nanmedian(c.rms_before_m)
               for c in result.values())


def test_consensus_leaves_out_what_one_pass_saw():
    a, b, c = np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3))
    b[0, 1] = 1.5  # a car in pass b
    n = np.ones((1, 3))
    assert np.allclose(consensus([a, b, c], [n, n, n]), [[0, 0.5, 0]])
    z, kept = consensus([a, b, c], [n, n, n], outlier_m=0.05, masks=True)
    assert np.allclose(z, 0) and not kept[1][0, 1] and kept[0].all()
    z2 = consensus([a + 0.01, b], [n, 2 * n], outlier_m=0.05)  # two passes: the lower one
    assert np.allclose(z2, [[0.01 * 1 / 3, 0.01, 0.01 * 1 / 3]])


ROAD = """
name: two passes apart
length_m: 50
alignment: [{straight: 50}]
lanes_m: [-3.5, 0, 3.5]
cross_slope_pct: 2.0
ruts:
  - {offset_m: -2.625, stations_m: [0, 50], depth_mm: [30, 30], width_m: 0.6}
  - {offset_m: -0.875, stations_m: [0, 50], depth_mm: [25, 25], width_m: 0.8}
  - {offset_m: 0.875, stations_m: [0, 50], depth_mm: [25, 25], width_m: 0.8}
  - {offset_m: 2.625, stations_m: [0, 50], depth_mm: [30, 30], width_m: 0.6}
roughness: A
survey: {sensor: vlp16, round_trips: 1, pose_error_m: 0.1}
"""


@pytest.fixture(scope="module")
def apart(tmp_path_factory):
    folder = tmp_path_factory.mktemp("apart")
    f = folder / "road.yaml"
    f.write_text(ROAD)
    sc = from_yaml(f, seed=4)
    sc.lidar = replace(sc.lidar, azimuth_step_deg=0.4)
    sim = folder / "sim"
    sim.mkdir()
    write_survey(sc, sim, seed=4)
    runs = {}
    for name, extra in (("aligned", ["--set", "run.point_deviation=true"]),
                        ("as_mapped", ["--set", "align.enabled=false"])):
        out = folder / name
        r = CliRunner().invoke(app, ["run", str(sim / "cloud.laz"), "--path",
                                     str(sim / "centreline.csv"), "-o", str(out), *extra])
        assert r.exit_code == 0, r.output
        runs[name] = out
    return sc, sim, runs


def test_survey_passes_aligned_by_their_true_pose_errors(apart):
    sc, sim, runs = apart
    summary = json.loads((runs["aligned"] / "summary.json").read_text())
    got = summary["pass_alignment"]
    # the road runs east: the offset t is world y; the pose error is the estimated pose
    # minus the true one, the same for every point of a revolution
    err = {}
    for p in (1, 2):
        true = read_path(sim / "trajectories" / f"pass{p}_true.txt")
        est = read_path(sim / "trajectories" / f"pass{p}_estimated.txt")
        err[p] = (np.median(est.xy[:, 1] - true.xy[:, 1]), np.median(est.z - true.z))
    rel_dt = err[1][0] - err[2][0]
    rel_dz = err[1][1] - err[2][1]
    assert abs(rel_dt) > 0.03  # the passes really are apart
    ours_dt = (got["1"]["dt_median_mm"] - got["2"]["dt_median_mm"]) / 1000
    ours_dz = (got["1"]["dz_median_mm"] - got["2"]["dz_median_mm"]) / 1000
    assert ours_dt == pytest.approx(rel_dt, abs=0.015)
    assert ours_dz == pytest.approx(rel_dz, abs=0.005)
    assert (runs["aligned"] / "pass_alignment.csv").exists()
    assert (runs["aligned"] / "profile_grid_pass_2.tif").exists()


def test_aligned_passes_measure_ruts_better_than_as_mapped(apart):
    sc, sim, runs = apart
    aligned = score(sc, sim, runs["aligned"])
    mapped = score(sc, sim, runs["as_mapped"])
    # as mapped, the passes' ruts lie 11 cm apart and their heights 3 cm: averaged, the
    # ruts come out shallower and the profiles less like the truth's (r 0.87 against 0.78
    # from the cells' robust means, 0.86 against 0.63 from their medians)
    assert aligned["rut_mae_mm"] <= 1.2 and mapped["rut_mae_mm"] >= 1.4
    assert abs(aligned["rut_bias_mm"]) < abs(mapped["rut_bias_mm"])
    assert aligned["transverse_r"] >= 0.85
    assert mapped["transverse_r"] <= aligned["transverse_r"] - 0.05
    assert aligned["false_regions_per_100m_lane"] <= 1.0


def test_points_of_each_pass_deviate_from_the_aligned_reference_alike(apart):
    import laspy

    sc, sim, runs = apart
    las = laspy.read(runs["aligned"] / "points.laz")
    dev = np.asarray(las["deviation_m"])
    t = np.asarray(las["offset_m"])
    s = np.asarray(las["station_m"])
    pid = np.asarray(las.point_source_id)
    # between the ruts, on intact pavement: each pass's points read the surface at 0
    between = (np.abs(np.abs(t) - 1.75) < 0.3) & (s > 5) & (s < 45) & np.isfinite(dev)
    med = [float(np.median(dev[between & (pid == p)])) for p in (1, 2)]
    assert all(abs(m) < 0.004 for m in med)  # the passes lie 3 cm apart as mapped
