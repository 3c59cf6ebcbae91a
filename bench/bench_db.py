"""The network database at network size: what the 10th and the 10,000th `db add` cost.

    python bench/bench_db.py [--surveys 10000] [--db /tmp/network.gpkg] [--postgres URL]

A 30 m simulated survey (the demo preset, 5 cm spacing) is run once; its run folder is then
added as survey n of road (n - 1) // 5 on date 2020 + (n - 1) % 5 (roads of five surveys
each, so that the 10th and the 10,000th add are both a road's 5th survey, and update trends
over five surveys). Adds 1-10 go through `add_survey`; surveys 11 to N - 1 are filled in by
SQL, copying survey 1's rows under new numbers (the same rows an add writes: its sections
with their geometries through the R-tree, its profiles); then the Nth is added through
`add_survey` again. Each timed add runs three times (the same road and date: replaced);
the median is printed. One line of JSON.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

ROAD_SURVEYS = 5


def _road(n: int):
    return f"Road {(n - 1) // ROAD_SURVEYS}", f"{2020 + (n - 1) % ROAD_SURVEYS}-06-01"


def _timed_add(db, run, n, repeats=3):
    from roadmetry.network.database import add_survey

    road, day = _road(n)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        add_survey(db, run, road=road, date=day)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _fill_gpkg(db, first: int, last: int) -> None:
    from roadmetry.network.gpkg_store import GpkgStore

    with GpkgStore(Path(db), write=True) as store:
        con = store.conn
        cols = [r[1] for r in con.execute("PRAGMA table_info(sections)")
                if r[1] not in ("fid", "survey_id", "road", "date")]
        sec = ", ".join(f'"{c}"' for c in cols)
        for n in range(first, last + 1):
            road, day = _road(n)
            con.execute("INSERT INTO surveys (survey_id, road, date, folder, software, crs, "
                        "points, passes, station_offset_m) SELECT ?, ?, ?, folder, software, "
                        "crs, points, passes, station_offset_m FROM surveys WHERE "
                        "survey_id = 1", (n, road, day))
            con.execute(f"INSERT INTO sections (survey_id, road, date, {sec}) SELECT ?, ?, "
                        f"?, {sec} FROM sections WHERE survey_id = 1", (n, road, day))
            con.execute("INSERT INTO profiles (survey_id, lane, s_m, t_m, height_mm) SELECT "
                        "?, lane, s_m, t_m, height_mm FROM profiles WHERE survey_id = 1",
                        (n,))


def _fill_postgis(url, first: int, last: int) -> None:
    import psycopg

    with psycopg.connect(url) as conn:
        cols = [r[0] for r in conn.execute(
            "SELECT column_name FROM information_schema.columns WHERE table_name = "
            "'sections' AND column_name NOT IN ('survey_id', 'road', 'date')")]
        sec = ", ".join(f'"{c}"' for c in cols)
        for n in range(first, last + 1):
            road, day = _road(n)
            conn.execute("INSERT INTO surveys (survey_id, road, date, folder, software, crs, "
                         "crs_wkt, points, passes, station_offset_m) SELECT %s, %s, %s, "
                         "folder, software, crs, crs_wkt, points, passes, station_offset_m "
                         "FROM surveys WHERE survey_id = 1", (n, road, day))
            conn.execute(f"INSERT INTO sections (survey_id, road, date, {sec}) SELECT %s, "
                         f"%s, %s, {sec} FROM sections WHERE survey_id = 1", (n, road, day))
            conn.execute("INSERT INTO profiles SELECT %s, lane, s_m, t_m, height_mm FROM "
                         "profiles WHERE survey_id = 1", (n,))
        conn.execute("ANALYZE")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--surveys", type=int, default=10_000)
    ap.add_argument("--db", default=None, help="GeoPackage to create (default: a temp file)")
    ap.add_argument("--postgres", default=None, help="a postgresql:// URL instead (its "
                    "roadmetry tables are dropped first)")
    args = ap.parse_args(argv)

    from conftest import simulated_run

    from roadmetry.network.database import add_survey, rank
    from roadmetry.simulate.presets import preset

    work = Path(tempfile.mkdtemp(prefix="bench_db."))
    sc = preset("demo", 3)
    sc.length_m = 30.0
    sc.spacing_m = 0.05
    _, run = simulated_run(work, sc, seed=3, run_args=["--set", "report.html=false"])
    if args.postgres:
        import psycopg

        db = args.postgres
        with psycopg.connect(db, autocommit=True) as conn:
            conn.execute("DROP TABLE IF EXISTS trends, sections, profiles, surveys, "
                         "roadmetry_meta CASCADE")
    else:
        db = args.db or str(work / "network.gpkg")
    for n in range(1, 10):
        road, day = _road(n)
        add_survey(db, run, road=road, date=day)
    t10 = _timed_add(db, run, 10)
    t0 = time.perf_counter()
    (_fill_postgis if args.postgres else _fill_gpkg)(db, 11, args.surveys - 1)
    fill_s = time.perf_counter() - t0
    tn = _timed_add(db, run, args.surveys)
    t0 = time.perf_counter()
    worst = rank(db, "rut_max_mm", top=20)
    rank_s = time.perf_counter() - t0
    out = {"backend": "postgis" if args.postgres else "gpkg", "surveys": args.surveys,
           "add_10th_s": round(t10, 3), f"add_{args.surveys}th_s": round(tn, 3),
           "ratio": round(tn / t10, 2), "fill_s": round(fill_s, 1),
           "rank_s": round(rank_s, 2), "ranked": len(worst)}
    if not args.postgres:
        out["file_mb"] = round(Path(db).stat().st_size / 1e6, 1)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
