"""The true orthophoto of ``roadmetry photo`` against the rendered pavement's true colour.

    python bench/bench_orthophoto.py [--seed 0] [--keep DIR]

The survey of tests/photo/test_photo.py: ``photo-street-short`` rendered (15 images of
1400 x 933 px, 5 mm GSD, a parked and two moving cars, painted targets), reconstructed
with the true poses, the ground control and the vehicle detector of tests/data/detector;
its ``orthophoto.tif`` scored by :func:`roadmetry.simulate.score.photo_ortho` (grey-level
r and median difference against the truth, share seen, r under the moving cars), with
the orthophoto's size and pixel and the job's seconds per stage. One line of JSON.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from roadmetry.simulate.presets import photo_street_short
from roadmetry.simulate.run import write_survey
from roadmetry.simulate.score import photo_ortho

DETECTOR = Path(__file__).resolve().parents[1] / "tests" / "data" / "detector" / \
    "vehicles-yolov8n.pt"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--keep", type=Path, default=None, help="work here and keep the files")
    a = ap.parse_args(argv)
    sc = photo_street_short(a.seed)
    with tempfile.TemporaryDirectory() as tmp:
        work = a.keep or Path(tmp)
        sim, photo = work / "sim", work / "photo"
        t0 = time.perf_counter()
        if not (sim / "images").exists():
            sim.mkdir(parents=True, exist_ok=True)
            write_survey(sc, sim, seed=a.seed)
        t_render = time.perf_counter() - t0
        subprocess.run([sys.executable, "-m", "roadmetry.cli", "photo", str(sim / "images"),
                        "--poses", str(sim / "cameras_true.csv"), "--gcp",
                        str(sim / "gcps.csv"), "-o", str(photo), "--crs", "EPSG:28992",
                        "--detector", f"yolo:{DETECTOR}", "--overwrite"], check=True,
                       stdout=subprocess.DEVNULL)
        summary = json.loads((photo / "photo_summary.json").read_text())
        print(json.dumps({"seed": a.seed, **photo_ortho(sc, photo / "orthophoto.tif",
                                                        seed=a.seed),
                          "orthophoto_px": summary["orthophoto_px"],
                          "orthophoto_gsd_m": round(summary["orthophoto_gsd_m"], 6),
                          "seconds_render": round(t_render, 1),
                          "seconds": summary["seconds"]}), flush=True)


if __name__ == "__main__":
    main()
