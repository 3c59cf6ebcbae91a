"""How many settlements the deformation stage can find on a preset's noise-free surface.

    python bench/bench_deformation_truth.py rural-1km-uav two-lane-deep-ruts

No sensor, no gridding noise, the true lane edges: the preset's surface averaged over
each cell of the fine deviation grid (25 cm x 5 cm; five heights along each cell) goes
through the same reference, deviation and region stages as ``roadmetry run``
(``analysis._deviation``, ``analysis.regions_of``, default configuration),
and every settlement and pothole is scored as ``roadmetry.simulate.score`` scores a run
(IoU >= 0.5 against its own truly-deeper-than-10-mm area), here in the road frame. Run
twice: the whole surface, and the surface without its roughness. What the first misses
is lost to the road's own shape, not to any sensor; what the second misses, to the
method. One line of JSON per preset and surface, with the IoU of each settlement.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np


def regions_on_truth(scenario, config, *, roughness: bool = True):
    from roadmetry.analysis import _deviation, regions_of

    surf = scenario.surface
    if not roughness:
        surf = dataclasses.replace(surf, roughness_gd0=0.0)
    lo, hi = surf.lane_edges_m[0], surf.lane_edges_m[-1]
    s = np.arange(0.125, scenario.length_m, 0.25)
    t = np.round(np.arange(lo - 1.0 + 0.025, hi + 1.0, 0.05), 3)
    ss, tt = np.meshgrid(s, t, indexing="ij")
    z = np.mean([surf.height(ss + d, tt) for d in (-0.1, -0.05, 0.0, 0.05, 0.1)], axis=0)
    edges = np.tile(np.asarray(surf.lane_edges_m, dtype=float), (len(s), 1))
    _, dev, _, _ = _deviation(z, s, t, edges, config, config.sections.object_height_m)
    return regions_of(dev, s, t, config)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("presets", nargs="+")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    from roadmetry.config import load_config
    from roadmetry.simulate.presets import preset
    from roadmetry.simulate.score import best_iou, true_deformations

    config = load_config(None, {})
    for name in a.presets:
        sc = preset(name, a.seed)
        threshold = config.deformation.threshold_mm / 1000.0
        truth = [(poly, dep) for dep, poly, counts in true_deformations(sc.surface, threshold)
                 if counts]
        for rough in (True, False):
            found = [r.polygon for r in regions_on_truth(sc, config, roughness=rough)]
            iou = [best_iou(found, poly) for poly, _ in truth]
            print(json.dumps({
                "preset": name, "surface": "whole" if rough else "without roughness",
                "settlements": len(truth), "found": int(sum(v >= 0.5 for v in iou)),
                "iou": {f"{dep.kind} s={dep.station_m:.1f} R={dep.radius_m:.2f} "
                        f"D={dep.depth_mm:.1f}": round(v, 2)
                        for (_, dep), v in zip(truth, iou)}}), flush=True)


if __name__ == "__main__":
    main()
