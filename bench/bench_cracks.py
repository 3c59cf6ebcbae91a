"""Crack detection against rendered truth, on surveys the shipped model was not trained
on, and its speed.

    python bench/bench_cracks.py [--sections 4] [--methods unet ridge] [--seed 1000]
        [--weights crack_unet.pt] [--gsd 0.002]

Renders SECTIONS lane sections of 10 m x 3.5 m at GSD per pixel (2 mm; roadmetry.simulate.
pavement; seeds from SEED, the held-out "new" texture and the training ones, lighting
outside the training range (gains 0.6 and 1.3), markings, stains, patches, joints,
shadows, a manhole), runs each method, and prints per section: pixel precision, recall
and F1 with a 2 px tolerance, the cracking ratio by the 0.5 m mesh rule against the same
rule on the truth mask, the false cracked area on the distractors and on all sound
pavement, and the speed in megapixels per second on one core.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from roadmetry.config import CracksConfig
from roadmetry.cracks.job import find_cracks
from roadmetry.cracks.mesh import mesh_ratio
from roadmetry.cracks.score import false_area_pct, pixel_scores
from roadmetry.simulate.pavement import patch_cracks, render_pavement

GSD = 0.002
LOOKS = [("new", (0.6, 0.25)), ("dense", (1.3, -0.2)), ("coarse", (0.6, 0.0)),
         ("worn", (1.3, 0.3)), ("new", (1.0, -0.3)), ("dense", (0.65, 0.3))]


def section(seed: int, texture: str, light, gsd: float = GSD):
    rng = np.random.default_rng(seed)
    s_m, t_m = (0.0, 10.0), (0.0, 3.5)
    cracks = patch_cracks(rng, s_m=s_m, t_m=t_m, longitudinal=int(rng.integers(1, 4)),
                          transverse=int(rng.integers(2, 6)), alligator=int(rng.integers(0, 3)))
    return render_pavement(cracks, s_m=s_m, t_m=t_m, gsd_m=gsd, seed=seed, texture=texture,
                           light=light, markings=[(3.35, 3.5)], stains=3, patches=1,
                           joints=1, manholes=1, shadows=3)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sections", type=int, default=4)
    ap.add_argument("--methods", nargs="+", default=["unet", "ridge"])
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--weights", default=None, help="the U-Net's weights (default: shipped)")
    ap.add_argument("--gsd", type=float, default=GSD, help="pixel size, m")
    args = ap.parse_args()
    gsd = args.gsd
    import torch

    torch.set_num_threads(1)
    import numba

    numba.set_num_threads(1)
    print(f"{platform.node()}: one core (torch and numba threads 1); 10 m x 3.5 m sections "
          f"at {1000 * gsd:g} mm")
    rows = {m: [] for m in args.methods}
    for k in range(args.sections):
        texture, light = LOOKS[k % len(LOOKS)]
        t0 = time.perf_counter()
        p = section(args.seed + k, texture, light, gsd)
        t_render = time.perf_counter() - t0
        truth = mesh_ratio(p.cracks, gsd_m=gsd)
        sound = ~p.cracks
        print(f"\nsection {k}: texture {texture}, light {light}, rendered in {t_render:.0f} s;"
              f" truth: {truth.length_m:.1f} m of cracks, ratio {truth.ratio_pct:.1f} %")
        for m in args.methods:
            t0 = time.perf_counter()
            cm = find_cracks(p.image, gsd_m=gsd, cfg=CracksConfig(method=m,
                                                                 weights=args.weights))
            dt = time.perf_counter() - t0
            sc = pixel_scores(cm.mask, p.cracks, tol_px=2)
            row = {"f1": sc["f1"], "precision": sc["precision"], "recall": sc["recall"],
                   "ratio": cm.cracking.ratio_pct, "truth_ratio": truth.ratio_pct,
                   "false_distractors": false_area_pct(cm.mask, p.cracks, p.distractors),
                   "false_sound": false_area_pct(cm.mask, p.cracks, sound),
                   "mp_s": p.image.size / dt / 1e6}
            rows[m].append(row)
            print(f"  {m:5s} F1 {row['f1']:.3f} (P {row['precision']:.3f}, R "
                  f"{row['recall']:.3f}); ratio {row['ratio']:.1f} % vs {row['truth_ratio']:.1f}"
                  f" %; false on distractors {row['false_distractors']:.2f} %, on sound "
                  f"{row['false_sound']:.2f} %; {row['mp_s']:.2f} MP/s")
    print("\nmethod  mean F1  min F1  ratio error mean/max (pp)  false on distractors  "
          "on sound  MP/s")
    for m, rs in rows.items():
        err = np.array([abs(r["ratio"] - r["truth_ratio"]) for r in rs])
        print(f"{m:6s} {np.mean([r['f1'] for r in rs]):8.3f} "
              f"{np.min([r['f1'] for r in rs]):7.3f} {err.mean():10.1f} / {err.max():.1f} "
              f"{np.mean([r['false_distractors'] for r in rs]):20.2f} % "
              f"{np.mean([r['false_sound'] for r in rs]):8.2f} % "
              f"{np.mean([r['mp_s'] for r in rs]):6.2f}")


if __name__ == "__main__":
    main()
