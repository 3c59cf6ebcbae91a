"""Accuracy of ``roadmetry run`` against the simulator's truth, per preset.

    python bench/bench_accuracy.py demo rural-1km-uav six-lane-uav-settlement \
        two-lane-shallow-ruts

Each preset is simulated once into bench/data/accuracy/<preset>/sim (kept for reruns;
its IRI truth, which needs no points, is written again each time),
run with the default configuration, and scored by roadmetry.simulate.score. For the
car-roof LiDAR presets the first pass alone is run and scored as well. One line of JSON
per run. ``--set KEY=VALUE`` (repeatable) runs again with that setting, in the same
invocation, after the default run (e.g. ``--set reference.across=plane``; several settings
of one run separated by spaces: ``--set "A=1 B=2"``); a preset may be a
scenario YAML (bench/scenarios/). Where the run estimated the lasers' biases
(ring_calibration.csv), how far they lie from the simulator's calibration errors too.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def run(cloud, path, out, half_width, setting=None):
    t0 = time.perf_counter()
    extra = [a for kv in (setting or "").split() for a in ("--set", kv)]
    subprocess.run([sys.executable, "-m", "roadmetry.cli", "run", str(cloud), "--path", str(path),
                    "-o", str(out), "--overwrite", "--half-width", f"{half_width:g}", *extra],
                   check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def ring_agreement(sc, out):
    """How far the run's laser biases (ring_calibration.csv) lie from what the simulator's
    calibration errors make of each laser on level ground (the true beam meets the road,
    the measured range is placed along the nominal one), both made to average zero over
    the points: RMS weighted by points and largest difference, mm; {} without the file."""
    import numpy as np

    from roadmetry.simulate.lidar import calibration

    f = out / "ring_calibration.csv"
    if not f.exists():
        return {}
    rows = np.genfromtxt(f, delimiter=",", names=True, ndmin=1)
    ring, bias, n = rows["ring"].astype(int), rows["bias_mm"], rows["points"]
    m = sc.lidar
    d_elev, d_range = calibration(m)
    elev = np.deg2rad(np.asarray(m.elevations_deg))[ring]
    expected = 1000 * (m.height_m + (m.height_m / np.sin(-(elev + d_elev[ring]))
                                     + d_range[ring]) * np.sin(elev))
    expected -= np.average(expected, weights=n)
    diff = bias - expected
    return {"ring_lasers": len(ring), "ring_bias_range_mm": [round(float(expected.min()), 1),
                                                             round(float(expected.max()), 1)],
            "ring_bias_rms_error_mm": round(float(np.sqrt(np.average(diff ** 2, weights=n))), 2),
            "ring_bias_max_error_mm": round(float(np.abs(diff).max()), 2)}


def one_pass(cloud, out, pass_id=1):
    import laspy

    las = laspy.read(cloud)
    keep = las.point_source_id == pass_id
    sub = laspy.LasData(las.header)
    sub.points = las.points[keep]
    sub.write(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("presets", nargs="+")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", dest="settings", action="append", default=[],
                    help="also run with this setting (KEY=VALUE)")
    ap.add_argument("--settings-only", action="store_true",
                    help="only the --set runs, not the default one")
    ap.add_argument("--all-passes-only", action="store_true",
                    help="car-roof presets: not the first pass alone")
    a = ap.parse_args(argv)
    from roadmetry.simulate.presets import preset
    from roadmetry.simulate.run import write_iri_truth, write_survey
    from roadmetry.simulate.score import score

    for name in a.presets:
        base = HERE / "data" / "accuracy" / Path(name).stem
        sim = base / "sim"
        sc = preset(name, a.seed)
        t_sim = None
        if not (sim / "truth" / "truth.json").exists():
            sim.mkdir(parents=True, exist_ok=True)
            t0 = time.perf_counter()
            write_survey(sc, sim, seed=a.seed)
            t_sim = time.perf_counter() - t0
        # the IRI truth depends on the surface alone: written again for a kept simulation,
        # so it is always the current definition's (simulate.truth.TRUTH_IRI_DX_M)
        write_iri_truth(sc, sim / "truth" / "iri.csv")
        summary = json.loads((sim / "truth" / "truth.json").read_text())
        runs = [("all passes", sim / "cloud.laz")]
        if summary["sensor"] == "vlp16" and not a.all_passes_only:
            single = base / "pass1.laz"
            if not single.exists():
                one_pass(sim / "cloud.laz", single)
            runs.append(("pass 1", single))
        settings = a.settings if a.settings_only else [None, *a.settings]
        for (label, cloud), setting in [(r, st) for st in settings for r in runs]:
            out = base / ("run" if label == "all passes" else "run_pass1")
            if setting:
                out = out.with_name(out.name + "_" + setting.replace("=", "_").replace(" ", "_"))
            # the frame reaches 2 m past the outer markings (10 m, the default, is too
            # narrow for six lanes)
            half = max(10.0, max(abs(m) for m in summary["markings_m"]) + 2.0)
            seconds = run(cloud, sim / "centreline.csv", out, half, setting)
            result = {"preset": name, "sensor": summary["sensor"], "points":
                      summary["points"], "run": label, "setting": setting,
                      "seconds_run": round(seconds, 1),
                      "seconds_simulate": round(t_sim, 1) if t_sim else None}
            result |= {k: (round(v, 3) if isinstance(v, float) else v)
                       for k, v in score(sc, sim, out).items()}
            result |= ring_agreement(sc, out)
            print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
