"""Comparison with a reference survey: the simulator's true surface, measured as a survey
vehicle would (its own station origin, datum and cross slope), against our run."""

import json

import numpy as np
import pytest
from conftest import simulated_run
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.network.compare import iri_filtered, profile_agreement, stats
from roadmetry.simulate.presets import preset

runner = CliRunner()
SHIFT_M = 2.0  # the reference's station 0 lies 2 m further along the road than ours


@pytest.fixture(scope="module")
def surveyed(tmp_path_factory):
    folder = tmp_path_factory.mktemp("compare")
    sc = preset("demo", 5)
    sc.spacing_m = 0.05
    # a 30 cm footprint: at 400 points/m2 with 3 mm of noise a 10 cm one (the default)
    # holds too few points for the profile's shape (agreement 0.72 against 0.93 with 50 cm)
    sim, out = simulated_run(folder, sc, seed=5, run_args=("--set", "profiles.footprint_m=0.3"))
    surf = sc.surface
    rows = ["station_m,offset_m,height_mm"]
    t = np.round(np.arange(-3.5, 3.5001, 0.05), 3)
    # a profile every metre across the settlement (85 m, left lane) and the pothole
    # (100 m, right lane), on the reference's own datum and with its own tilt
    for s_true in np.arange(76.0, 108.0, 1.0):
        h = 1000 * surf.height(np.full_like(t, s_true), t) + 500.0 + 4.0 * t
        rows += [f"{s_true - SHIFT_M:.2f},{ti:.3f},{hi:.3f}" for ti, hi in zip(t, h)]
    rows.append(f"{90 - SHIFT_M:.2f},3.4,9999")  # a spike the comparison removes
    ref = folder / "reference.csv"
    ref.write_text("\n".join(rows) + "\n")
    # a longitudinal reference along lane 1's right wheel path, 0.1 m apart, its
    # distance 1 m ahead of our stations
    s = np.arange(0.0, 120.0, 0.1)
    prof = folder / "reference_profile.txt"
    np.savetxt(prof, np.column_stack([s + 1.0, surf.height(s, np.full_like(s, -2.625))]),
               fmt="%.4f %.6f")
    return sc, out, ref, prof


def test_station_offset_and_height_agreement(surveyed):
    sc, out, ref, prof = surveyed
    r = runner.invoke(app, ["compare", str(out), str(ref), "-o", str(out / "compare"),
                            "--profile", str(prof), "--lane", "1", "--track", "right"])
    assert r.exit_code == 0, r.output
    summary = json.loads((out / "compare" / "summary.json").read_text())
    assert summary["station_offset_m"] == pytest.approx(SHIFT_M, abs=0.15)
    tr = summary["transverse"]
    # the reference's point profiles against our 1 m cells, whose medians flatten the
    # 2 m settlement and the 0.5 m pothole: close, but shallower (y = 0.8 x)
    assert tr["pearson_r"] >= 0.85 and tr["rmse_mm"] <= 2.5 and abs(tr["bias_mm"]) <= 0.5
    assert 0.75 <= tr["slope"] <= 1.05 and tr["removed"] == 1
    lo = summary["longitudinal"]
    assert lo["lag_m"] == pytest.approx(1.0, abs=0.15)  # the reference runs 1 m ahead
    assert lo["rating"] >= 0.85 and lo["correlation"] >= lo["rating"]
    rows = (out / "compare" / "locations.csv").read_text().splitlines()
    assert len(rows) == 1 + 32
    assert (out / "compare" / "scatter.png").stat().st_size > 10_000
    # the report takes the comparison in
    r = runner.invoke(app, ["report", str(out), "--overwrite"])
    assert r.exit_code == 0, r.output
    html = (out / "report.html").read_text()
    assert "No reference survey compared" not in html and html.count("<img") == 5


def test_our_own_profiles_as_reference_agree_exactly(surveyed, tmp_path):
    sc, out, ref, prof = surveyed
    tp = np.genfromtxt(out / "transverse_profiles.csv", delimiter=",", names=True)
    sel = (tp["s_m"] >= 70) & (tp["s_m"] <= 110)
    rows = ["station_m,offset_m,height_mm"] + [
        f"{s - 3.0:.3f},{t:.3f},{h + 250.0 - 3.0 * t:.3f}"  # another datum and tilt
        for s, t, h in zip(tp["s_m"][sel], tp["t_m"][sel], tp["height_mm"][sel])]
    own = tmp_path / "own.csv"
    own.write_text("\n".join(rows) + "\n")
    r = runner.invoke(app, ["compare", str(out), str(own), "-o", str(tmp_path / "c")])
    assert r.exit_code == 0, r.output
    summary = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert summary["station_offset_m"] == pytest.approx(3.0, abs=0.02)
    tr = summary["transverse"]
    # (the slope 1 within 2 %: each profile is levelled again against ours, and its
    # wheel paths' own roughness tilts that fit a little)
    assert tr["pearson_r"] >= 0.99 and tr["rmse_mm"] <= 0.5 and tr["slope"] == \
        pytest.approx(1.0, abs=0.02)


def test_agreement_of_analytic_profiles():
    dx = 0.25
    x = np.arange(0, 200, dx)
    rng = np.random.default_rng(3)
    h = np.cumsum(rng.normal(0, 0.0005, len(x)))  # a random-walk road
    same = profile_agreement(h, h, dx)
    assert same["rating"] == pytest.approx(1.0, abs=1e-12) and same["lag_m"] == 0
    double = profile_agreement(h, 2 * h, dx)
    assert double["correlation"] == pytest.approx(1.0, abs=1e-12)
    assert double["std_ratio"] == pytest.approx(0.5, abs=1e-12)
    assert double["rating"] == pytest.approx(0.5, abs=1e-12)
    # a pure grade is outside the IRI's waveband: filtered away entirely
    flat = iri_filtered(0.02 * x, dx)
    assert np.max(np.abs(flat)) < 1e-12
    shifted = profile_agreement(h[8:], h[:-8], dx)
    # b = h[:-8] shows h's features 8 samples (2 m) later than a = h[8:] does
    assert shifted["lag_m"] == pytest.approx(2.0) and shifted["rating"] > 0.99


def test_height_statistics_exact():
    x = np.array([1.0, 2.0, 3.0, 4.0, 300.0])
    y = np.array([2.0, 4.0, 6.0, 8.0, 1.0])
    got = stats(x, y)
    assert got["n"] == 4 and got["removed"] == 1
    assert got["slope"] == pytest.approx(2.0) and got["pearson_r"] == pytest.approx(1.0)
    assert got["bias_mm"] == pytest.approx(2.5)
    assert got["rmse_mm"] == pytest.approx(np.sqrt(np.mean(np.array([1, 2, 3, 4.0]) ** 2)))


def test_bad_reference_files(surveyed, tmp_path):
    sc, out, ref, prof = surveyed
    bad = tmp_path / "bad.csv"
    bad.write_text("s,t,z\n1,2,3\n")
    r = runner.invoke(app, ["compare", str(out), str(bad), "-o", str(tmp_path / "c")])
    assert r.exit_code == 2 and "station_m, offset_m, height_mm" in r.stderr
    assert not (tmp_path / "c").exists()
    far = tmp_path / "far.csv"
    far.write_text("station_m,offset_m,height_mm\n50,8.0,1\n50,8.5,2\n50,9.0,3\n")
    r = runner.invoke(app, ["compare", str(out), str(far), "-o", str(tmp_path / "c")])
    assert r.exit_code == 2 and "reach no lane" in r.stderr
