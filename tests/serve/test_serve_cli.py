"""`roadmetry serve` at the command line: the address printed, a warning for a non-local
address, one-line errors (exit 2) for a bad database, basemap or port."""

import os
import signal
import socket
import subprocess
import sys
import time

import httpx
import pytest
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.simulate.network import write_network

runner = CliRunner()


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    path = tmp_path_factory.mktemp("serve-cli") / "network.gpkg"
    write_network(str(path), roads=1, road_km=0.3, surveys=1, seed=2)
    return path


def _serve(args, timeout=60):
    """Start `roadmetry serve ARGS`; returns (process, the printed address, stderr so far)."""
    proc = subprocess.Popen([sys.executable, "-m", "roadmetry.cli", "serve", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, COLUMNS="200"))
    deadline = time.monotonic() + timeout
    line = ""
    while "http://" not in line:
        assert time.monotonic() < deadline and proc.poll() is None, proc.stderr.read()
        line = proc.stdout.readline()
    return proc, line.split("http://")[1].split("/")[0]


def test_serve_prints_its_address_and_answers(db):
    proc, where = _serve([str(db), "--port", "0"])
    try:
        host, port = where.rsplit(":", 1)
        assert host == "127.0.0.1"
        info = httpx.get(f"http://{where}/api/info", timeout=30).json()
        assert info["sections"] == 2 * 30 and info["roads"] == ["Road 001"]
        page = httpx.get(f"http://{where}/", timeout=30).text
        assert "/static/maplibre/maplibre-gl.mjs" not in page  # loaded by the script
        assert 'src="/static/roadmetry-map.js"' in page and "https://" not in page
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(30)


def test_a_non_local_address_is_warned_about(db):
    proc, where = _serve([str(db), "--host", "0.0.0.0", "--port", "0"])
    try:
        assert where.startswith("0.0.0.0:")
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    assert "warning" in err and "--host 127.0.0.1" in err


@pytest.mark.parametrize("args, words", [
    (["missing.gpkg"], "no such network database"),
    (["{db}", "--basemap", "tiles.example.org"], "--basemap"),
    (["{db}", "--set", "map.outline_zoom=40"], "map.outline_zoom"),
    (["{folder}"], "no such network database"),
])
def test_bad_input_is_one_line_and_exit_2(db, tmp_path, args, words):
    args = [a.format(db=db, folder=tmp_path) for a in args]
    r = runner.invoke(app, ["serve", *args])
    assert r.exit_code == 2, r.output
    assert words in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_port_in_use_is_one_line_and_exit_2(db):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        r = runner.invoke(app, ["serve", str(db), "--port", str(port)])
    assert r.exit_code == 2 and "--port" in r.stderr and "another port" in r.stderr


def test_a_file_that_is_not_a_network_is_refused(tmp_path):
    other = tmp_path / "notes.gpkg"
    other.write_bytes(b"not a database at all, just text" * 10)
    r = runner.invoke(app, ["serve", str(other)])
    assert r.exit_code == 2 and str(other) in r.stderr
