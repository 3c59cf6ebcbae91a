"""Cracks from a rendered drone survey: images -> ``roadmetry photo`` (true poses) ->
its true orthophoto -> ``roadmetry cracks``, against the simulator's cracks.

    python bench/bench_drone_cracks.py [--gsd-mm 2.0] [--seed 0] [--keep DIR]

The photo street (two lanes, 7 m) with random cracks (longitudinal, transverse and
alligator; ``roadmetry.simulate.presets.random_cracks``) and no traffic, flown at the
height that gives ``--gsd-mm`` over stations 12.5-14.5 m in six strips 1.12 m apart
(75 % forward overlap); the orthophoto at that pixel (the images' own varies by a few
thousandths with the ground's height). The orthophoto's crack mask is scored against the pixels whose
centre lies on a crack (pixel F1 with a 2 px tolerance, false cracked area on the sound
pavement beyond 2 px), over the lanes within the flown stations where the orthophoto saw
the pavement. One line of JSON.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import rasterio

from roadmetry.cracks.score import false_area_pct, pixel_scores
from roadmetry.simulate.imagery import world_to_frame
from roadmetry.simulate.presets import photo_street_short, random_cracks
from roadmetry.simulate.run import write_survey


def scenario(gsd_mm: float, seed: int):
    sc = photo_street_short(seed)
    rng = np.random.default_rng([seed, 29])
    surface = replace(sc.surface, cracks=random_cracks(
        rng, list(sc.surface.lanes), sc.length_m, longitudinal=6, transverse=12, alligator=2))
    height = sc.flight.height_m * gsd_mm / sc.flight.gsd_mm
    flight = replace(sc.flight, height_m=height, gsd_mm=gsd_mm, start_m=12.5, end_m=14.5,
                     strip_offsets_m=tuple(np.round(np.arange(-2.8, 2.81, 1.12), 2)),
                     gcp_every_m=0.0)
    return replace(sc, surface=surface, obstacles=(), flight=flight)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--gsd-mm", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--keep", type=Path, default=None, help="work here and keep the files")
    a = ap.parse_args(argv)
    sc = scenario(a.gsd_mm, a.seed)
    with tempfile.TemporaryDirectory() as tmp:
        work = a.keep or Path(tmp)
        sim, photo, cracks = work / "sim", work / "photo", work / "cracks"
        t0 = time.perf_counter()
        if not (sim / "images").exists():
            sim.mkdir(parents=True, exist_ok=True)
            write_survey(sc, sim, seed=a.seed)
        t_render = time.perf_counter() - t0
        run = [sys.executable, "-m", "roadmetry.cli"]
        t0 = time.perf_counter()
        subprocess.run(run + ["photo", str(sim / "images"), "--poses",
                              str(sim / "cameras_true.csv"), "--crs", "EPSG:28992", "-o",
                              str(photo), "--overwrite", "--set",
                              f"photo.height_m={sc.flight.height_m:g}", "--set",
                              f"photo.ortho_gsd_m={a.gsd_mm / 1000:g}"],
                       check=True, stdout=subprocess.DEVNULL)
        t_photo = time.perf_counter() - t0
        t0 = time.perf_counter()
        subprocess.run(run + ["cracks", str(photo / "orthophoto.tif"), "-o", str(cracks),
                              "--overwrite"], check=True, stdout=subprocess.DEVNULL)
        t_cracks = time.perf_counter() - t0
        with rasterio.open(photo / "orthophoto.tif") as src:
            seen = src.read(4) > 0
            tr = src.transform
        with rasterio.open(cracks / "orthophoto_crack_mask.tif") as src:
            found = src.read(1) > 0
        h, w = seen.shape
        cols, rows = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
        x, y = tr.c + cols.ravel() * tr.a, tr.f + rows.ravel() * tr.e
        s, t = world_to_frame(sc.alignment, sc.length_m, x, y)
        lo, hi = sc.surface.lane_edges_m[0], sc.surface.lane_edges_m[-1]
        on = ((s >= sc.flight.start_m) & (s <= sc.flight.end_m) & (t >= lo) & (t <= hi))
        on = on.reshape(h, w) & seen
        truth = np.zeros(h * w, bool)
        truth[on.ravel()] = sc.surface.cracks_m(s[on.ravel()], t[on.ravel()]) < 0
        truth = truth.reshape(h, w)
        scores = pixel_scores(found & on, truth, tol_px=2.0)
        print(json.dumps({"gsd_mm": a.gsd_mm, "seed": a.seed, "ortho_px": [w, h],
                          "pixels_scored": int(on.sum()),
                          "truth_crack_pct": round(100 * float(truth[on].mean()), 2),
                          **{k: round(v, 3) if isinstance(v, float) else v
                             for k, v in scores.items()},
                          "false_area_pct": round(false_area_pct(found, truth, on), 3),
                          "seconds_render": round(t_render, 1),
                          "seconds_photo": round(t_photo, 1),
                          "seconds_cracks": round(t_cracks, 1)}), flush=True)


if __name__ == "__main__":
    main()
