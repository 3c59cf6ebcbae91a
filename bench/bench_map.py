"""``roadmetry map`` speed: mapping plus ground filtering against the sensor's own rate.

    python bench/bench_map.py [--scenario tests/data/scenarios/mapping-street.yaml]

The scenario's raw VLP-16 scans (four passes, 10 revolutions a second, about 21,000 points
each) are simulated once into bench/data/<name>/ (kept for reruns). Then the mapping runs
in this process, stage by stage: the odometry with the per-scan ray ground filter (the part
that must keep up with the sensor), the GNSS georeferencing and attitude refinement, the
pass alignment, the classification (cloth filter or what stands on the road) and the
writing; scans per second are reported for the odometry and for the whole job.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default=str(ROOT / "tests" / "data" / "scenarios"
                                              / "mapping-street.yaml"))
    ap.add_argument("--ground", default="ray", choices=("ray", "csf"))
    args = ap.parse_args()
    from roadmetry.config import load_config
    from roadmetry.mapjob import map_inputs, write_outputs
    from roadmetry.simulate.presets import from_yaml
    from roadmetry.simulate.run import write_survey

    sc = from_yaml(args.scenario)
    sim = HERE / "data" / sc.name
    if not (sim / "scans").exists():
        sim.mkdir(parents=True, exist_ok=True)
        t = time.perf_counter()
        write_survey(sc, sim, seed=0, raw_scans=True)
        print(f"simulated {sc.name} in {time.perf_counter() - t:.0f} s")
    cfg = load_config(overrides={"ground.method": args.ground})
    gnss = sorted((sim / "trajectories").glob("pass*_gnss.txt"))
    t0 = time.perf_counter()
    result, masks, track = map_inputs([sim / "scans"], cfg, gnss=gnss)
    t1 = time.perf_counter()
    out = HERE / "out" / f"map_{sc.name}"
    write_outputs(result, masks, track, out, cfg, overwrite=True)
    t2 = time.perf_counter()
    scans = sum(len(pm) for pm in result.passes)
    odo = sum(pm.seconds for pm in result.passes)
    points = sum(len(s) for pm in result.passes for s in pm.scans)
    print(f"{scans} scans ({points / scans:,.0f} points each), {sc.name}, ground {args.ground}")
    print(f"odometry + ray ground filter: {odo:.1f} s = {scans / odo:.1f} scans/s "
          "(a VLP-16 records 10)")
    print(f"mapping through classification: {t1 - t0:.1f} s = {scans / (t1 - t0):.1f} scans/s")
    print(f"with the writing (LAZ, TUM, quality): {t2 - t0:.1f} s = {scans / (t2 - t0):.1f} "
          "scans/s")


if __name__ == "__main__":
    main()
