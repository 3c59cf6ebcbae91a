"""Speed and accuracy of ``roadmetry photo`` on rendered drone surveys.

    python bench/bench_photo.py speed [--backend torch --device cuda]   # one 1.1 MP map
    python bench/bench_photo.py accuracy photo-street [--sfm] [--set photo.guide=1]
    python bench/bench_photo.py end-to-end drone-study-178 [--set photo.depth_scale=2] \
        [--poses CSV]
    python bench/bench_photo.py detector [--epochs 60]

speed: renders five 1280 x 860 images of the drone-study-178 preset (one reference and
its four best neighbours) and times one plane-sweep depth map at 64 planes' step, guided
(the default: the band swept at half size first, then +-1.5 cm at full size) twice (the
first call compiles), then exhaustive (all 64 planes at full size). accuracy: simulates
the preset once into bench/data/photo/<preset> (kept), runs ``roadmetry photo`` with the
true poses (and with SfM poses georeferenced by the ground control with --sfm), and
scores the cloud against the noise-free surface: height error on 1.5 cm road cells away
from vehicles, completeness of 5 cm road cells within the flown stations, points
standing on vehicles. end-to-end: as a user would run it, ``roadmetry photo`` on the
images alone with the GCP file (no observations beside it: the targets are found in the
images; the focal length from the EXIF), timed by stage and scored the same way
(``--poses``: an earlier run's cameras.csv instead of SfM, to time the dense stages
alone; ``--set``: a configuration value, into a folder named by it). detector: renders
two drone-study-178 surveys (seeds 0 and 1) at 320 x 215 px (20 mm GSD) to train on and
photo-street (seed 1) at 480 x 320 px to validate on, runs ``roadmetry train-detector``
(YOLOv8n from scratch, 256 px), and scores the model's masks against the truth masks of
the tests' survey (photo-street seed 0 over 12-17 m at full size): vehicle pixels
masked, other pixels masked, vehicles found. One line of JSON per result.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def speed(backend="numba", device="cpu"):
    from roadmetry.photo import mvs
    from roadmetry.simulate.imagery import gcp_targets, moving_world, plan_cameras, render
    from roadmetry.simulate.presets import preset

    sc = preset("drone-study-178")
    cams, strips, times = plan_cameras(sc, sc.flight)
    ref = int(np.flatnonzero(strips == 0)[40])
    nb = mvs.neighbours(cams, ref, count=4)
    rng = np.random.default_rng(0)
    colours = np.random.default_rng(3).integers(20, 235, (len(sc.obstacles), 3))
    imgs = {}
    t0 = time.perf_counter()
    for k in [ref] + nb:
        world = moving_world(sc, sc.obstacles, times[k], sc.flight.traffic_m_s)
        imgs[k] = render(sc, cams[k], sc.flight, world, colours, gcp_targets(sc, sc.flight),
                         rng)[0]
    t_render = (time.perf_counter() - t0) / (1 + len(nb))
    base = None
    for label, guide in (("first (compiles)", 2), ("second", 2), ("exhaustive", 1)):
        t0 = time.perf_counter()
        dm = mvs.sweep(cams[ref], imgs[ref], [cams[k] for k in nb], [imgs[k] for k in nb],
                       base=base, z_guess=cams[ref].C[2] - sc.flight.height_m, guide=guide,
                       backend=backend, device=device)
        dt = time.perf_counter() - t0
        base = dm.base
        print(json.dumps({"what": "depth map", "backend": backend, "device": device,
                          "call": label, "pixels": int(dm.z.size), "planes": 64,
                          "guide": guide, "full_size_planes": len(dm.deltas_m),
                          "matched_pct": round(100 * float(np.isfinite(dm.z).mean()), 2),
                          "neighbours": len(nb), "seconds": round(dt, 2),
                          "render_seconds_per_image": round(t_render, 2),
                          "machine": platform.machine(), "cpus": _cpus()}), flush=True)


def _cpus():
    import os

    return len(os.sched_getaffinity(0))


def accuracy(name, sfm: bool, sets=()):
    sc, sim = _simulated(name)
    base = sim.parent
    runs = [("true poses", ["--poses", str(sim / "cameras_true.csv")])]
    if sfm:  # the camera's calibrated focal length held, as docs/photo.md asks for nadir strips
        import csv

        with open(sim / "cameras_true.csv", encoding="utf-8") as fh:
            fx = float(next(csv.DictReader(fh))["fx"])
        runs.append(("SfM + GCP", ["--focal-px", f"{fx:.3f}"]))
    for label, extra in runs:
        out = base / (("photo_true" if label == "true poses" else "photo_sfm") + _tag(sets))
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "roadmetry.cli", "photo", str(sim / "images"),
                        "--gcp", str(sim / "gcps.csv"), "-o", str(out), "--overwrite",
                        *extra, *_sets(sets)], check=True, stdout=subprocess.DEVNULL)
        seconds = time.perf_counter() - t0
        from roadmetry.simulate.score import photo_cloud

        result = {"what": "accuracy", "preset": name, "poses": label, "set": list(sets),
                  "seconds": round(seconds, 1)}
        result |= photo_cloud(sc, out / "cloud.laz")
        summary = json.loads((out / "photo_summary.json").read_text())
        result["seconds_by_stage"] = summary["seconds"]
        print(json.dumps(result), flush=True)
    if sfm:  # the drone study's Tables 3-4: one reconstruction against the other
        from roadmetry.network.cloudcompare import compare_clouds

        for register in (True, False):
            t = _tag(sets)
            c = compare_clouds(base / f"photo_sfm{t}" / "cloud.laz",
                               base / f"photo_true{t}" / "cloud.laz",
                               base / (("c2c_icp" if register else "c2c") + t),
                               register=register, overwrite=True)
            print(json.dumps({"what": "compare-clouds", "preset": name, "a": "SfM + GCP",
                              "b": "true poses", "icp": c.get("icp", {}).get("shift_m"),
                              "icp_rotation_deg": c.get("icp", {}).get("rotation_deg"),
                              "c2c_mean_mm": 1000 * c["c2c"]["mean_m"],
                              "c2c_std_mm": 1000 * c["c2c"]["std_m"],
                              "c2plane_mean_mm": 1000 * c["c2plane"]["mean_m"],
                              "c2plane_std_mm": 1000 * c["c2plane"]["std_m"],
                              "points_a_outside_b": c["points_a_outside_b"],
                              "density_a_per_cm2": c["density_a"]["points_per_cm2"],
                              "density_b_per_cm2": c["density_b"]["points_per_cm2"]}),
                  flush=True)


def _simulated(name):
    from roadmetry.simulate.presets import preset
    from roadmetry.simulate.run import write_survey

    sc = preset(name)
    sim = HERE / "data" / "photo" / name / "sim"
    if not (sim / "truth" / "truth.json").exists():
        sim.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        write_survey(sc, sim, seed=0)
        print(json.dumps({"what": "simulate", "preset": name,
                          "seconds": round(time.perf_counter() - t0, 1)}), flush=True)
    return sc, sim


def _tag(sets):
    """An output folder's suffix for --set options (``photo.guide=1`` -> ``_guide1``)."""
    return "".join("_" + kv.split(".")[-1].replace("=", "").replace("_", "") for kv in sets)


def _sets(sets):
    return [a for kv in sets for a in ("--set", kv)]


def end_to_end(name, sets=(), poses=None):
    import shutil

    from roadmetry.simulate.score import photo_cloud

    sc, sim = _simulated(name)
    base = sim.parent
    control = base / "control"  # the GCP file alone: the targets are found in the images
    control.mkdir(exist_ok=True)
    shutil.copy(sim / "gcps.csv", control / "gcps.csv")
    out = base / (("photo_end_to_end" if poses is None else "photo_from_poses") + _tag(sets))
    extra = _sets(sets) + ([] if poses is None else ["--poses", str(poses)])
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "roadmetry.cli", "photo", str(sim / "images"),
                    "--gcp", str(control / "gcps.csv"), "--crs", sc.crs, "-o", str(out),
                    "--overwrite", *extra], check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    seconds = time.perf_counter() - t0
    summary = json.loads((out / "photo_summary.json").read_text())
    result = {"what": "end to end", "preset": name, "images": summary["images"],
              "set": list(sets), "poses_file": None if poses is None else str(poses),
              "seconds": round(seconds, 1), "seconds_by_stage": summary["seconds"],
              "sfm_seconds": (summary["sfm"] or {}).get("seconds"),
              "poses": summary["poses"], "targets": (summary["sfm"] or {}).get("targets"),
              "points": summary["points"], "points_per_cm2": summary["points_per_cm2"],
              "machine": platform.machine(), "cpus": _cpus()}
    result |= photo_cloud(sc, out / "cloud.laz")
    print(json.dumps(result), flush=True)


def _small(preset, seed, width, folder):
    """``preset`` rendered with ``width`` px wide images over the same footprint."""
    from dataclasses import replace

    from roadmetry.simulate.presets import preset as make
    from roadmetry.simulate.run import write_survey

    sc = make(preset, seed=seed)
    w, h = sc.flight.image_px
    sc.flight = replace(sc.flight, image_px=(width, round(width * h / w)),
                        gsd_mm=sc.flight.gsd_mm * w / width)
    if not (folder / "truth" / "truth.json").exists():
        folder.mkdir(parents=True, exist_ok=True)
        write_survey(sc, folder, seed=seed)
    return sc


def detector(epochs: int):
    from roadmetry.config import RoadmetryConfig
    from roadmetry.photo.detect import yolo_masks
    from roadmetry.photo.train import survey_mask_scores
    from roadmetry.simulate.presets import photo_street_short
    from roadmetry.simulate.run import write_survey

    base = HERE / "data" / "photo" / "detector"
    t0 = time.perf_counter()
    train = [base / "train-178-0", base / "train-178-1"]
    for seed, folder in enumerate(train):
        _small("drone-study-178", seed, 320, folder)
    val = base / "val-street-1"
    _small("photo-street", 1, 480, val)
    test = base / "test-street-0"  # the survey of tests/photo/test_photo.py
    if not (test / "truth" / "truth.json").exists():
        sc = photo_street_short(0)
        test.mkdir(parents=True, exist_ok=True)
        write_survey(sc, test, seed=0)
    render = time.perf_counter() - t0
    out = HERE / "out" / "detector"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "roadmetry.cli", "train-detector", *map(str, train),
                    "--val", str(val), "-o", str(out), "--epochs", str(epochs), "--imgsz",
                    "256", "--seed", "0", "--overwrite"], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    seconds = time.perf_counter() - t0
    info = json.loads((out / "training.json").read_text())
    masker = yolo_masks(out / "detector.pt", RoadmetryConfig().photo)
    result = {"what": "detector", "epochs": epochs, "render_seconds": round(render, 1),
              "train_seconds": round(seconds, 1), "dataset": info["dataset"],
              "validation": info["validation"], "val_masking": info.get("masking"),
              "test_masking": survey_mask_scores(masker, [test]),
              "machine": platform.machine(), "cpus": _cpus()}
    print(json.dumps(result), flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("what", choices=["speed", "accuracy", "end-to-end", "detector"])
    ap.add_argument("preset", nargs="?", default="photo-street")
    ap.add_argument("--sfm", action="store_true")
    ap.add_argument("--backend", choices=["numba", "torch"], default="numba")
    ap.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    ap.add_argument("--epochs", type=int, default=60)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="accuracy, end-to-end: a configuration value for roadmetry photo "
                    "(photo.guide=1, photo.depth_scale=2)")
    ap.add_argument("--poses", type=Path, help="end-to-end: poses from this cameras.csv "
                    "(e.g. an earlier run's SfM) instead of SfM")
    a = ap.parse_args(argv)
    if a.what == "speed":
        speed(a.backend, a.device)
    elif a.what == "end-to-end":
        end_to_end(a.preset, a.set, a.poses)
    elif a.what == "detector":
        detector(a.epochs)
    else:
        accuracy(a.preset, a.sfm, a.set)


if __name__ == "__main__":
    main()
