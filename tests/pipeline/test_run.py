"""roadmetry run end to end: a simulated survey against its ground truth, a street full of
clutter, and the real Amsterdam tile."""

import csv
import json
from dataclasses import replace

import laspy
import numpy as np
import pytest
import shapely
from conftest import AMSTERDAM, AMSTERDAM_PATH, simulated_run
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.condition.sections import corrected_iri
from roadmetry.config import RoadmetryConfig
from roadmetry.simulate.objects import Obstacle
from roadmetry.simulate.presets import preset
from roadmetry.simulate.run import write_survey
from roadmetry.simulate.surface import wheel_path_classes

runner = CliRunner()
REQUIRED = ("lane, t_left_m, t_right_m, s_start_m, s_end_m, rut_left_mm, rut_right_mm, "
            "rut_max_mm, iri_left_m_per_km, iri_right_m_per_km, mri_m_per_km, cross_slope_pct, "
            "deformation_area_pct, dh_mm, distress_level_pct, mci, flags").split(", ")


def _rows(path):
    with open(path, encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _f(v):
    return float(v) if v != "" else np.nan


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    sc = preset("demo", 3)
    sc.spacing_m = 0.03
    sim, out = simulated_run(tmp_path_factory.mktemp("demo"), sc, seed=3)
    return sc, sim, out


def test_outputs_and_columns(demo):
    _, _, out = demo
    for name in ("sections.csv", "section_profiles.csv", "transverse_profiles.csv",
                 "longitudinal_profiles.csv",
                 "longitudinal_lane1.erd", "longitudinal_lane2.erd", "lanes.csv",
                 "markings.geojson", "deviation.tif", "deformation_regions.geojson",
                 "deformation_regions.csv", "config.yaml", "log.txt", "summary.json"):
        assert (out / name).exists(), name
    header = (out / "sections.csv").read_text().splitlines()[0].split(",")
    assert set(REQUIRED) <= set(header)
    log = (out / "log.txt").read_text()
    for stage in ("lanes", "reference", "deformation", "profiles", "sections", "total"):
        assert stage in log
    summary = json.loads((out / "summary.json").read_text())
    assert summary["lanes"] == 2 and summary["lanes_source"] == "markings"
    kinds = [m["kind"] for m in summary["markings"]]
    assert kinds == ["solid", "dashed", "solid"]
    # a 3 cm mobile-mapping cloud cannot show cracks: not measured, and it says why
    cracks = summary["cracks"]
    assert cracks["measured"] is False and 25 < cracks["min_width_mm"] < 40
    assert "mm apart" in cracks["reason"]
    assert all(r["crack_ratio_pct"] == "" for r in _rows(out / "sections.csv"))
    assert not (out / "cracks.csv").exists()


def test_rut_depth_per_10_m_section_within_1_mm_of_truth(demo):
    _, sim, out = demo
    truth = np.genfromtxt(sim / "truth" / "rut.csv", delimiter=",", names=True)
    errors = []
    for r in _rows(out / "sections.csv"):
        if float(r["section_m"]) != 10 or float(r["s_end_m"]) - float(r["s_start_m"]) < 10:
            continue
        sel = (truth["lane"] == int(r["lane"]) - 1) & (truth["s_m"] >= float(r["s_start_m"])) \
            & (truth["s_m"] < float(r["s_end_m"]))
        for ours, col in (("rut_right_mm", "wire_low_mm"), ("rut_left_mm", "wire_high_mm")):
            errors.append(_f(r[ours]) - truth[col][sel].mean())
        assert r["flags"] == "", r["flags"]
    errors = np.array(errors)
    assert len(errors) == 48
    assert np.mean(np.abs(errors)) <= 1.0
    assert abs(np.mean(errors)) <= 0.7  # bias, not only scatter


def test_iri_per_100_m_within_10_percent_and_the_erd_gives_it_again(demo, tmp_path):
    _, sim, out = demo
    truth = np.genfromtxt(sim / "truth" / "iri.csv", delimiter=",", names=True)
    rows = [r for r in _rows(out / "sections.csv") if float(r["section_m"]) == 100
            and float(r["s_start_m"]) == 0]
    assert len(rows) == 2
    config = RoadmetryConfig()
    measured_by = json.loads((out / "summary.json").read_text())["profiles"]["noise_measured"]
    assert measured_by == "beside"  # one pass
    for r in rows:
        lane = int(r["lane"]) - 1
        t = truth[(truth["segment_m"] == 100) & (truth["lane"] == lane)
                  & (truth["start_m"] == 0)]
        right, left = t["iri_m_per_km"][np.argsort(t["offset_m"])]
        assert _f(r["iri_right_m_per_km"]) == pytest.approx(right, rel=0.10)
        assert _f(r["iri_left_m_per_km"]) == pytest.approx(left, rel=0.10)
        # ProVAL's round trip at the command line: the ERD, read by `roadmetry iri` (left
        # and right by the header's names), gives each wheel path's IRI of sections.csv
        # (with its noise taken out where the run took it out)
        csv_out = tmp_path / f"iri_lane{lane + 1}.csv"
        got = runner.invoke(app, ["iri", str(out / f"longitudinal_lane{lane + 1}.erd"),
                                  "--segment", "100", "--origin", "0", "-o", str(csv_out)])
        assert got.exit_code == 0, got.output
        cli = _rows(csv_out)[0]
        assert float(cli["end_m"]) == 100.0  # the first segment ends where the section does
        for side in ("left", "right"):
            noise = _f(r[f"iri_noise_{side}_m_per_km"])
            assert 0 < noise < 0.5 * float(cli[f"iri_{side}_m_per_km"])
            again = corrected_iri(float(cli[f"iri_{side}_m_per_km"]), noise, config.profiles,
                                  source=measured_by)
            assert again == pytest.approx(_f(r[f"iri_{side}_m_per_km"]), abs=2e-3)

def _rerun(sim, out, setting):
    """The demo's survey run again into ``out`` with one ``--set`` setting."""
    result = runner.invoke(app, ["run", str(sim / "cloud.laz"), "--path",
                                 str(sim / "centreline.csv"), "-o", str(out), "--set", setting])
    assert result.exit_code == 0, result.output
    return out


def _transverse_error(sc, out):
    """Pearson r and RMS difference (mm) of lane 1's station profiles against the truth."""
    rows = np.genfromtxt(out / "transverse_profiles.csv", delimiter=",", names=True)
    keep = rows["lane"] == 1
    s, t, h = rows["s_m"][keep], rows["t_m"][keep], rows["height_mm"][keep]
    # the frame's offsets are the centreline's: the same as the simulator's t
    z = sc.surface.height(s, t)
    lo, hi = sc.surface.lanes[0]
    edge = lambda e: sc.surface.height(s, np.full_like(s, e))  # noqa: E731
    true_rel = 1000 * (z - (edge(lo) + (edge(hi) - edge(lo)) * (t - lo) / (hi - lo)))
    return np.corrcoef(h, true_rel)[0, 1], float(np.sqrt(np.mean((h - true_rel) ** 2)))


def test_transverse_heights_correlate_with_truth(demo):
    sc, _, out = demo
    assert _transverse_error(sc, out)[0] >= 0.95


def test_profiles_from_robust_means_are_less_noisy_than_from_medians(demo, tmp_path):
    # on Gaussian noise the median's standard error is 1.25 times the mean's; here (3 mm
    # noise, 3 cm spacing) the profiles' RMS error is 0.75 mm against 0.89 mm
    sc, sim, out = demo
    med = _rerun(sim, tmp_path / "median", "profiles.cell_height=median")
    (r_rob, e_rob), (r_med, e_med) = _transverse_error(sc, out), _transverse_error(sc, med)
    assert r_rob > r_med >= 0.95
    assert e_rob < e_med / 1.1
    # the longitudinal profiles too: a sample the mean of its band's points, robustly,
    # against the median of its cells' medians (0.72 mm of noise against 0.85 mm)
    n_rob, n_med = _longitudinal_noise_mm(sc, out), _longitudinal_noise_mm(sc, med)
    assert n_rob < n_med / 1.1


def _longitudinal_noise_mm(sc, out):
    """RMS of the longitudinal profiles' error against the truth at their own stations
    and offsets, less its running mean over 5 m (the frame's long-wave offset)."""
    lp = np.genfromtxt(out / "longitudinal_profiles.csv", delimiter=",", names=True)
    errors = []
    for lane in np.unique(lp["lane"]):
        k = lp["lane"] == lane
        for side in ("right", "left"):
            e = lp[f"{side}_z_m"][k] - sc.surface.height(lp["s_m"][k], lp[f"{side}_t_m"][k])
            e = e[np.isfinite(e)]
            errors.append(e - np.convolve(e, np.ones(21) / 21, mode="same"))
    e = np.concatenate([x[10:-10] for x in errors])
    return 1000 * float(np.sqrt(np.mean(e ** 2)))


def test_settlement_and_pothole_found_no_false_regions(demo):
    sc, _, out = demo
    regions = json.loads((out / "deformation_regions.geojson").read_text())["features"]
    found = [shapely.geometry.shape(f["geometry"]) for f in regions]
    kinds = [f["properties"]["kind"] for f in regions]
    thr = 0.010
    truth_polys = []
    for dep in sc.surface.depressions:
        ss, tt = np.meshgrid(np.arange(dep.station_m - 3, dep.station_m + 3, 0.02),
                             np.arange(dep.offset_m - 3, dep.offset_m + 3, 0.02),
                             indexing="ij")
        deep = -dep.height(ss, tt) >= thr
        x, y = sc.alignment.to_world(ss[deep], tt[deep])
        cells = [shapely.box(a - 0.01, b - 0.01, a + 0.01, b + 0.01) for a, b in zip(x, y)]
        truth_polys.append(shapely.union_all(cells))
    for dep, poly in zip(sc.surface.depressions, truth_polys):
        best = max(found, key=lambda g: g.intersection(poly).area)
        iou = best.intersection(poly).area / best.union(poly).area
        assert iou >= 0.5, (dep, iou)
        assert kinds[found.index(best)] == ("pothole" if dep.kind == "pothole" else "depression")
    # the other regions lie where the surface truly deforms (the ruts): at most one
    # false region per 100 m of lane
    from roadmetry.simulate.score import score

    scores = score(sc, demo[1], out)
    assert scores["settlements_found_pct"] == 100.0
    assert scores["false_regions_per_100m_lane"] <= 1.0


def _street(folder, clutter: bool):
    sc = preset("demo", 5)
    # a new street (class A): class B and C wheel paths have dips over 10 mm of their own
    sc.surface = replace(sc.surface, wheel_path_gd0=wheel_path_classes("AAAA"),
                         ruts=(), depressions=(), marking_mm=2.0, roadside=True,
                         curb_mm=150.0, sidewalk_m=2.0, shoulder_m=0.3)
    if clutter:
        sc.obstacles = (Obstacle("vehicle", 30.0, -5.3, 4.4, 1.8, 1.5),  # on the sidewalk
                        Obstacle("vehicle", 70.0, 1.75, 4.6, 1.9, 1.6, pass_id=1),  # in a lane
                        Obstacle("debris", 50.0, -1.5, 0.4, 0.3, 0.12),
                        Obstacle("pole", 90.0, 4.6, 0.16, 0.16, 6.0, shape="cylinder"))
    sc.spacing_m = 0.03
    sim = folder / ("sim_clutter" if clutter else "sim_clear")
    sim.mkdir()
    write_survey(sc, sim, seed=5)
    out = folder / ("run_clutter" if clutter else "run_clear")
    result = runner.invoke(app, ["run", str(sim / "cloud.laz"), "--path",
                                 str(sim / "centreline.csv"), "-o", str(out)])
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def street(tmp_path_factory):
    folder = tmp_path_factory.mktemp("street")
    return _street(folder, True), _street(folder, False)


def test_clutter_causes_no_rut_or_deformation(street):
    out, clear = street
    summary = json.loads((out / "summary.json").read_text())
    # the markings at +-3.5 m are found, the bright curbs at +-3.8 m are not
    assert [round(m["mean_t_m"], 1) for m in summary["markings"]] == [-3.5, 0.0, 3.5]
    rows = [r for r in _rows(out / "sections.csv") if float(r["section_m"]) == 10]
    same = [r for r in _rows(clear / "sections.csv") if float(r["section_m"]) == 10]
    assert len(rows) == len(same) == 24
    for r, c in zip(rows, same):
        near_car = float(r["lane"]) == 2 and float(r["s_start_m"]) <= 72 \
            and float(r["s_end_m"]) >= 68
        near_debris = float(r["lane"]) == 1 and float(r["s_start_m"]) in (40, 50)  # at 50 m
        assert ("object_on_road" in r["flags"]) == (near_car or near_debris), r
        # the same road without the clutter: the same rut depths and no deformation
        assert _f(r["rut_max_mm"]) == pytest.approx(_f(c["rut_max_mm"]), abs=1.0), (r, c)
        assert _f(r["deformation_area_pct"]) < 2.0, r
    regions = json.loads((out / "deformation_regions.geojson").read_text())["features"]
    assert len(regions) <= 2  # at most one false region per 100 m of lane


def test_real_amsterdam_tile(tmp_path):
    # the street has no lane markings; its paved part lies 0.7 to 5.4 m right of the
    # digitised centreline, up to the gutter (read off the grid): two lanes given
    out = tmp_path / "ams"
    result = runner.invoke(app, ["run", str(AMSTERDAM), "--path", str(AMSTERDAM_PATH),
                                 "--crs", "EPSG:7415", "-o", str(out),
                                 "--lanes=-5.4,-3.0,-0.7"])
    assert result.exit_code == 0, result.output
    rows = [r for r in _rows(out / "sections.csv") if float(r["section_m"]) == 10]
    assert len(rows) == 16  # 76 m, two lanes, the corner included
    straight = [r for r in rows if float(r["s_end_m"]) <= 40]  # before the corner
    slopes = np.array([_f(r["cross_slope_pct"]) for r in straight])
    ruts = np.array([_f(r["rut_max_mm"]) for r in straight])
    assert np.all((slopes < 0) & (slopes > -5.0))  # falling 2-4 % to the gutter
    assert np.all((ruts >= 0.0) & (ruts <= 30.0))
    # its first 20 m read sound: the fine cells' noise (2 mm near the scanner, 9-11 mm at
    # the far gutter, heavy-tailed) put 9-19 % of these sections' cells beyond 10 mm one
    # by one, and 18 small "potholes", "depressions" and heaves there
    first = [r for r in rows if float(r["s_end_m"]) <= 20]
    assert len(first) == 4 and all(_f(r["deformation_area_pct"]) <= 1.0 for r in first)
    regions = json.loads((out / "deformation_regions.geojson").read_text())["features"]
    assert min(f["properties"]["s_m"] for f in regions) > 20.0
    assert len(regions) <= 35  # 67 one cell at a time
    # through the corner the cloud comes in strips 2 m long with 1 m gaps, 30-70 mm apart
    # in height: those sections (and no straight one) flagged
    gappy = {(r["lane"], float(r["s_start_m"])) for r in rows if "gaps" in r["flags"]}
    assert gappy == {("1", 40.0), ("1", 50.0), ("1", 60.0), ("2", 50.0), ("2", 60.0)}
    for name in ("deviation.tif", "deformation_regions.geojson", "longitudinal_lane1.erd"):
        assert (out / name).exists()
    bad = runner.invoke(app, ["run", str(AMSTERDAM), "--path", str(AMSTERDAM_PATH), "--crs",
                              "EPSG:7415", "-o", str(tmp_path / "b"), "--lanes=3,0"])
    assert bad.exit_code == 2 and "rising from right to left" in bad.stderr
    assert not (tmp_path / "b").exists()


def test_deviation_per_point(demo, tmp_path):
    import laspy

    sc, sim, _ = demo
    out = _rerun(sim, tmp_path / "pts", "run.point_deviation=true")
    las = laspy.read(out / "points.laz")
    dev = np.asarray(las.deviation_m)
    s, t = np.asarray(las.station_m), np.asarray(las.offset_m)
    # at the pothole's centre the points sit about 35 mm below the pavement around it (3 mm
    # noise; the class C roughness there leaves that pavement a few mm off the reference)
    pot = sc.surface.depressions[1]
    d = np.hypot(s - pot.station_m, t - pot.offset_m)
    near, ring = d < 0.1, (d > 0.4) & (d < 1.0)
    assert near.sum() > 10
    assert abs(np.median(dev[ring])) < 0.005
    assert np.median(dev[near]) - np.median(dev[ring]) == \
        pytest.approx(-pot.depth_mm / 1000, abs=0.003)
    # on intact pavement between the wheel paths the deviation is the noise and roughness
    flat = (np.abs(t - 1.75) < 0.2) & (s > 20) & (s < 60)
    assert abs(np.nanmedian(dev[flat])) < 0.002


def test_section_rut_on_its_median_profile_or_the_mean_of_its_stations(demo, tmp_path):
    from roadmetry.measures.rutting import wire_rut

    _, sim, out = demo
    # this 3 cm cloud's stations are not quiet enough (0.27 mm > 0.2): each section's rut
    # is that of its profile, the stations' median, as section_profiles.csv has it
    prof = np.genfromtxt(out / "section_profiles.csv", delimiter=",", names=True)
    for r in [r for r in _rows(out / "sections.csv") if float(r["section_m"]) == 10][:6]:
        sel = (prof["section_m"] == 10) & (prof["lane"] == int(r["lane"])) \
            & (prof["s_start_m"] == float(r["s_start_m"]))
        rut = wire_rut(prof["t_m"][sel], prof["height_mm"][sel] / 1000,
                       (float(r["t_right_m"]), float(r["t_left_m"])))
        assert rut.depth_mm == pytest.approx(_f(r["rut_max_mm"]), abs=0.02)
    # taken as quiet, the mean of its stations' own ruts, wheel path by wheel path
    each = _rerun(sim, tmp_path / "each", "profiles.station_noise_mm=1")
    tp = np.genfromtxt(each / "transverse_profiles.csv", delimiter=",", names=True)
    for r in [r for r in _rows(each / "sections.csv") if float(r["section_m"]) == 10][:6]:
        lane, a = int(r["lane"]), float(r["s_start_m"])
        edges = (float(r["t_right_m"]), float(r["t_left_m"]))
        # (unsmoothed here: the run smooths each a little, so the noise lifts these more)
        per = [wire_rut(tp["t_m"][k], tp["height_mm"][k] / 1000, edges)
               for s in np.arange(a + 0.5, a + 10.0, 1.0)
               for k in [(tp["lane"] == lane) & (np.abs(tp["s_m"] - s) < 1e-6)]]
        for side, col in (("low", "rut_right_mm"), ("high", "rut_left_mm")):
            mean = np.mean([getattr(p, side).depth_mm for p in per])
            assert mean - 1.0 < _f(r[col]) <= mean + 0.1


@pytest.mark.parametrize("setting", ["sections.lengths_m=[10,0]", "grid.ring_cell_m=[0,0.25]"])
def test_bad_section_lengths_are_refused_before_anything_is_written(tmp_path, setting):
    out = tmp_path / "o"
    result = runner.invoke(app, ["run", str(AMSTERDAM), "--path", str(AMSTERDAM_PATH), "--crs",
                                 "EPSG:7415", "-o", str(out), "--set", setting])
    assert result.exit_code == 2
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    name = setting.split("=")[0]
    assert len(lines) == 1 and name in lines[0] and "> 0 m" in lines[0]
    assert not out.exists()


def test_two_passes_measure_the_noise_from_their_differences(demo, tmp_path):
    """The demo's road surveyed twice (the second pass's points simulated with another
    seed, point_source_id 2): the noise of the longitudinal profiles is measured from the
    passes, taken out, and the IRI stays within 10 % of the truth; the passes see the
    points' white noise as the split beside the line does."""
    sc, sim, _ = demo
    again = tmp_path / "again"
    again.mkdir()
    write_survey(sc, again, seed=8)
    a, b = laspy.read(sim / "cloud.laz"), laspy.read(again / "cloud.laz")
    assert np.allclose(a.header.scales, b.header.scales) and \
        np.allclose(a.header.offsets, b.header.offsets)
    second = b.points.array.copy()
    second["point_source_id"] = 2
    both = laspy.LasData(a.header)
    both.points = laspy.ScaleAwarePointRecord(np.concatenate([a.points.array, second]),
                                              a.header.point_format, a.header.scales,
                                              a.header.offsets)
    both.write(tmp_path / "two.laz")
    noise = {}
    for how in ("passes", "beside"):
        out = tmp_path / how
        result = runner.invoke(app, ["run", str(tmp_path / "two.laz"), "--path",
                                     str(sim / "centreline.csv"), "-o", str(out),
                                     "--set", f"profiles.noise_estimate={how}"])
        assert result.exit_code == 0, result.output
        summary = json.loads((out / "summary.json").read_text())
        assert summary["profiles"]["noise_measured"] == how
        rows = [r for r in _rows(out / "sections.csv") if float(r["section_m"]) == 100
                and float(r["s_start_m"]) == 0]
        truth = np.genfromtxt(sim / "truth" / "iri.csv", delimiter=",", names=True)
        got = []
        for r in rows:
            t = truth[(truth["segment_m"] == 100) & (truth["lane"] == int(r["lane"]) - 1)
                      & (truth["start_m"] == 0)]
            right, left = t["iri_m_per_km"][np.argsort(t["offset_m"])]
            assert _f(r["iri_right_m_per_km"]) == pytest.approx(right, rel=0.10)
            assert _f(r["iri_left_m_per_km"]) == pytest.approx(left, rel=0.10)
            got += [_f(r["iri_noise_right_m_per_km"]), _f(r["iri_noise_left_m_per_km"])]
        noise[how] = np.array(got)
    # white noise alone: both ways see about the same (a 10 cm footprint of two passes)
    assert np.all(noise["passes"] > 0)
    assert np.median(noise["passes"] / noise["beside"]) == pytest.approx(1.0, abs=0.2)


def test_unmarked_street_lanes_inside_the_kerbs_parked_cars_not_ruts(tmp_path):
    # no paint: the carriageway is found between the parking strips (cars stand there) and
    # inside the kerbs, two lanes of 3 m by the stated rule; a van parked against the lane's
    # edge neither tilts its transverse profiles nor reads as a rut
    from conftest import ROOT

    sc = preset(str(ROOT / "tests" / "data" / "scenarios" / "unmarked-street.yaml"), 0)
    sim, out = simulated_run(tmp_path, sc, seed=0)
    lanes = np.genfromtxt(out / "lanes.csv", delimiter=",", names=True)
    for name, truth in (("edge_0_t_m", -3.0), ("edge_1_t_m", 0.0), ("edge_2_t_m", 3.0)):
        np.testing.assert_allclose(lanes[name], truth, atol=0.11)
    truth = np.genfromtxt(sim / "truth" / "rut.csv", delimiter=",", names=True)
    rows = [r for r in _rows(out / "sections.csv") if float(r["section_m"]) == 10]
    assert all("lanes_assumed" in r["flags"] for r in rows)
    checked = 0
    for r in rows:
        s0, k = float(r["s_start_m"]), int(r["lane"]) - 1
        inside = (truth["lane"] == k) & (truth["s_m"] >= s0) & (truth["s_m"] < s0 + 10)
        if inside.sum() < 10 or r["rut_max_mm"] == "":
            continue  # the frame's ends, past the simulated road
        checked += 1
        for side, col in (("right", "wire_low_mm"), ("left", "wire_high_mm")):
            assert abs(float(r[f"rut_{side}_mm"]) - truth[col][inside].mean()) < 1.5, r
    assert checked >= 10
