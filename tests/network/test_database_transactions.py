"""The network database as a database: eight adds at once all land (GeoPackage and
PostGIS), a killed add leaves it whole, a first-schema file migrates, the GeoPackage passes
the format's checks, and bad values and a server without PostGIS are refused in one line."""

import shutil
import signal
import sqlite3
import subprocess
import sys
import time
import uuid
import warnings

import numpy as np
import pyogrio
import pyogrio.raw
import pytest
import shapely
from conftest import DATA, postgres_url, simulated_run
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.network.database import open_store, rank
from roadmetry.simulate.presets import preset

runner = CliRunner()
CLI = [sys.executable, "-c", "from roadmetry.cli import main; main()"]


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("short")
    sc = preset("demo", 3)
    sc.length_m = 30.0
    sc.spacing_m = 0.05
    _, run = simulated_run(folder, sc, seed=3, run_args=["--set", "report.html=false"])
    n_sections = sum(1 for _ in open(run / "sections.csv")) - 1
    return run, n_sections


def _fresh_postgis():
    import psycopg

    url = postgres_url()
    with psycopg.connect(url, autocommit=True) as conn:
        conn.execute("DROP TABLE IF EXISTS trends, sections, profiles, surveys, "
                     "roadmetry_meta CASCADE")
    return url


@pytest.mark.parametrize("backend", ["gpkg", "postgis"])
def test_eight_adds_at_once_all_land(short_run, tmp_path, backend):
    run, n_sections = short_run
    db = str(tmp_path / "net.gpkg") if backend == "gpkg" else _fresh_postgis()
    # four roads, two dates each, all at once
    jobs = [(f"Road {k % 4}", f"202{k // 4}-06-01") for k in range(8)]
    procs = [subprocess.Popen(CLI + ["db", "add", str(run), "--road", road, "--date", day,
                                     "--db", db], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for road, day in jobs]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0] * 8, outs
    with open_store(db) as store:
        surveys = store.surveys()
        assert sorted((s["road"], s["date"]) for s in surveys) == sorted(jobs)
        assert sorted(s["survey_id"] for s in surveys) == list(range(1, 9))
        for s in surveys:
            assert len(store.rows("sections", survey_id=s["survey_id"])) == n_sections
        profiles = [len(store.profiles(s["survey_id"])) for s in surveys]
        assert min(profiles) == max(profiles) > 1000
        # each road's trends from both of its surveys
        trends = store.rows("trends")
        assert {t["surveys"] for t in trends} == {2}
        assert len({t["road"] for t in trends}) == 4
    # each process said which survey it added, and no two the same
    ids = sorted(int(o.split("survey ")[1].split()[0]) for o, _ in outs)
    assert ids == list(range(1, 9))


def _survey_counts(db):
    with open_store(db) as store:
        return {s["survey_id"]: (len(store.rows("sections", survey_id=s["survey_id"])),
                                 len(store.profiles(s["survey_id"])))
                for s in store.surveys()}


def test_killed_add_leaves_the_database_whole(short_run, tmp_path):
    run, n_sections = short_run
    db = tmp_path / "net.gpkg"
    r = runner.invoke(app, ["db", "add", str(run), "--road", "A", "--date", "2024-01-01",
                            "--db", str(db)])
    assert r.exit_code == 0, r.output
    before = _survey_counts(db)
    n_profiles = before[1][1]
    landed = 0
    for trial, day in enumerate(("2025-01-01", "2025-02-01", "2025-03-01", "2025-04-01")):
        p = subprocess.Popen(CLI + ["db", "add", str(run), "--road", "A", "--date", day,
                                    "--db", str(db)], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
        wal = db.with_name(db.name + "-wal")
        # kill it once it writes (inside its transaction), or at once on the first trial
        t0 = time.monotonic()
        while trial and p.poll() is None and time.monotonic() - t0 < 60:
            if wal.exists() and wal.stat().st_size > 0:
                break
            time.sleep(0.002)
        p.send_signal(signal.SIGKILL)
        p.wait()
        counts = _survey_counts(db)
        # every survey present is whole; the killed one is there whole or not at all
        assert all(c == (n_sections, n_profiles) for c in counts.values()), counts
        assert len(counts) in (len(before), len(before) + 1)
        landed += len(counts) - len(before)
        before = counts
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
    con.close()
    # and the database takes the next add
    r = runner.invoke(app, ["db", "add", str(run), "--road", "A", "--date", "2026-01-01",
                            "--db", str(db)])
    assert r.exit_code == 0, r.output
    assert len(_survey_counts(db)) == len(before) + 1


def test_first_schema_file_migrates(short_run, tmp_path):
    run, _ = short_run
    db = tmp_path / "old.gpkg"
    shutil.copy(DATA / "network" / "network-schema1.gpkg", db)
    con = sqlite3.connect(db)
    # survey 1's run folder is here (the same simulated road), survey 2's is gone
    con.execute("UPDATE surveys SET folder = ? WHERE survey_id = 1", (str(run),))
    con.execute("UPDATE surveys SET folder = '/nowhere/run' WHERE survey_id = 2")
    con.commit()
    con.close()
    r = runner.invoke(app, ["db", "rank", "--db", str(db)])
    assert r.exit_code == 2 and "older database (schema 1)" in r.stderr
    r = runner.invoke(app, ["db", "add", str(run), "--road", "Old Rd", "--date", "2026-04-01",
                            "--db", str(db)])
    assert r.exit_code == 0, r.output
    assert "survey 3 of Old Rd on 2026-04-01 added" in " ".join(r.output.split())
    with open_store(db) as store:
        assert [s["survey_id"] for s in store.surveys()] == [1, 2, 3]
        rows, geoms = store.sections(survey_id=1)
        assert len(rows) == 10
        # the 30-31 m sections that version 1 wrote as lines: rebuilt, 1 m by 3.5 m
        past = [g for r, g in zip(rows, geoms) if r["s_start_m"] == 30.0]
        assert [g.geom_type for g in past] == ["MultiPolygon"] * 2
        assert [round(g.area, 1) for g in past] == [3.5, 3.5]
        rows, geoms = store.sections(survey_id=2)
        assert sum(g is None for g in geoms) == 2 and len(rows) == 10
        assert {t["surveys"] for t in store.rows("trends")} == {3}
    con = sqlite3.connect(db)
    assert con.execute("SELECT value FROM roadmetry_meta WHERE key = 'schema_version'"
                       ).fetchone() == ("2",)
    con.close()


def test_geopackage_passes_the_format_checks(short_run, tmp_path):
    run, _ = short_run
    db = tmp_path / "net.gpkg"
    for day in ("2024-01-01", "2025-01-01"):
        r = runner.invoke(app, ["db", "add", str(run), "--road", "A", "--date", day,
                                "--db", str(db)])
        assert r.exit_code == 0, r.output
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA application_id").fetchone() == (0x47504B47,)  # 'GPKG'
    assert con.execute("PRAGMA user_version").fetchone()[0] >= 10200
    assert con.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
    assert con.execute("PRAGMA foreign_key_check").fetchall() == []
    declared = dict(con.execute("SELECT table_name, geometry_type_name FROM "
                                "gpkg_geometry_columns").fetchall())
    assert declared == {"sections": "MULTIPOLYGON", "trends": "MULTIPOLYGON"}
    for table in declared:
        n = con.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0]
        # every feature in the R-tree, around its geometry
        assert con.execute(f"SELECT COUNT(*) FROM rtree_{table}_geom").fetchone()[0] == n
        for blob, x0, x1 in con.execute(f"SELECT t.geom, r.minx, r.maxx FROM {table} t "
                                        f"JOIN rtree_{table}_geom r ON r.id = t.fid"):
            assert blob[:2] == b"GP"
            g = shapely.from_wkb(blob[40:])
            assert g.geom_type == "MultiPolygon" and g.is_valid and g.area > 0
            # (the R-tree keeps 32-bit floats, rounded outwards: 1.6 cm at 121 km)
            assert 0 <= g.bounds[0] - x0 < 0.02 and 0 <= x1 - g.bounds[2] < 0.02
        # the feature count GDAL keeps
        assert con.execute("SELECT feature_count FROM gpkg_ogr_contents WHERE table_name "
                           "= ?", (table,)).fetchone()[0] in (n, None)
    extent = con.execute("SELECT min_x, max_x FROM gpkg_contents WHERE table_name = "
                         "'sections'").fetchone()
    con.close()
    # GDAL reads it without a word: geometry types as declared, the extent it holds
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        info = pyogrio.read_info(db, layer="sections", force_total_bounds=True)
        meta, _, geoms, _ = pyogrio.raw.read(db, layer="sections")
    assert info["geometry_type"] == "MultiPolygon" and info["features"] == 2 * 10
    assert {shapely.from_wkb(g).geom_type for g in geoms} == {"MultiPolygon"}
    assert extent[0] == pytest.approx(info["total_bounds"][0], abs=1e-6)
    assert extent[1] == pytest.approx(info["total_bounds"][2], abs=1e-6)
    # the run's own survey.gpkg: its sections polygons too (the last one past the path's
    # end was a line before)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _, _, geoms, _ = pyogrio.raw.read(run / "survey.gpkg", layer="sections")
    shapes = shapely.from_wkb(np.array(geoms, dtype=object))
    assert set(shapely.get_type_id(shapes)) == {6} and shapely.area(shapes).min() > 3.0


def test_bad_values_and_files_refused_in_one_line(short_run, tmp_path):
    run, _ = short_run
    db = tmp_path / "net.gpkg"
    r = runner.invoke(app, ["db", "add", str(run), "--road", "A", "--date", "2024-01-01",
                            "--db", str(db)])
    assert r.exit_code == 0
    cases = [
        (["db", "add", str(run), "--road", "A", "--date", "2025-01-01", "--db", str(db),
          "--max-shift", "-1"], "--max-shift -1"),
        (["db", "rank", "--db", str(db), "--top", "-5"], "--top -5"),
        (["db", "rank", "--db", str(db), "--section", "7"], "sections of 10, 100 m"),
        (["db", "rank", "--db", str(tmp_path)], "is a folder"),
    ]
    text = tmp_path / "notes.gpkg"
    text.write_text("not a database\n")
    cases.append((["db", "add", str(run), "--road", "A", "--date", "2025-01-01", "--db",
                   str(text)], "not a GeoPackage"))
    other = tmp_path / "other.gpkg"
    pyogrio.raw.write(other, None, [np.array([1])], ["x"], layer="things", driver="GPKG")
    cases.append((["db", "add", str(run), "--road", "A", "--date", "2025-01-01", "--db",
                   str(other)], "without the network's layers"))
    before = {p.name: p.read_bytes() for p in (db, text, other)}
    for args, words in cases:
        r = runner.invoke(app, args)
        assert r.exit_code == 2, (args, r.output)
        assert words in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert {p.name: p.read_bytes() for p in (db, text, other)} == before
    r = runner.invoke(app, ["db", "add", str(run), "--road", "A", "--date", "2024-01-01",
                            "--db", str(db)])
    assert r.exit_code == 0 and "survey 1 of A on 2024-01-01 replaced" in \
        " ".join(r.output.split())
    table = np.genfromtxt(run / "sections.csv", delimiter=",", names=True)
    ten = table[table["section_m"] == 10]
    assert len(rank(db, top=100)) == np.isfinite(ten["rut_max_mm"]).sum() >= 6


def test_server_without_postgis_is_one_line(short_run):
    import psycopg

    url = postgres_url()
    name = f"roadmetry_nopostgis_{uuid.uuid4().hex[:8]}"
    password = uuid.uuid4().hex
    with psycopg.connect(url, autocommit=True) as conn:
        conn.execute(f"CREATE ROLE {name} LOGIN PASSWORD '{password}'")
        conn.execute(f"CREATE DATABASE {name} OWNER {name}")
    try:
        user_url = f"postgresql://{name}:{password}@localhost/{name}"
        with psycopg.connect(user_url) as conn:  # the server lets the role in
            pass
        for args in (["db", "rank", "--db", user_url],
                     ["db", "add", str(short_run[0]), "--road", "A", "--date",
                      "2024-01-01", "--db", user_url]):
            r = runner.invoke(app, args)
            assert r.exit_code == 2, r.output
            line = r.stderr.strip()
            assert len(line.splitlines()) == 1 and "CREATE EXTENSION postgis" in line
    finally:
        with psycopg.connect(url, autocommit=True) as conn:
            conn.execute(f"DROP DATABASE IF EXISTS {name}")
            conn.execute(f"DROP ROLE IF EXISTS {name}")
