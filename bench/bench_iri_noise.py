"""How far the IRI per 100 m can come to the truth through a cloud's noise.

    python bench/bench_iri_noise.py six-lane-uav-settlement rural-1km-uav demo

Reads the runs `bench/bench_accuracy.py` leaves in bench/data/accuracy/<preset>/run. For
each measured wheel-path profile (longitudinal_profiles.csv: the samples every 25 cm,
at the offsets the run's lanes give) the truth is the preset's surface at the same
stations and offsets, so the noise of the profile is known exactly: the measured
profile less the truth. Per full 100 m segment: the IRI of the measured profile (M), of
the truth (T) and of the noise alone (E); the run's own noise-corrected IRI
(sections.csv); and the correction done with that exact noise, sqrt(M^2 - E^2). The
scatter the last leaves is the quadrature's own: over 100 m the noise and the road are
not quite uncorrelated (its bias is not: E holds, besides the sensor's noise, what the
band and the cells smooth away from the line the truth is taken on, which the run's
estimate, from the band's two halves, leaves out). One line of JSON per preset: the
errors against T (mean, standard deviation, largest, segments over 10 %).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def segment_errors(name: str, seed: int = 0) -> dict:
    from roadmetry.measures.iri import iri
    from roadmetry.simulate.presets import preset

    run = HERE / "data" / "accuracy" / name / "run"
    surf = preset(name, seed).surface
    prof = np.genfromtxt(run / "longitudinal_profiles.csv", delimiter=",", names=True)
    with open(run / "sections.csv", newline="") as f:
        # full 100 m sections only (a road's last, shorter one left out)
        sections = {(r["lane"], float(r["s_start_m"])): r for r in csv.DictReader(f)
                    if float(r["section_m"]) == 100.0
                    and float(r["s_end_m"]) - float(r["s_start_m"]) > 100.0 - 1e-6}
    dx = float(prof["s_m"][1] - prof["s_m"][0])
    rows = []
    for lane in np.unique(prof["lane"]):
        on = prof["lane"] == lane
        s = prof["s_m"][on]
        for side in ("right", "left"):
            t, z = prof[f"{side}_t_m"][on], prof[f"{side}_z_m"][on]
            truth = surf.height(s, t)
            noise = z - truth
            noise = noise - np.nanmean(noise)
            m, tr, e = (iri(p, dx, segment_m=100.0, origin_m=0.0).iri_m_per_km
                        for p in (z, truth, noise))
            for k in range(len(tr)):
                sec = sections.get((str(int(lane)), 100.0 * k))
                if sec is None or not np.isfinite(tr[k]):
                    continue
                rows.append((m[k], tr[k], e[k], float(sec[f"iri_{side}_m_per_km"])))
    M, T, E, ours = np.array(rows).T

    def errors(est):
        err = 100.0 * (est / T - 1.0)
        return {"mean_pct": round(float(np.mean(err)), 2), "sd_pct": round(float(np.std(err)), 2),
                "largest_pct": round(float(np.max(np.abs(err))), 1),
                "over_10_pct": int(np.sum(np.abs(err) > 10.0))}

    return {"preset": name, "segments": len(T),
            "noise_iri_of_road": round(float(np.mean(E / T)), 3),
            "uncorrected": errors(M), "run": errors(ours),
            "exact_noise_quadrature": errors(np.sqrt(np.maximum(M ** 2 - E ** 2, 0.0)))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("presets", nargs="+")
    a = ap.parse_args(argv)
    for name in a.presets:
        print(json.dumps(segment_errors(name)), flush=True)


if __name__ == "__main__":
    main()
