"""The network database: two surveys of one road a year apart, the second with deeper
ruts and its stations starting 3 m further along; matched, trended, ranked; re-adding
is idempotent and a failed add leaves the database as it was."""

import hashlib
import json
from dataclasses import replace

import numpy as np
import pyogrio
import pytest
from conftest import postgres_url, simulated_run
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.network.database import rank
from roadmetry.simulate.presets import preset

runner = CliRunner()
START_M = 3.0  # the second survey's path starts 3 m further along the road


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("network")
    a = preset("demo", 6)
    a.spacing_m = 0.05
    (folder / "a").mkdir()
    _, run_a = simulated_run(folder / "a", a, seed=6)
    b = preset("demo", 6)
    b.spacing_m = 0.05
    b.surface = replace(b.surface, ruts=tuple(
        replace(r, depth_mm=tuple(1.5 * d for d in r.depth_mm)) for r in b.surface.ruts))
    (folder / "b").mkdir()
    sim_b, _ = simulated_run(folder / "b", b, seed=7, run_args=["--set", "report.html=false"])
    # the second crew's centreline starts 3 m later: its stations are 3 m short of ours
    xy = np.loadtxt(sim_b / "centreline.csv", delimiter=",", skiprows=1)
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    keep = along >= START_M - 1e-9
    path_b = folder / "b" / "late_start.csv"
    np.savetxt(path_b, xy[keep], delimiter=",", header="x,y", comments="", fmt="%.4f")
    run_b = folder / "b" / "run_late"
    r = runner.invoke(app, ["run", str(sim_b / "cloud.laz"), "--path", str(path_b), "-o",
                            str(run_b), "--set", "report.html=false"])
    assert r.exit_code == 0, r.output
    return folder, run_a, run_b


@pytest.fixture(scope="module", params=["gpkg", "postgis"])
def network(request, runs):
    folder, run_a, run_b = runs
    if request.param == "gpkg":
        db = str(folder / "net.gpkg")
    else:
        import psycopg

        db = postgres_url()
        with psycopg.connect(db, autocommit=True) as conn:
            conn.execute("DROP TABLE IF EXISTS trends, sections, profiles, surveys, "
                         "roadmetry_meta CASCADE")
    for run, day in ((run_a, "2025-05-01"), (run_b, "2026-05-01")):
        r = runner.invoke(app, ["db", "add", str(run), "--road", "Demo St", "--date", day,
                                "--db", db])
        assert r.exit_code == 0, r.output
    return db, run_a, run_b


def _rows(db, layer):
    from roadmetry.network.database import open_store

    with open_store(db) as store:
        return store.rows(layer)


def _column(db, layer, name):
    return np.array([r[name] for r in _rows(db, layer)])


def _fingerprint(db):
    if "://" not in db:
        return hashlib.sha256(open(db, "rb").read()).hexdigest()
    return json.dumps({layer: sorted(json.dumps(r, sort_keys=True, default=str)
                                     for r in _rows(db, layer))
                       for layer in ("surveys", "sections", "trends")})


def test_second_survey_matched_to_the_first(network):
    db, run_a, run_b = network
    if "://" not in db:
        assert set(dict(pyogrio.list_layers(db))) == {"surveys", "sections", "profiles",
                                                      "trends", "roadmetry_meta"}
        assert pyogrio.read_info(db, layer="trends")["geometry_type"] == "MultiPolygon"
    surveys = {k: [r[k] for r in sorted(_rows(db, "surveys"), key=lambda r: r["date"])]
               for k in ("date", "station_offset_m")}
    assert list(surveys["date"]) == ["2025-05-01", "2026-05-01"]
    assert surveys["station_offset_m"][0] == 0.0
    # found from 1 m cells: to a fraction of a cell (sections are matched by 10 m)
    assert surveys["station_offset_m"][1] == pytest.approx(START_M, abs=0.3)


def test_trends_show_the_ruts_deepening(network):
    db, run_a, run_b = network
    t = {k: _column(db, "trends", k) for k in ("section_m", "surveys", "lane",
                                                "s_common_start_m", "rut_max_mm_per_year",
                                                "rut_max_mm_latest")}
    sel = (t["section_m"] == 10) & (t["surveys"] == 2) & (t["lane"] == 1) & \
        (t["s_common_start_m"] >= 10) & (t["s_common_start_m"] <= 100)
    assert sel.sum() >= 8
    rate = t["rut_max_mm_per_year"][sel]
    # ruts 1.5 times deeper a year later: the rate is how much deeper the truth's lane 1
    # rut depth (the deeper wheel path's, per metre, over the section) is in the second
    # survey (the wire rests on the roughness too, so not quite a third of the latest)
    a, b = (np.genfromtxt(run.parent / "sim" / "truth" / "rut.csv", delimiter=",",
                          names=True) for run in (run_a, run_b))
    true_rate = []
    for s0 in t["s_common_start_m"][sel]:
        depth = [np.mean(np.maximum(x["wire_low_mm"], x["wire_high_mm"])[
            (x["lane"] == 0) & (x["s_m"] >= s0) & (x["s_m"] < s0 + 10)]) for x in (a, b)]
        true_rate.append(depth[1] - depth[0])
    # (each survey's 10 m rut depth, on the section's median profile at 400 points/m2 and
    # 3 mm of noise beside a class C wheel path, within 1-2 mm: the difference of two
    # within 1.3 mm on average, 4.2 mm at worst)
    err = np.abs(rate - np.array(true_rate))
    assert err.mean() <= 1.5 and err.max() <= 4.5, (rate, true_rate)
    assert np.all(rate > 1.0)


def test_rank_and_idempotent_add_and_failed_add(network):
    db, run_a, run_b = network
    worst = rank(db, "rut_max_mm", top=5)
    assert len(worst) == 5 and all(w["date"] == "2026-05-01" for w in worst)
    depths = [w["rut_max_mm"] for w in worst]
    assert depths == sorted(depths, reverse=True)
    assert rank(db, "mci", top=3)[0]["mci"] == min(r["mci"] for r in rank(db, "mci", top=500))
    r = runner.invoke(app, ["db", "rank", "--db", str(db), "--measure", "rut_max_mm_per_year",
                            "--top", "3"])
    assert r.exit_code == 0 and "Demo St" in r.output
    n_sections = len(_rows(db, "sections"))
    r = runner.invoke(app, ["db", "add", str(run_b), "--road", "Demo St", "--date",
                            "2026-05-01", "--db", str(db)])
    assert r.exit_code == 0, r.output
    assert len(_rows(db, "surveys")) == 2 and len(_rows(db, "sections")) == n_sections
    before = _fingerprint(db)
    r = runner.invoke(app, ["db", "add", str(run_b / "nowhere"), "--road", "Demo St",
                            "--date", "2027-05-01", "--db", str(db)])
    assert r.exit_code == 2 and "not a finished `roadmetry run` folder" in r.stderr
    r = runner.invoke(app, ["db", "add", str(run_b), "--road", "Demo St", "--date",
                            "May 2027", "--db", str(db)])
    assert r.exit_code == 2 and "YYYY-MM-DD" in r.stderr
    r = runner.invoke(app, ["db", "rank", "--db", str(db), "--measure", "colour"])
    assert r.exit_code == 2 and "not in the database" in r.stderr
    assert _fingerprint(db) == before
