"""Dask distributed: a survey's station windows as tasks give the outputs of one process,
also when a worker process dies mid-run; a network's surveys from a manifest on a local
cluster, a bad survey failing alone, a re-run skipping what the database holds."""

import filecmp
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import simulated_run
from typer.testing import CliRunner

distributed = pytest.importorskip("distributed")

from roadmetry.cli import app  # noqa: E402
from roadmetry.cluster import cluster_client, scheduler_address  # noqa: E402
from roadmetry.config import load_config  # noqa: E402
from roadmetry.errors import ConfigError  # noqa: E402
from roadmetry.network.database import open_store  # noqa: E402
from roadmetry.pipeline import RunInputs, run  # noqa: E402
from roadmetry.simulate.presets import preset  # noqa: E402

runner = CliRunner()
SAME = ["sections.csv", "section_profiles.csv", "deformation_regions.csv",
        "transverse_profiles.csv", "longitudinal_profiles.csv", "lanes.csv", "grid.csv",
        "longitudinal_lane1.erd", "longitudinal_lane2.erd"]


@pytest.fixture(scope="module")
def demo_sparse(tmp_path_factory):
    """The demo road at 5 cm spacing run in one process with 5 m station windows: the
    settlement at 85 m and the pothole at 100 m lie across window borders."""
    folder = tmp_path_factory.mktemp("cluster")
    sc = preset("demo", 1)
    sc.spacing_m = 0.05
    sim, one = simulated_run(folder, sc, seed=1, run_args=[
        "--set", "report.html=false", "--set", "run.window_m=5"])
    return sim, one


class DieOnce(distributed.WorkerPlugin):
    """Kills the worker process (as kill -9 would) when it starts its first window task,
    once in the whole cluster (a marker file says it happened)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def setup(self, worker):
        self.worker = worker

    def transition(self, key, start, finish, **kwargs):
        name = key if isinstance(key, str) else str(key)
        if finish == "executing" and "roadmetry-grid-window" in name and \
                not os.path.exists(self.marker):
            open(self.marker, "w").close()
            os._exit(9)


def test_windows_on_a_cluster_equal_one_process_with_a_worker_killed(demo_sparse, tmp_path):
    import cloudpickle

    sim, one = demo_sparse
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    cfg = load_config(None, {"report.html": False, "run.window_m": 5})
    marker = tmp_path / "died"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster, \
            distributed.Client(cluster, set_as_default=False) as client:
        client.register_plugin(DieOnce(marker))
        before = set(client.scheduler_info()["workers"])
        result = run(RunInputs(sim / "cloud.laz", sim / "centreline.csv"), cfg,
                     out_dir=tmp_path / "two", client=client)
        client.wait_for_workers(2, timeout=60)
        after = set(client.scheduler_info()["workers"])
    assert marker.exists() and before != after  # a worker died and was replaced
    for name in SAME:
        assert filecmp.cmp(one / name, tmp_path / "two" / name, shallow=False), name
    assert result.summary["deformation_regions"] >= 2
    assert not (tmp_path / "two" / ".windows").exists()


def test_local_cluster_from_the_command_line(demo_sparse, tmp_path):
    sim, one = demo_sparse
    result = runner.invoke(app, ["run", str(sim / "cloud.laz"), "--path",
                                 str(sim / "centreline.csv"), "-o", str(tmp_path / "w2"),
                                 "--workers", "2", "--set", "report.html=false",
                                 "--set", "run.window_m=5"])
    assert result.exit_code == 0, result.output
    assert "dashboard" in result.output and "http://127.0.0.1:" in result.output
    for name in SAME:
        assert filecmp.cmp(one / name, tmp_path / "w2" / name, shallow=False), name


def test_scheduler_setting_and_a_scheduler_that_does_not_answer(monkeypatch, demo_sparse,
                                                               tmp_path):
    import dask

    monkeypatch.delenv("DASK_SCHEDULER_ADDRESS", raising=False)
    assert scheduler_address() is None
    with cluster_client() as c:
        assert c is None  # the single process stays the default
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://127.0.0.1:9")
    assert scheduler_address() == "tcp://127.0.0.1:9"
    assert scheduler_address("tcp://10.0.0.1:8786") == "tcp://10.0.0.1:8786"
    with dask.config.set({"distributed.comm.timeouts.connect": "2s"}):
        with pytest.raises(ConfigError, match="no Dask scheduler answered"):
            with cluster_client():
                pass
        sim, _ = demo_sparse
        result = runner.invoke(app, ["run", str(sim / "cloud.laz"), "--path",
                                     str(sim / "centreline.csv"), "-o", str(tmp_path / "x")])
    assert result.exit_code == 2 and "tcp://127.0.0.1:9" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()
    with pytest.raises(ConfigError, match="--workers"):
        with cluster_client(workers=0):
            pass


@pytest.fixture(scope="module")
def short_survey(tmp_path_factory):
    """A 30 m demo road simulated (and run once) into a folder of its own: its sim/."""
    folder = tmp_path_factory.mktemp("short")
    sc = preset("demo", 3)
    sc.length_m = 30.0
    sc.spacing_m = 0.05
    sim, _ = simulated_run(folder, sc, seed=3, run_args=["--set", "report.html=false"])
    return sim


def test_network_run_from_a_manifest(tmp_path, short_survey):
    folder = tmp_path / "surveys"
    folder.mkdir()
    shutil.copytree(short_survey, folder / "sim")
    sim = folder / "sim"
    (folder / "broken.laz").write_bytes(b"LASF" + bytes(300))
    manifest = folder / "surveys.csv"
    manifest.write_text("input,path,road,date,sensor\n"
                        "sim/cloud.laz,sim/centreline.csv,Road A,2025-05-01,cloud\n"
                        "sim/cloud.laz,sim/centreline.csv,Road B,2025-05-02,\n"
                        "broken.laz,sim/centreline.csv,Road C,2025-05-03,cloud\n")
    db = tmp_path / "network.gpkg"
    out = tmp_path / "runs"
    args = ["network", "run", str(manifest), "-o", str(out), "--db", str(db),
            "--set", "report.html=false"]
    first = runner.invoke(app, args + ["--workers", "2"])
    assert first.exit_code == 2, first.output
    assert "Dask dashboard: http://" in first.stderr
    errors = [ln for ln in first.stderr.splitlines() if ln.startswith("roadmetry: error")]
    assert len(errors) == 1 and "Road C" in errors[0] and "broken.laz" in errors[0]
    status = np.genfromtxt(out / "network_run.csv", delimiter=",", names=True, dtype=None,
                           encoding="utf-8")
    assert list(status["status"]) == ["added", "added", "failed"]
    with open_store(db) as store:
        surveys = store.surveys()
        assert sorted(s["road"] for s in surveys) == ["Road A", "Road B"]
        a = [s for s in surveys if s["road"] == "Road A"][0]
        assert len(a["input_sha256"]) == 64
        rows, _ = store.sections(road="Road A")
    expected = sum(1 for _ in open(out / "Road_A_2025-05-01" / "sections.csv")) - 1
    assert len(rows) == expected > 0
    # fixed input: the re-run (one process) skips the two held and adds the third
    (folder / "broken.laz").write_bytes((sim / "cloud.laz").read_bytes())
    second = runner.invoke(app, args)
    assert second.exit_code == 0, second.output
    assert "1 added, 2 skipped" in second.stdout
    with open_store(db) as store:
        assert len(store.surveys()) == 3


def test_bad_manifests(tmp_path):
    bad = {"nohead.csv": ("a.laz,Road,2025-01-01\n", "header lacks"),
           "date.csv": ("input,road,date\na.laz,R,01/02/2025\n", "YYYY-MM-DD"),
           "twice.csv": ("input,road,date\na.laz,R,2025-01-01\nb.laz,R,2025-01-01\n",
                         "listed twice"),
           "sensor.csv": ("input,road,date,sensor\na.laz,R,2025-01-01,radar\n", "radar"),
           "list.yaml": ("surveys: 3\n", "'surveys:'")}
    for name, (text, words) in bad.items():
        f = tmp_path / name
        f.write_text(text)
        result = runner.invoke(app, ["network", "run", str(f), "-o", str(tmp_path / "o")])
        assert result.exit_code == 2, (name, result.output)
        assert words in result.stderr and len(result.stderr.strip().splitlines()) == 1, name
    assert not (tmp_path / "o").exists()


def test_yaml_manifest_paths_are_relative_to_it(tmp_path):
    from roadmetry.network.manifest import read_manifest

    f = tmp_path / "net" / "m.yaml"
    f.parent.mkdir()
    f.write_text("surveys:\n  - {input: scans/p1, road: N1, date: 2025-06-01, sensor: scans,"
                 " gnss: [g1.txt, g2.txt], imu: i1.txt}\n")
    (sv,) = read_manifest(f)
    assert sv.input == f.parent / "scans" / "p1" and sv.sensor == "scans"
    assert sv.gnss == (f.parent / "g1.txt", f.parent / "g2.txt")
    assert sv.imu == (f.parent / "i1.txt",) and sv.name == "N1_2025-06-01"
    assert Path(sv.input).name == "p1"


def test_windows_through_an_fsspec_scratch_url_with_their_progress(demo_sparse, tmp_path):
    """run.scratch as a URL: each window is copied there for the workers (here a file://
    URL; s3:// and the like go through the same fsspec calls); same outputs, nothing left
    there; the window progress reaches every window in order, with and without a
    cluster."""
    sim, one = demo_sparse
    scratch = tmp_path / "shared"
    scratch.mkdir()
    cfg = load_config(None, {"report.html": False, "run.window_m": 5,
                             "run.scratch": scratch.as_uri()})
    seen = []
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster, \
            distributed.Client(cluster, set_as_default=False) as client:
        run(RunInputs(sim / "cloud.laz", sim / "centreline.csv"), cfg,
            out_dir=tmp_path / "url", client=client,
            window_progress=lambda d, t: seen.append((d, t)))
    for name in SAME:
        assert filecmp.cmp(one / name, tmp_path / "url" / name, shallow=False), name
    assert list(scratch.iterdir()) == []
    n = seen[-1][1]
    assert seen == [(k, n) for k in range(1, n + 1)]
    # 24 windows of 5 m along the demo road's 120 m
    assert n == 24
    alone = []
    run(RunInputs(sim / "cloud.laz", sim / "centreline.csv"),
        load_config(None, {"report.html": False, "run.window_m": 5}), out_dir=tmp_path / "o",
        window_progress=lambda d, t: alone.append((d, t)))
    assert alone == seen


def test_network_run_reports_each_surveys_windows(tmp_path, short_survey):
    from roadmetry.pipeline.network_run import run_network

    sim = short_survey
    manifest = tmp_path / "surveys.csv"
    manifest.write_text("input,path,road,date\n"
                        f"{sim}/cloud.laz,{sim}/centreline.csv,Road A,2025-05-01\n"
                        f"{sim}/cloud.laz,{sim}/centreline.csv,Road B,2025-05-02\n")
    cfg = load_config(None, {"report.html": False, "run.window_m": 5, "run.workers": 2})
    events = []
    done = run_network(manifest, tmp_path / "runs", tmp_path / "net.gpkg", cfg,
                       window_progress=lambda name, d, t: events.append((name, d, t)))
    assert [r["status"] for r in done.rows] == ["added", "added"]
    for name in ("Road_A_2025-05-01", "Road_B_2025-05-02"):
        mine = [(d, t) for n, d, t in events if n == name]
        assert mine and mine[-1][0] == mine[-1][1] == 6  # 30 m in 5 m windows
        assert [d for d, _ in mine] == list(range(1, 7))
