"""Grid DBSCAN against scikit-learn's on the same 3 M points, in the same run.

    python bench/bench_dbscan.py --points 3000000

Fifty Gaussian blobs and as many uniform points in a 100 m cube, eps 0.3, 5 samples:
the labels must be equal; the times are the best of two runs (the first compiles).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--points", type=int, default=3_000_000)
    a = ap.parse_args(argv)
    from sklearn.cluster import DBSCAN

    from roadmetry.surface.dbscan import dbscan

    rng = np.random.default_rng(0)
    n = a.points
    centres = rng.uniform(0, 100, (50, 3))
    p = np.concatenate([c + rng.normal(0, 1.0, (n // 100, 3)) for c in centres]
                       + [rng.uniform(0, 100, (n - 50 * (n // 100), 3))])
    times = []
    for _ in range(2):
        t0 = time.perf_counter()
        ours = dbscan(p, 0.3, 5)
        times.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    ref = DBSCAN(eps=0.3, min_samples=5).fit(p).labels_
    t_ref = time.perf_counter() - t0
    print(json.dumps({"points": n, "clusters": int(ours.max() + 1),
                      "same_labels": bool(np.array_equal(ours, ref)),
                      "seconds_roadmetry": round(min(times), 2),
                      "seconds_sklearn": round(t_ref, 2),
                      "speedup": round(t_ref / min(times), 1)}))


if __name__ == "__main__":
    main()
