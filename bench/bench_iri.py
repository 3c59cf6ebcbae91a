"""IRI throughput on a long profile, against a plain per-sample Python loop of the same
algorithm in the same run.

    python bench/bench_iri.py --samples 50e6

The profile is a random walk (3 mm steps) at 0.25 m spacing; the loop runs on the first
200,000 samples and must give the same IRI there.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from roadmetry.measures.iri import INIT_LENGTH_M, base_samples, iri, quarter_car_matrices


def loop_iri(h, dx):
    """The reference program's algorithm, one sample at a time in Python."""
    st, pr = quarter_car_matrices(dx)
    k = base_samples(dx)
    i11 = int(round(INIT_LENGTH_M / dx))
    slope0 = (h[i11] - h[0]) / (i11 * dx)
    x = [slope0, 0.0, slope0, 0.0]
    total = 0.0
    for i in range(len(h) - k):
        s = (h[i + k] - h[i]) / (k * dx)
        x = [st[r][0] * x[0] + st[r][1] * x[1] + st[r][2] * x[2] + st[r][3] * x[3] + pr[r] * s
             for r in range(4)]
        total += abs(x[0] - x[2])
    return 1000.0 * total / (len(h) - k)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--samples", type=float, default=50e6)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    n = int(a.samples)
    dx = 0.25
    h = np.cumsum(np.random.default_rng(0).normal(0, 0.003, n))
    iri(h[:10_000], dx)  # compile outside the timing
    times = []
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        seg = iri(h, dx, segment_m=100.0)
        times.append(time.perf_counter() - t0)
    best = min(times)
    m = 200_000
    t0 = time.perf_counter()
    ref = loop_iri(h[:m], dx)
    loop_s = time.perf_counter() - t0
    ours = iri(h[:m], dx, segment_m=1e9).iri_m_per_km[0]
    assert abs(ours - ref) <= 1e-9 * ref, (ours, ref)
    print(json.dumps({"samples": n, "segments": len(seg.start_m),
                      "seconds": [round(t, 3) for t in times],
                      "msamples_per_s": round(n / best / 1e6, 1),
                      "loop_msamples_per_s": round(m / loop_s / 1e6, 3),
                      "ratio": round((n / best) / (m / loop_s), 0),
                      "same_iri_as_loop": True}))


if __name__ == "__main__":
    main()
