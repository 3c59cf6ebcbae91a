"""How many settlements the deformation stage can find on a preset's noise-free surface.

    python bench/bench_deformation_truth.py rural-1km-uav two-lane-deep-ruts

No sensor, no gridding noise, the true lane edges: the preset's surface averaged over
each cell of the fine deviation grid (25 cm x 5 cm; five heights along each cell) goes
through the same reference, deviation and region stages as ``roadmetry run``
(``analysis.deviation_of``, ``analysis.regions_of``, default configuration),
and every settlement and pothole is scored as ``roadmetry.simulate.score`` scores a run
(IoU >= 0.5 against its own truly-deeper-than-10-mm area), here in the road frame. Run
twice: the whole surface, and the surface without its roughness. What the first misses
is lost to the road's own shape, not to any sensor; what the second misses, to the
method. One line of JSON per preset and surface, with the IoU of each settlement.

``--oracle plane|quadric`` scores, instead, references no measurement can have: each
settlement measured against the road's exact design surface (the preset's surface
without its roughness and without its depressions) plus a least-squares plane or
quadric of the roughness over a window around the settlement (``--window`` radii
either side), fitted to the cells outside the settlement's true outline
(``--fit surroundings``: the best a local fit can do knowing where the settlement is)
or to every cell, the roughness under the settlement too (``--fit all``: knowing what
it hides). The settlement is the connected part, 10 mm or more below that reference,
around its deepest cell. What the first misses, a threshold on any reference fitted
around the settlement misses: the roughness under it moves the outline.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np


def cell_heights(surface, ss, tt):
    """``surface`` averaged over the fine deviation grid's cells centred at (``ss``,
    ``tt``): five heights 5 cm apart along each 25 cm cell."""
    return np.mean([surface.height(ss + d, tt) for d in (-0.1, -0.05, 0.0, 0.05, 0.1)],
                   axis=0)


def regions_on_truth(scenario, config, *, roughness: bool = True):
    from roadmetry.pipeline.analysis import deviation_of, regions_of

    surf = scenario.surface
    if not roughness:
        surf = dataclasses.replace(surf, roughness_gd0=0.0)
    lo, hi = surf.lane_edges_m[0], surf.lane_edges_m[-1]
    s = np.arange(0.125, scenario.length_m, 0.25)
    t = np.round(np.arange(lo - 1.0 + 0.025, hi + 1.0, 0.05), 3)
    ss, tt = np.meshgrid(s, t, indexing="ij")
    z = cell_heights(surf, ss, tt)
    edges = np.tile(np.asarray(surf.lane_edges_m, dtype=float), (len(s), 1))
    dev = deviation_of(z, s, t, edges, config).deviation_m
    return regions_of(dev, s, t, config)


def oracle_iou(surface, dep, poly, threshold_m, *, window: float, quadric: bool,
               under: bool) -> float:
    """IoU with ``poly`` of settlement ``dep`` measured against the exact design surface
    plus a plane (``quadric``: a quadric) of the roughness over +-``window`` radii, fitted
    outside the settlement's outline (``under``: everywhere)."""
    import shapely
    from scipy import ndimage

    design = dataclasses.replace(surface, roughness_gd0=0.0, depressions=())
    ds, dt = 0.25, 0.05
    reach = window * dep.radius_m
    s = np.arange(dep.station_m - reach, dep.station_m + reach, ds)
    t = np.arange(dep.offset_m - reach, dep.offset_m + reach, dt)
    ss, tt = np.meshgrid(s, t, indexing="ij")
    z, zd = cell_heights(surface, ss, tt), cell_heights(design, ss, tt)
    rough = cell_heights(dataclasses.replace(surface, depressions=()), ss, tt) - zd
    u, v = (ss - dep.station_m).ravel(), (tt - dep.offset_m).ravel()
    A = np.column_stack([np.ones(u.size), u, v] + ([u * u, u * v, v * v] if quadric else []))
    use = np.ones(u.size, dtype=bool) if under else (dep.height(ss, tt) == 0).ravel()
    fit = A @ np.linalg.lstsq(A[use], rough.ravel()[use], rcond=None)[0]
    d = z - zd - fit.reshape(z.shape)
    labels, _ = ndimage.label(d <= -threshold_m)
    deepest = np.unravel_index(np.argmin(d), d.shape)
    if labels[deepest] == 0:
        return 0.0
    a, b = np.nonzero(labels == labels[deepest])
    found = shapely.union_all([shapely.box(s[i] - ds / 2, t[j] - dt / 2, s[i] + ds / 2,
                                           t[j] + dt / 2) for i, j in zip(a, b)])
    return found.intersection(poly).area / found.union(poly).area


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("presets", nargs="+")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--oracle", choices=["plane", "quadric"])
    ap.add_argument("--window", type=float, default=2.0)
    ap.add_argument("--fit", choices=["surroundings", "all"], default="surroundings")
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
        if a.oracle:
            rows = [(dep, oracle_iou(sc.surface, dep, poly, threshold, window=a.window,
                                     quadric=a.oracle == "quadric", under=a.fit == "all"))
                    for poly, dep in truth if dep.kind == "settlement"]
            print(json.dumps({
                "preset": name, "surface": f"oracle: design + {a.oracle} of the roughness "
                f"over +-{a.window} radii, fitted to {a.fit}", "settlements": len(rows),
                "found": int(sum(v >= 0.5 for _, v in rows)),
                "iou": {f"settlement s={dep.station_m:.1f} R={dep.radius_m:.2f} "
                        f"D={dep.depth_mm:.1f}": round(v, 2) for dep, v in rows}}), flush=True)
            continue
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
