"""Frame + grid throughput and peak memory, with CloudCompare's rasterize as the peer.

Cases (each runs in its own process so that its peak memory is its own):

    python bench/bench_frame_grid.py corridor --points 20e6 --threads 1
    python bench/bench_frame_grid.py corridor --points 20e6 --threads 2
    python bench/bench_frame_grid.py laz --points 100e6        # streamed from a LAZ file
    python bench/bench_frame_grid.py cloudcompare --points 20e6
    python bench/bench_frame_grid.py all                        # all of the above

The corridor is generated: a chain of 300 m-radius arcs turning 30 degrees alternately
left and right (157 m each), points uniform over
+-10 m at 500 points/m2 (mobile-mapping density), a 2 % crown and 3 mm noise.
Generated files go to bench/data/ (not kept in the repository).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DATA = HERE / "data"
DENSITY = 500.0  # points per m2
HALF_WIDTH = 10.0


def corridor(total: int, start: int = 0, n: int | None = None, *, shuffled: bool = False):
    """Points ``start .. start + n`` of a ``total``-point corridor, deterministic.

    Returns x, y, z, intensity, gps_time and the path's poses. The points come in
    acquisition order (station rising, as in a survey file) unless ``shuffled``.
    """
    n = total if n is None else n
    poses_fn, point, length = road(total)
    rng = np.random.default_rng([0, start])
    u = rng.uniform(start / total * length, (start + n) / total * length, n)
    if not shuffled:
        u.sort()
    t = rng.uniform(-HALF_WIDTH, HALF_WIDTH, n)
    xy = point(u, t)
    z = 0.02 * (2.0 - np.abs(t)) + rng.normal(0.0, 0.003, n)
    return xy[:, 0], xy[:, 1], z, rng.uniform(0, 4000, n), u / 5.6, poses_fn(1.5)


def road(n: int):
    """The corridor's centreline for ``n`` points: arcs of 300 m turning 30 deg."""
    from roadmetry.testing import arc_chain

    length = n / (DENSITY * 2 * HALF_WIDTH)
    arc = 300.0 * np.pi / 6
    count = max(1, int(np.ceil(length / arc)))
    return arc_chain(300.0, length / count / 300.0, count)


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _config(threads, **grid):
    from roadmetry.config import load_config

    over = {"run.threads": threads}
    over.update({f"grid.{k}": v for k, v in grid.items()})
    return load_config(overrides=over)


# --------------------------------------------------------------------------- cases


def case_corridor(points: int, threads: int, shuffled: bool = False) -> dict:
    from roadmetry.io.base import PointChunk
    from roadmetry.io.memory import ArrayReader
    from roadmetry.pipeline.survey import grid_survey, prepare
    from roadmetry.road.path import RoadPath

    x, y, z, inten, _, poses = corridor(points, shuffled=shuffled)
    reader = ArrayReader(PointChunk(x, y, z, {"intensity": inten}))
    cfg = _config(threads)
    warm = ArrayReader(PointChunk(x[:10_000], y[:10_000], z[:10_000],
                                  {"intensity": inten[:10_000]}))
    with tempfile.TemporaryDirectory() as tmp:  # compile the kernels outside the timing
        grid_survey(prepare(warm, RoadPath(poses), cfg), Path(tmp), cfg)
    with tempfile.TemporaryDirectory() as tmp:
        survey = prepare(reader, RoadPath(poses), cfg)
        _, st = grid_survey(survey, Path(tmp), cfg)
    return {"case": "corridor" + (" shuffled" if shuffled else ""), "points": points,
            "threads": threads} | _rates(points, st)


def _rates(points: int, st: dict) -> dict:
    """Per-core rates from CPU seconds (all threads), and the wall-clock breakdown."""
    cpu = st["cpu_seconds_frame"] + st["cpu_seconds_bucket"] + st["cpu_seconds_grid"]
    return {"frame_s": st["seconds_frame"], "bucket_s": st["seconds_bucket"],
            "grid_and_write_s": st["seconds_grid_write"], "write_s": st["seconds_write"],
            "cpu_frame_s": st["cpu_seconds_frame"], "cpu_bucket_s": st["cpu_seconds_bucket"],
            "cpu_grid_s": st["cpu_seconds_grid"],
            "frame_Mpts_s_per_core": round(points / st["cpu_seconds_frame"] / 1e6, 2),
            "frame_grid_Mpts_s_per_core": round(points / cpu / 1e6, 2),
            "peak_rss_mb": round(peak_rss_mb())}


def make_laz(points: int, path: Path) -> None:
    import laspy

    header = laspy.LasHeader(point_format=1, version="1.4")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.zeros(3)
    block = 5_000_000
    tmp = path.with_suffix(".tmp-laz")
    with laspy.open(tmp, mode="w", header=header, do_compress=True,
                    laz_backend=laspy.LazBackend.LazrsParallel) as w:
        for start in range(0, points, block):
            n = min(block, points - start)
            x, y, z, inten, gps, _ = corridor(points, start, n)
            rec = laspy.ScaleAwarePointRecord.zeros(n, header=header)
            rec.x, rec.y, rec.z = x, y, z
            rec.intensity = inten.astype(np.uint16)
            rec.gps_time = gps
            w.write_points(rec)
    os.replace(tmp, path)


def case_laz(points: int, threads: int) -> dict:
    from roadmetry.pipeline.survey import grid_survey, prepare
    from roadmetry.road.path import RoadPath

    f = DATA / f"corridor_{points // 1_000_000}M.laz"
    poses_fn, _, _ = road(points)
    cfg = _config(threads)
    with tempfile.TemporaryDirectory(dir=DATA) as tmp:
        survey = prepare(f, RoadPath(poses_fn(1.5)), cfg)
        t0 = time.perf_counter()
        _, st = grid_survey(survey, Path(tmp), cfg)
        total = time.perf_counter() - t0
    decode = st["seconds_read_frame_bucket"] - st["seconds_frame"] - st["seconds_bucket"]
    return {"case": "laz", "points": points, "threads": threads,
            "file_mb": round(f.stat().st_size / 2 ** 20), "decode_s": round(decode, 2),
            "spilled_points": st["points_spilled"], "total_s": round(total, 2)} | \
        _rates(points, st)


def case_roadmetry_raster(points: int, threads: int) -> dict:
    """Our gridding step on the PLY given to CloudCompare: the same points, 5 cm square cells.

    The step as the pipeline runs it, without the frame (the PLY is already straight) and
    without writing files: points bucketed into station windows (2 M-point chunks, as
    read), then each window gridded (count, mean, median, std, min, max), on ``threads``.
    """
    import numba

    from roadmetry.io import open_cloud
    from roadmetry.road.windows import WindowStore, map_windows
    from roadmetry.surface.grid import GridSpec, grid_points

    numba.set_num_threads(threads)
    f = DATA / f"straight_{points // 1_000_000}M.ply"
    t0 = time.perf_counter()
    pts = open_cloud(f).read()
    load_s = time.perf_counter() - t0
    window_m, chunk = 25.0, 2_000_000
    spec = GridSpec.for_road(0.0, float(pts.x.max()), HALF_WIDTH, cell_s_m=0.05, cell_t_m=0.05)
    per_window = int(round(window_m / 0.05))

    def step(n):
        with tempfile.TemporaryDirectory(dir=DATA) as tmp:
            store = WindowStore(window_m=window_m, scratch=tmp)
            for a in range(0, n, chunk):
                store.add_points(pts.x[a:min(n, a + chunk)], pts.y[a:min(n, a + chunk)],
                                 pts.z[a:min(n, a + chunk)])

            def one(item):
                k, w = item
                cols = spec.columns(k * per_window, min((k + 1) * per_window, spec.n_s))
                return grid_points(w["s"], w["t"], w["z"], spec=cols)[0]

            return sum(int(g["count"].sum()) for g in map_windows(one, store.windows(),
                                                                     workers=threads))

    step(10_000)  # compile the kernels outside the timing
    t0 = time.perf_counter()
    counted = step(len(pts))
    grid_s = time.perf_counter() - t0
    return {"case": "roadmetry-grid-5cm", "points": points, "threads": threads,
            "load_s": round(load_s, 2), "grid_step_s": round(grid_s, 2), "counted": counted,
            "peak_rss_mb": round(peak_rss_mb())}


def make_ply(points: int, path: Path) -> None:
    """A straight corridor (x = station, y = offset) as binary PLY for CloudCompare."""
    length = points / (DENSITY * 2 * HALF_WIDTH)
    rng = np.random.default_rng(1)
    a = np.zeros(points, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    a["x"] = rng.uniform(0, length, points)
    a["y"] = rng.uniform(-HALF_WIDTH, HALF_WIDTH, points)
    a["z"] = 0.02 * (2.0 - np.abs(a["y"])) + rng.normal(0, 0.003, points)
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {points}\n"
            "property float x\nproperty float y\nproperty float z\nend_header\n").encode()
    with open(path, "wb") as fh:
        fh.write(head)
        a.tofile(fh)


def cloudcompare(ply: Path, rasterize: bool) -> float:
    exe = shutil.which("CloudCompare")
    if exe is None:
        raise SystemExit("CloudCompare not found: apt-get install cloudcompare")
    cmd = [exe, "-SILENT", "-AUTO_SAVE", "OFF", "-O", str(ply)]
    if rasterize:  # the grid itself; this Debian build has no GDAL to write a raster
        cmd += ["-RASTERIZE", "-GRID_STEP", "0.05", "-PROJ", "AVG"]
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
    dt = time.perf_counter() - t0
    if rasterize and "Raster grid" not in out.stdout:
        raise SystemExit(f"CloudCompare did not rasterize:\n{out.stdout[-2000:]}")
    return dt


def run_case(name: str, points: int, threads: int) -> dict:
    cmd = [sys.executable, __file__, "_case", name, "--points", str(points), "--threads",
           str(threads)]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(out.stderr)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("what", choices=["corridor", "laz", "cloudcompare", "all", "_case"])
    ap.add_argument("case", nargs="?")
    ap.add_argument("--points", type=float, default=None)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    if a.what == "_case":
        fn = {"corridor": case_corridor, "laz": case_laz,
              "corridor-shuffled": lambda n, k: case_corridor(n, k, shuffled=True),
              "roadmetry-raster": case_roadmetry_raster}[a.case]
        print(json.dumps(fn(int(a.points), a.threads)))
        return
    DATA.mkdir(exist_ok=True)
    results = []
    if a.what in ("corridor", "all"):
        n = int(a.points or 20e6)
        for threads in ([1, 2] if a.what == "all" else [a.threads]):
            results.append(run_case("corridor", n, threads))
            print(json.dumps(results[-1]), flush=True)
        # Worst case: points in random order (every chunk touches every window).
        results.append(run_case("corridor-shuffled", n, a.threads))
        print(json.dumps(results[-1]), flush=True)
    if a.what in ("laz", "all"):
        n = int(100e6 if a.what == "all" or a.points is None else a.points)
        f = DATA / f"corridor_{n // 1_000_000}M.laz"
        if not f.exists():
            t0 = time.perf_counter()
            make_laz(n, f)
            print(f"# wrote {f} in {time.perf_counter() - t0:.0f} s", flush=True)
        for threads in ([2] if a.what == "all" else [a.threads]):
            results.append(run_case("laz", n, threads))
            print(json.dumps(results[-1]), flush=True)
    if a.what in ("cloudcompare", "all"):
        n = int(20e6 if a.what == "all" or a.points is None else a.points)
        ply = DATA / f"straight_{n // 1_000_000}M.ply"
        if not ply.exists():
            make_ply(n, ply)
        ours1, ours2, load, both = [], [], [], []
        for _ in range(a.repeat):
            ours1.append(run_case("roadmetry-raster", n, 1))
            ours2.append(run_case("roadmetry-raster", n, 2))
            load.append(cloudcompare(ply, False))
            both.append(cloudcompare(ply, True))
        cc_step = float(np.median(np.array(both) - np.array(load)))
        one = float(np.median([r["grid_step_s"] for r in ours1]))
        two = float(np.median([r["grid_step_s"] for r in ours2]))
        row = {"case": "cloudcompare-vs-roadmetry", "points": n, "cell_m": 0.05,
               "cc_load_s": [round(v, 2) for v in load], "cc_load_rasterize_s":
               [round(v, 2) for v in both], "cc_rasterize_s": round(cc_step, 2),
               "roadmetry_load_s": [r["load_s"] for r in ours1],
               "roadmetry_grid_1_thread_s": [r["grid_step_s"] for r in ours1],
               "roadmetry_grid_2_threads_s": [r["grid_step_s"] for r in ours2],
               "ratio_1_thread": round(cc_step / one, 2),
               "ratio_2_threads": round(cc_step / two, 2)}
        results.append(row)
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
