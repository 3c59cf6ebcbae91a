"""A road network on a Dask cluster: `roadmetry network run` in one process, on one worker
and on two, over the same seeded synthetic network.

    python bench/bench_scale.py [--km 20] [--surveys 10] [--spacing 0.1] [--workers 1 2]

The network: ``surveys`` two-lane roads of km / surveys each, every one its own seeded
alignment (straights and arcs of 300-1500 m radius, either hand), grades, ruts growing
along it, ISO 8608 class B or C roughness, a mobile-mapping survey at ``spacing`` m (one
round trip, 3 mm noise). They are simulated once, as tasks on a local Dask cluster, into
bench/data/scale-<km>km-<n>/ (kept for reruns), with a manifest.

Then `roadmetry.pipeline.network_run.run_network` runs the manifest into a fresh folder and
a fresh GeoPackage: in this process (no Dask), then on a local cluster of each ``--workers``
count (one thread a worker). Printed per configuration: wall time, the largest peak
resident memory of a worker process (of this process, without Dask), lane-km, lane-km per
worker-hour; the speedup against the single process; and whether every survey's
sections.csv, transverse_profiles.csv and deformation_regions.csv are byte-equal to the
single process's. One line of JSON at the end.
"""

from __future__ import annotations

import argparse
import filecmp
import json
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def road_yaml(k: int, length_m: float, spacing_m: float) -> str:
    """Road ``k`` of the network (seeded by k): alignment, grades, ruts, roughness."""
    import numpy as np

    rng = np.random.default_rng(1000 + k)
    elements, done = [], 0.0
    while done < length_m - 1e-6:
        part = float(min(rng.uniform(150, 400), length_m - done))
        if rng.random() < 0.5 or part < 60:
            elements.append(f"  - {{straight: {part:.1f}}}")
        else:
            radius = float(rng.uniform(300, 1500)) * (1 if rng.random() < 0.5 else -1)
            elements.append(f"  - {{arc: [{part:.1f}, {radius:.0f}]}}")
        done += part
    z = np.cumsum(np.r_[10.0, rng.uniform(-0.02, 0.02, 4) * length_m / 4])
    vertical = ", ".join(f"[{s:.0f}, {h:.2f}]" for s, h in
                         zip(np.linspace(0, length_m, 5), z))
    d0, d1 = rng.uniform(2, 6), rng.uniform(8, 18)
    cls = "B" if k % 2 == 0 else "C"
    return f"""name: scale-road-{k}
length_m: {length_m:.1f}
alignment:
{chr(10).join(elements)}
lanes_m: [-3.5, 0, 3.5]
vertical: [{vertical}]
cross_slope_pct: 2.5
crown_m: 0
ruts:
  - {{offset_m: -2.625, stations_m: [0, {length_m:.0f}], depth_mm: [{d0:.1f}, {d1:.1f}], width_m: 0.8}}
  - {{offset_m: 0.875, stations_m: [0, {length_m:.0f}], depth_mm: [{d0 / 2:.1f}, {d1 / 2:.1f}], width_m: 0.8}}
roughness: {cls}
survey: {{sensor: mms, spacing_m: {spacing_m:g}, noise_mm: 3, round_trips: 1, crs: "EPSG:28992"}}
"""


def simulate_one(yaml_path: str, folder: str) -> str:
    from roadmetry.simulate.presets import from_yaml
    from roadmetry.simulate.run import write_survey

    Path(folder).mkdir(parents=True, exist_ok=True)
    write_survey(from_yaml(yaml_path), Path(folder), seed=int(Path(folder).name.split("-")[-1]))
    return folder


def make_network(data: Path, surveys: int, km: float, spacing: float, workers: int) -> Path:
    import distributed

    manifest = data / "manifest.csv"
    if manifest.exists():
        return manifest
    data.mkdir(parents=True, exist_ok=True)
    todo = []
    for k in range(surveys):
        y = data / f"road-{k}.yaml"
        y.write_text(road_yaml(k, 1000 * km / surveys, spacing))
        todo.append((str(y), str(data / f"road-{k}")))
    t0 = time.perf_counter()
    with distributed.LocalCluster(n_workers=workers, threads_per_worker=1,
                                  dashboard_address=":0") as cluster, \
            distributed.Client(cluster, set_as_default=False) as client:
        futures = [client.submit(simulate_one, y, f, pure=False) for y, f in todo]
        client.gather(futures)
    print(f"simulated {surveys} roads, {km:g} km, in {time.perf_counter() - t0:.0f} s "
          f"on {workers} workers", flush=True)
    lines = ["input,path,road,date,sensor"]
    for k in range(surveys):
        lines.append(f"road-{k}/cloud.laz,road-{k}/centreline.csv,R{k},2026-05-{1 + k % 28:02d},"
                     "cloud")
    manifest.write_text("\n".join(lines) + "\n")
    return manifest


def run_config(manifest: Path, out: Path, workers: int | None) -> dict:
    from roadmetry.config import load_config
    from roadmetry.pipeline.network_run import run_network

    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    cfg = load_config(None, {"report.html": False, "run.workers": workers})
    t0 = time.perf_counter()
    done = run_network(manifest, out / "runs", out / "network.gpkg", cfg)
    wall = time.perf_counter() - t0
    rows = done.rows
    bad = [r for r in rows if r["status"] not in ("added", "replaced")]
    if bad:
        raise SystemExit(f"failed surveys: {bad}")
    lane_km = sum(float(r["lane_km"]) for r in rows)
    n = workers or 1
    return {"workers": workers or 0, "wall_s": round(wall, 1),
            "peak_rss_mb_per_worker": max(float(r["peak_rss_mb"]) for r in rows),
            "lane_km": round(lane_km, 2),
            "lane_km_per_worker_hour": round(lane_km / (wall / 3600) / n, 1),
            "survey_s": sorted(float(r["seconds"]) for r in rows)}


def same_outputs(a: Path, b: Path) -> bool:
    for folder in sorted((a / "runs").iterdir()):
        if not folder.is_dir():
            continue
        for name in ("sections.csv", "transverse_profiles.csv", "deformation_regions.csv"):
            if not filecmp.cmp(folder / name, b / "runs" / folder.name / name, shallow=False):
                return False
    return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--km", type=float, default=20.0)
    ap.add_argument("--surveys", type=int, default=10)
    ap.add_argument("--spacing", type=float, default=0.1)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--data", type=Path, default=None)
    args = ap.parse_args()
    data = args.data or ROOT / "bench" / "data" / f"scale-{args.km:g}km-{args.surveys}"
    manifest = make_network(data, args.surveys, args.km, args.spacing, max(args.workers))
    out = ROOT / "bench" / "out" / "scale"
    results = [run_config(manifest, out / "single", None)]
    print(json.dumps(results[-1]), flush=True)
    for w in args.workers:
        results.append(run_config(manifest, out / f"workers-{w}", w))
        results[-1]["speedup"] = round(results[0]["wall_s"] / results[-1]["wall_s"], 2)
        results[-1]["same_as_single"] = same_outputs(out / "single", out / f"workers-{w}")
        print(json.dumps(results[-1]), flush=True)
    print(json.dumps({"km": args.km, "surveys": args.surveys, "spacing_m": args.spacing,
                      "runs": results}))


if __name__ == "__main__":
    sys.exit(main())
