"""The whole ``roadmetry run`` on a drone-like cloud: 100 M points over 1 km x 8 m.

    python bench/bench_run.py --points 100e6

The cloud is simulated once into bench/data/drone_<N>M.laz (kept for reruns): two 3.5 m
lanes with 0.5 m beyond each edge, a gentle S-bend, ruts, settlements, class B
roughness, 5 mm noise, RGB with white markings (12,500 points/m2, about 9 mm apart),
written in 50 m strips. Then ``roadmetry run`` runs on it in a child process; its wall
time and peak memory (the child's maximum RSS) are reported.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DATA = HERE / "data"


def scenario():
    from roadmetry.simulate.alignment import Alignment, arc, straight
    from roadmetry.simulate.surface import ISO8608_GD0, Depression, RoadSurface, Rut, VerticalCurve

    road = Alignment([straight(300.0), arc(200.0, 500.0), arc(200.0, -500.0), straight(300.0)],
                     start=(500000.0, 5000000.0))
    surface = RoadSurface(
        lane_edges_m=(-3.5, 0.0, 3.5),
        vertical=(VerticalCurve(0.0, 50.0), VerticalCurve(500.0, 55.0, 300.0),
                  VerticalCurve(1000.0, 52.0)),
        ruts=(Rut(-2.625, (0, 1000), (5, 20)), Rut(-0.875, (0, 1000), (3, 10)),
              Rut(0.875, (0, 1000), (3, 8)), Rut(2.625, (0, 1000), (6, 15))),
        depressions=tuple(Depression(s, t, 1.5, 25.0, seed=i) for i, (s, t) in
                          enumerate([(150, 1.5), (420, -1.8), (780, 2.0)])),
        roughness_gd0=ISO8608_GD0["B"], length_m=1000.0, curvature=road.curvature)
    return road, surface


def make(points: int, path: Path):
    import laspy

    from roadmetry.simulate.sensors import RGB, marking_mask

    road, surf = scenario()
    strips = 20
    per = points // strips
    header = laspy.LasHeader(point_format=7, version="1.4")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.array([500000.0, 5000000.0, 0.0])
    tmp = path.with_suffix(".tmp-laz")
    with laspy.open(tmp, mode="w", header=header, do_compress=True,
                    laz_backend=laspy.LazBackend.LazrsParallel) as w:
        for k in range(strips):
            rng = np.random.default_rng([1, k])
            s = np.sort(rng.uniform(k * 50.0, (k + 1) * 50.0, per))
            t = rng.uniform(-4.0, 4.0, per)
            z = surf.height(s, t) + rng.normal(0, 0.005, per)
            x, y = road.to_world(s, t)
            paint = marking_mask(s, t, surf.lane_edges_m)
            grey = np.where(paint, RGB[1][0], RGB[0][0]) + rng.normal(0, 8, per)
            rec = laspy.ScaleAwarePointRecord.zeros(per, header=header)
            rec.x, rec.y, rec.z = x, y, z
            c = (grey.clip(0, 255) * 257).astype(np.uint16)
            rec.red = rec.green = rec.blue = c
            rec.gps_time = s / 5.0
            w.write_points(rec)
    os.replace(tmp, path)
    sx = np.arange(0.0, 1000.0 + 1e-9, 0.5)
    cx, cy = road.to_world(sx, np.zeros_like(sx))
    np.savetxt(path.with_suffix(".centreline.csv"), np.column_stack([cx, cy]), delimiter=",",
               header="x,y", comments="", fmt="%.4f")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--points", type=float, default=100e6)
    a = ap.parse_args(argv)
    points = int(a.points)
    DATA.mkdir(exist_ok=True)
    cloud = DATA / f"drone_{points // 1_000_000}M.laz"
    t_make = None
    if not cloud.exists():
        t0 = time.perf_counter()
        make(points, cloud)
        t_make = time.perf_counter() - t0
    out = DATA / f"drone_{points // 1_000_000}M_run"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "roadmetry.cli", "run", str(cloud), "--path",
                    str(cloud.with_suffix(".centreline.csv")), "-o", str(out), "--overwrite"],
                   check=True, stdout=subprocess.DEVNULL)
    seconds = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    summary = json.loads((out / "summary.json").read_text())
    print(json.dumps({"points": points, "file_mb": round(cloud.stat().st_size / 2 ** 20),
                      "seconds_make": round(t_make, 1) if t_make else None,
                      "seconds_run": round(seconds, 1), "peak_rss_mb": round(peak),
                      "lanes": summary["lanes"], "sections": summary["sections"],
                      "stages": (out / "log.txt").read_text().splitlines()}))


if __name__ == "__main__":
    main()
