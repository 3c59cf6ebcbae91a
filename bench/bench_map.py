"""``roadmetry map`` speed: mapping plus ground filtering against the sensor's own rate.

    python bench/bench_map.py [--scenario tests/data/scenarios/mapping-street.yaml]

The scenario's raw VLP-16 scans (four passes, 10 revolutions a second, about 21,000 points
each) are simulated once into bench/data/<name>/ (kept for reruns). Then the mapping runs
in this process, stage by stage: the odometry with the per-scan ray ground filter (the part
that must keep up with the sensor), the GNSS georeferencing and attitude refinement, the
pass alignment, the classification (cloth filter or what stands on the road) and the
writing; scans per second are reported for the odometry and for the whole job.

Then the accuracy against the simulator's truth: each pass's trajectory (largest error
over the distance travelled), the ground map's heights on the carriageway (RMS of the
0.5 m cell means and of the points), the ground filter by what each beam hit (road kept;
vehicles, pedestrians, walls removed), and rut depth per 10 m after `roadmetry run` on the
map (mean absolute error, ``roadmetry.simulate.score``).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default=str(ROOT / "tests" / "data" / "scenarios"
                                              / "mapping-street.yaml"))
    ap.add_argument("--ground", default="ray", choices=("ray", "csf"))
    ap.add_argument("--no-imu", action="store_true", help="map without the IMU records")
    args = ap.parse_args()
    from roadmetry.config import load_config
    from roadmetry.scans.job import map_inputs, write_outputs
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
    imu = sorted((sim / "trajectories").glob("pass*_imu.txt")) if not args.no_imu else []
    if not args.no_imu and len(imu) != len(gnss):
        raise SystemExit(f"{sim}: no IMU records beside the GNSS tracks; simulate again "
                         "(delete the folder) or give --no-imu")
    t0 = time.perf_counter()
    result, masks, track = map_inputs([sim / "scans"], cfg, gnss=gnss, imu=imu)
    t1 = time.perf_counter()
    out = HERE / "out" / f"map_{sc.name}"
    write_outputs(result, masks, track, out, cfg, overwrite=True)
    t2 = time.perf_counter()
    scans = sum(len(pm) for pm in result.passes)
    odo = sum(pm.seconds for pm in result.passes)
    points = sum(len(s) for pm in result.passes for s in pm.scans)
    print(f"{scans} scans ({points / scans:,.0f} points each), {sc.name}, ground {args.ground}"
          f", {'no IMU' if args.no_imu else 'IMU'}")
    print(f"odometry + ray ground filter: {odo:.1f} s = {scans / odo:.1f} scans/s "
          "(a VLP-16 records 10)")
    print(f"mapping through classification: {t1 - t0:.1f} s = {scans / (t1 - t0):.1f} scans/s")
    print(f"with the writing (LAZ, TUM, quality): {t2 - t0:.1f} s = {scans / (t2 - t0):.1f} "
          "scans/s")
    accuracy(sc, sim, out, result, masks)
    without_gnss(sim, cfg)


def without_gnss(sim: Path, cfg) -> None:
    """The odometry alone (no GNSS), then levelled by the IMU: each pass rigidly fitted to
    its true trajectory; the largest position error, its height part, and the largest tilt
    of a pose (the simulated sensor is level: every tilt is the odometry's error)."""
    from roadmetry.scans import open_scans
    from roadmetry.scans.inertial import Orientation, level_by_gravity, read_imu
    from roadmetry.scans.mapping import odometry, umeyama

    for folder in sorted((sim / "scans").iterdir()):
        imu = sim / "trajectories" / f"{folder.name}_imu.txt"
        o = Orientation(read_imu(imu)) if imu.exists() else None
        pm = odometry(open_scans(folder), cfg.mapping, source=str(folder), orientation=o)
        true = np.loadtxt(sim / "trajectories" / f"{folder.name}_true.txt")
        for label in ("odometry (the IMU's rates its prediction)", "levelled by the IMU"):
            if label.startswith("levelled"):
                if o is None:
                    break
                level_by_gravity(pm, o, window_s=cfg.mapping.gravity_window_s)
            inside = pm.stamp_s <= true[-1, 0]
            ti = np.column_stack([np.interp(pm.stamp_s[inside], true[:, 0], true[:, j])
                                  for j in (1, 2, 3)])
            _, rot, shift = umeyama(pm.positions[inside], ti, scale=False)
            e = pm.positions[inside] @ rot.T + shift - ti
            err = np.linalg.norm(e, axis=1)
            tilt = np.degrees(np.arcsin(np.hypot(pm.poses[:, 2, 0], pm.poses[:, 2, 1])))
            dist = np.linalg.norm(np.diff(ti, axis=0), axis=1).sum()
            print(f"{folder.name} without GNSS, {label}: error at most {err.max():.2f} m = "
                  f"{100 * err.max() / dist:.1f} % of {dist:.1f} m (height "
                  f"{np.abs(e[:, 2]).max():.3f} m), tilt at most {tilt.max():.2f} deg; "
                  f"odometry length {pm.length_m:.1f} m")


def accuracy(sc, sim: Path, out: Path, result, masks) -> None:
    from roadmetry.simulate.score import ground_heights, score, trajectory_error

    for pm in result.passes:
        err, dist = trajectory_error(sim, out / "passes" / f"pass{pm.pass_id}.tum", pm.pass_id)
        print(f"pass {pm.pass_id}: trajectory error at most {err:.3f} m = "
              f"{100 * err / dist:.2f} % of {dist:.1f} m")
    dz, cells = ground_heights(sc, sim, out / "ground.laz")
    print(f"ground map on the carriageway: {100 * np.sqrt(np.mean(cells ** 2)):.2f} cm RMS over "
          f"{len(cells)} cells of 0.5 m, points {100 * np.sqrt(np.mean(dz ** 2)):.2f} cm RMS, "
          f"median {100 * np.median(dz):+.2f} cm")
    labels = np.concatenate([s_.label for pm in result.passes for s_ in pm.scans])
    ground = np.concatenate([m for mk in masks for m in mk])
    kept = {c: 100 * ground[labels == c].mean() for c in (11, 64, 65, 6)}
    print(f"ground filter: road {kept[11]:.2f} % kept; removed: vehicles "
          f"{100 - kept[64]:.2f} %, pedestrians {100 - kept[65]:.2f} %, walls "
          f"{100 - kept[6]:.2f} %")
    run = out.parent / f"run_{out.name}"
    subprocess.run([sys.executable, "-m", "roadmetry.cli", "run", str(out / "ground.laz"),
                    "--path", str(out / "trajectory.tum"), "-o", str(run), "--overwrite",
                    "--set", "report.html=false"], check=True, stdout=subprocess.DEVNULL)
    r = score(sc, sim, run)
    print(f"rut depth per 10 m after roadmetry run: {r['rut_mae_mm']:.2f} mm MAE "
          f"({r['rut_sections']} lane sections, bias {r['rut_bias_mm']:+.2f} mm)")


if __name__ == "__main__":
    main()
