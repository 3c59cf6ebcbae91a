"""Bad arguments and inputs of the commands: a one-line error naming the input and the
fix, exit status 2, nothing written; temporary names that killed runs left are cleared."""

import os
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import AMSTERDAM, DATA
from typer.testing import CliRunner

from roadmetry.checks import grid_fits, interval
from roadmetry.cli import app
from roadmetry.errors import ConfigError, InputError, PathError
from roadmetry.export.files import (
    STALE_AFTER_S,
    atomic_dir,
    atomic_file,
    remove_leftovers,
    temp_prefix,
)

runner = CliRunner()
AMS = ["--crs", "EPSG:7415"]
PROFILE = DATA / "profiles" / "profile_1.txt"


def cli(*args):
    return runner.invoke(app, [str(a) for a in args])


def one_line(result, *fragments):
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("roadmetry: error: ")
    assert lines[0].isascii(), lines[0]
    for f in fragments:
        assert f in lines[0], lines[0]


@pytest.fixture
def profiles_csv(tmp_path):
    t = np.round(np.arange(-3.5, 3.5 + 1e-9, 0.05), 6)
    f = tmp_path / "profiles.csv"
    rows = [(s, ti, 0.02 * ti) for s in (0.5, 1.5) for ti in t]
    np.savetxt(f, np.array(rows), delimiter=",", header="s_m,t_m,z_mean_m", comments="")
    return f


def test_rut_arguments(tmp_path, profiles_csv):
    one_line(cli("rut", profiles_csv, "--lane", "3:-3"), "--lane", "reversed", "-3:3")
    one_line(cli("rut", profiles_csv, "--lane", "1:1"), "--lane", "equal")
    one_line(cli("rut", profiles_csv, "--lane", "0:inf"), "--lane", "T0:T1")
    one_line(cli("rut", profiles_csv, "--lane", "0:3.5", "--method", "straightedge",
                 "--straightedge", "0"), "--straightedge", "> 0")
    one_line(cli("rut", profiles_csv, "--lane", "0:3.5", "--method", "straightedge",
                 "--straightedge", "nan"), "--straightedge")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["profiles.csv"]


def test_iri_arguments(tmp_path):
    one_line(cli("iri", PROFILE, "--dx", "0"), "--dx", "> 0")
    one_line(cli("iri", PROFILE, "--dx", "nan"), "--dx", "finite")
    one_line(cli("iri", PROFILE, "--segment", "0"), "--segment", "> 0")
    one_line(cli("iri", PROFILE, "--segment", "-5"), "--segment", "> 0")


@pytest.mark.parametrize("command", ["iri", "rut"])
def test_profile_commands_on_wrong_inputs(tmp_path, command):
    extra = ["--lane", "0:3.5"] if command == "rut" else []
    folder = tmp_path / "folder"
    folder.mkdir()
    one_line(cli(command, folder, *extra), "folder", "is a folder")
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    one_line(cli(command, empty, *extra), "empty.csv", "empty")
    binary = tmp_path / "cloud.csv"
    binary.write_bytes(AMSTERDAM.read_bytes()[:4000])
    one_line(cli(command, binary, *extra), "cloud.csv")
    words = tmp_path / "words.csv"
    words.write_text("a,b,c\nx,y,z\n")
    one_line(cli(command, words, *extra), "words.csv")


def test_interval_and_grid_checks():
    assert interval("--lane", "-1.75:1.75") == (-1.75, 1.75)
    with pytest.raises(ConfigError, match="reversed"):
        interval("--lane", "2:1")
    grid_fits(1e6, cell_s_m=1, cell_t_m=0.05, shape=(1000, 1000), limit_bytes=88e6)
    with pytest.raises(InputError, match="--cell-t 1e-06"):
        grid_fits(1e6 + 1, cell_s_m=1, cell_t_m=1e-6, shape=(1000, 1001), limit_bytes=88e6)


def test_run_with_a_grid_too_large_for_memory(tmp_path):
    line = tmp_path / "line.csv"
    line.write_text("x,y\n114650,484942\n114672,484949\n")
    t0 = time.perf_counter()
    one_line(cli("run", AMSTERDAM, "--path", line, *AMS, "-o", tmp_path / "o",
                 "--cell-t", "1e-6", "--cell-s", "1e-4"), "--cell-t", "GiB", "larger cells")
    assert time.perf_counter() - t0 < 30  # refused before the cloud is gridded
    assert sorted(p.name for p in tmp_path.iterdir()) == ["line.csv"]


def test_run_with_a_folder_as_path(tmp_path):
    (tmp_path / "poses").mkdir()
    one_line(cli("run", AMSTERDAM, "--path", tmp_path / "poses", *AMS, "-o", tmp_path / "o"),
             "poses", "is a folder", "--path")
    assert not (tmp_path / "o").exists()


def test_centreline_that_doubles_back(tmp_path):
    line = tmp_path / "back.csv"
    line.write_text("x,y\n114650,484942\n114672,484949\n114651,484942.5\n")
    one_line(cli("run", AMSTERDAM, "--path", line, *AMS, "-o", tmp_path / "o"),
             "back.csv", "doubles back", "trajectory with times")
    assert not (tmp_path / "o").exists()


def test_path_far_longer_than_the_cloud(tmp_path):
    # the tile's street, drawn on for 300 m past the 30 m the tile covers
    line = tmp_path / "long.csv"
    d = np.array([114672 - 114650, 484949 - 484942], float)
    d /= np.hypot(*d)
    end = np.array([114650, 484942]) + 330 * d
    line.write_text(f"x,y\n114650,484942\n{end[0]:.3f},{end[1]:.3f}\n")
    result = cli("run", AMSTERDAM, "--path", line, *AMS, "-o", tmp_path / "o")
    one_line(result, "long.csv", "the cloud covers", "trim the path",
             "path.min_cloud_coverage")
    assert not (tmp_path / "o").exists()
    ok = cli("run", AMSTERDAM, "--path", line, *AMS, "-o", tmp_path / "o",
             "--set", "path.min_cloud_coverage=0")
    assert ok.exit_code == 0, ok.output


def test_centreline_reversal_is_a_path_error():
    from roadmetry.road.path import RoadPath, clean_path

    xy = np.array([[0, 0], [10, 0], [20, 0], [10, 0.5], [0, 0.5]], float)
    path = RoadPath(xy=xy, source="c.csv", kind="centreline")
    with pytest.raises(PathError, match="doubles back at 20.0 m"):
        clean_path(path)


def test_leftovers_of_a_killed_run_are_removed(tmp_path):
    target = tmp_path / "out.csv"
    # a process that dies while writing: its temporary file stays
    code = ("import os, sys\nfrom roadmetry.export.files import atomic_file\n"
            f"with atomic_file(r'{target}') as tmp:\n"
            "    tmp.write_text('half')\n    os._exit(9)\n")
    subprocess.run([sys.executable, "-c", code], check=False)
    left = [p.name for p in tmp_path.iterdir()]
    assert len(left) == 1 and left[0].startswith(".out.csv.") and ".tmp" in left[0], left
    folder = tmp_path / "run"
    code = ("import os\nfrom roadmetry.export.files import atomic_dir\n"
            f"with atomic_dir(r'{folder}') as tmp:\n"
            "    (tmp / 'a.txt').write_text('x')\n    os._exit(9)\n")
    subprocess.run([sys.executable, "-c", code], check=False)
    assert len(list(tmp_path.iterdir())) == 2
    # another host's leftover, recent: kept (its run may still be going); old: removed
    other = tmp_path / ".out.csv.otherhost-1.abc.tmp.csv"
    other.write_text("x")
    with atomic_file(target) as tmp:
        tmp.write_text("done")
    with atomic_dir(folder) as tmp:
        (tmp / "b.txt").write_text("y")
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [other.name, "out.csv", "run"], names
    assert target.read_text() == "done" and [p.name for p in folder.iterdir()] == ["b.txt"]
    old = time.time() - STALE_AFTER_S - 60
    os.utime(other, (old, old))
    assert remove_leftovers(target) == [other]
    # a live process's temporary name is left alone
    live = temp_prefix(target).replace(f"-{os.getpid()}.", f"-{os.getppid()}.")
    mine = tmp_path / f"{live}x.tmp.csv"
    mine.write_text("x")
    assert remove_leftovers(target) == [] and mine.exists()
