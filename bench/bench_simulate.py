"""Time to simulate a preset survey with its ground truth (``roadmetry simulate``).

    python bench/bench_simulate.py two-lane-shallow-ruts rural-1km-uav

One line of JSON per preset: seconds, points, peak RSS. Each preset runs in a fresh
process, so the peak memory is its own.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def one(name: str, seed: int) -> dict:
    from roadmetry.simulate.presets import preset
    from roadmetry.simulate.run import write_survey

    sc = preset(name, seed)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = write_survey(sc, Path(tmp), seed=seed)
        seconds = time.perf_counter() - t0
        size = sum(f.stat().st_size for f in Path(tmp).rglob("*") if f.is_file())
    return {"preset": name, "sensor": summary["sensor"], "length_m": sc.length_m,
            "obstacles": len(sc.obstacles), "points": summary["points"],
            "seconds": round(seconds, 1), "output_mb": round(size / 2 ** 20, 1),
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("presets", nargs="+")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        print(json.dumps(one(a.presets[0], a.seed)), flush=True)
        return
    for name in a.presets:
        subprocess.run([sys.executable, __file__, name, "--seed", str(a.seed), "--one"],
                       check=True)


if __name__ == "__main__":
    main()
