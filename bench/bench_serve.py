"""The web map at network size: tile times from the GeoPackage and from PostGIS, and the
first map drawn in headless Chromium.

    python bench/bench_serve.py [--roads 50 --road-km 10 --surveys 3]
        [--postgres postgresql:///roadmetry_bench] [--tiles 60] [--keep]

Writes a synthetic network (roadmetry.simulate.network: ROADS roads of ROAD_KM km, two
lanes, 10 m sections, SURVEYS surveys each; 50 x 10 km x 3 = 300,000 sections, 100,000
on the map at a time) into bench/out/serve/network.gpkg (and PostGIS where given), starts
`roadmetry serve`'s application on each, and asks for TILES tiles at every zoom from 8 to
18, each where a random section of the shown surveys lies (the tiles a person browsing
the network asks for), one after the other over HTTP, each for the first time (no
cache). Prints the median and 95th percentile per zoom and over all, then opens the
page in Chromium (SwiftShader WebGL) and times it from the request to the first map
drawn (MapLibre's first idle) at the network's extent.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "tests" / "serve"))
from conftest import chromium  # noqa: E402
from playwright.sync_api import sync_playwright  # noqa: E402
from serve_helpers import CHROMIUM_ARGS, running_server  # noqa: E402

from roadmetry.serve.network import NetworkView  # noqa: E402
from roadmetry.simulate.network import write_network  # noqa: E402


def _tile(x, y, z):
    n = 1 << z
    half = math.pi * 6378137.0
    return (int((x + half) / (2 * half) * n), int((half - y) / (2 * half) * n))


def tile_times(db, *, tiles: int, seed: int) -> dict:
    view = NetworkView(str(db))
    ix = view.index
    shown = view.shown_surveys()
    sel = view.selection(shown, 10.0)
    view.close()
    rng = np.random.default_rng(seed)
    out = {}
    with running_server(db) as url, httpx.Client(timeout=60) as client:
        client.get(f"{url}/api/info")
        for z in range(8, 19):
            seen, times, sizes = set(), [], []
            for i in rng.choice(sel, size=min(len(sel), tiles * 4), replace=False):
                t = _tile(ix.x[i], ix.y[i], z)
                if t in seen:
                    continue
                seen.add(t)
                t0 = time.perf_counter()
                r = client.get(f"{url}/tiles/{z}/{t[0]}/{t[1]}.pbf")
                times.append(time.perf_counter() - t0)
                assert r.status_code == 200, r.text
                sizes.append(len(r.content))
                if len(times) == tiles:
                    break
            out[z] = (np.array(times), np.array(sizes))
    return out


def first_map(db) -> tuple[float, int]:
    with running_server(db) as url, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium(), args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1400, "height": 850})
        errors = []
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        t0 = time.perf_counter()
        page.goto(url)
        page.wait_for_function("window.roadmetry && window.roadmetry.ready", timeout=60000)
        dt = time.perf_counter() - t0
        drawn = page.evaluate("window.roadmetry.map.queryRenderedFeatures("
                              "{layers: ['sections-line']}).length")
        out = ROOT / "bench" / "out" / "serve" / "first_map.png"
        page.screenshot(path=str(out))
        browser.close()
    assert not errors, errors
    return dt, drawn


def report(name, res):
    print(f"\n{name}: tile times over HTTP, ms (each tile asked once)")
    print("zoom  tiles  median    p95    max   mean KB")
    every = []
    for z, (t, s) in res.items():
        every.append(t)
        print(f"{z:4d} {len(t):6d} {1e3 * np.median(t):7.1f} {1e3 * np.percentile(t, 95):6.1f} "
              f"{1e3 * t.max():6.1f} {s.mean() / 1024:9.1f}")
    every = np.concatenate(every)
    print(f" all {len(every):6d} {1e3 * np.median(every):7.1f} "
          f"{1e3 * np.percentile(every, 95):6.1f} {1e3 * every.max():6.1f}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--roads", type=int, default=50)
    ap.add_argument("--road-km", type=float, default=10.0)
    ap.add_argument("--surveys", type=int, default=3)
    ap.add_argument("--tiles", type=int, default=60)
    ap.add_argument("--postgres", default=os.environ.get("ROADMETRY_BENCH_POSTGRES"))
    ap.add_argument("--keep", action="store_true", help="reuse a network written before")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    folder = ROOT / "bench" / "out" / "serve"
    folder.mkdir(parents=True, exist_ok=True)
    gpkg = folder / "network.gpkg"
    kw = dict(roads=args.roads, road_km=args.road_km, surveys=args.surveys, seed=args.seed,
              area_km=100.0)
    print(f"{platform.node()}: {os.cpu_count()} cores; network of {args.roads} roads x "
          f"{args.road_km:g} km x {args.surveys} surveys, two lanes, 10 m sections")
    if not (args.keep and gpkg.exists()):
        gpkg.unlink(missing_ok=True)
        t0 = time.perf_counter()
        write_network(str(gpkg), **kw)
        print(f"GeoPackage written in {time.perf_counter() - t0:.0f} s "
              f"({gpkg.stat().st_size / 2 ** 20:.0f} MB)")
    if args.postgres and not args.keep:
        import psycopg

        with psycopg.connect(args.postgres, autocommit=True) as conn:
            conn.execute("DROP TABLE IF EXISTS trends, sections, profiles, surveys, "
                         "roadmetry_meta CASCADE")
        t0 = time.perf_counter()
        write_network(args.postgres, **kw)
        print(f"PostGIS written in {time.perf_counter() - t0:.0f} s")
    t0 = time.perf_counter()
    view = NetworkView(str(gpkg))
    print(f"index of {len(view.index)} sections built in {time.perf_counter() - t0:.2f} s "
          "(at the server's start)")
    view.close()
    report("GeoPackage", tile_times(gpkg, tiles=args.tiles, seed=args.seed))
    if args.postgres:
        report("PostGIS", tile_times(args.postgres, tiles=args.tiles, seed=args.seed))
    dt, drawn = first_map(gpkg)
    print(f"\nfirst map in headless Chromium (GeoPackage): {dt:.2f} s from the request to "
          f"the map drawn, {drawn} lines of lanes on screen")
    if args.postgres:
        dt, drawn = first_map(args.postgres)
        print(f"first map in headless Chromium (PostGIS): {dt:.2f} s, {drawn} lines")


if __name__ == "__main__":
    main()
