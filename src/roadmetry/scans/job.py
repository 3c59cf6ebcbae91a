# SPDX-License-Identifier: BSD-3-Clause
"""The ``roadmetry map`` job: scans in, a ground-only map and the trajectory out, ready for
``roadmetry run``.

Writes into the output folder: ``ground.laz`` (the road map: intensity, GPS time, the pass
as point source id, classification 2, extra dimensions ``ring`` and ``range_m``),
``nonground.laz`` (the rest, classification 1), ``trajectory.tum`` (every pass, in time
order: the path ``roadmetry run`` takes), ``passes/pass<k>.tum``, ``quality.csv`` (per pass:
scans, points, ground points, length, duration, odometry rate, drift estimate, offset to the
first pass), ``map_summary.json`` and ``config.yaml``.
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import laspy
import numpy as np
from scipy.spatial.transform import Rotation

from roadmetry.config import RoadmetryConfig, dump_config
from roadmetry.errors import InputError
from roadmetry.export import atomic_dir, check_output
from roadmetry.io.crs import parse_crs
from roadmetry.road.frame import frame_for
from roadmetry.road.path import RoadPath, clean_path
from roadmetry.scans import Track, open_scans
from roadmetry.scans.inertial import merge_imus, read_imu
from roadmetry.scans.mapping import classify, map_scans, merge_tracks, read_track, world_points


def _tum_rows(pm, origin) -> np.ndarray:
    q = Rotation.from_matrix(pm.poses[:, :3, :3]).as_quat()
    return np.column_stack([pm.stamp_s, pm.positions + origin, q])


def _writer(path, crs, origin):
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.asarray(origin, dtype=float)
    header.add_extra_dims([laspy.ExtraBytesParams("ring", np.uint16, description="laser"),
                           laspy.ExtraBytesParams("range_m", np.float32,
                                                  description="range from the sensor (m)")])
    if crs is not None:
        header.add_crs(crs)
    return laspy.open(str(path), mode="w", header=header, do_compress=True), header


def _scale_intensity(values: np.ndarray) -> np.ndarray:
    v = np.nan_to_num(np.asarray(values, dtype=np.float64))
    if v.size and v.max() <= 1.0:
        v = v * 65535.0  # normalised intensities
    return np.clip(np.round(v), 0, 65535).astype(np.uint16)


def write_map(result, masks, out: Path) -> dict:
    """Write the two clouds, the trajectories and the quality table; returns the counts."""

    counts = {}
    gw, gh = _writer(out / "ground.laz", result.crs, result.origin)
    nw, nh = _writer(out / "nonground.laz", result.crs, result.origin)
    try:
        for i, pm in enumerate(result.passes):
            n_ground = n_other = 0
            for k, scan in enumerate(pm.scans):
                xyz = world_points(pm, k) + result.origin
                g = masks[i][k]
                t = scan.time_s if scan.time_s is not None else np.full(len(scan), pm.stamp_s[k])
                ring = scan.ring if scan.ring is not None else np.zeros(len(scan), np.uint16)
                rng = scan.range_m
                for sel, (w, h, cls) in ((g, (gw, gh, 2)), (~g, (nw, nh, 1))):
                    if not sel.any():
                        continue
                    rec = laspy.ScaleAwarePointRecord.zeros(int(sel.sum()), header=h)
                    rec.x, rec.y, rec.z = xyz[sel, 0], xyz[sel, 1], xyz[sel, 2]
                    rec.intensity = _scale_intensity(scan.intensity[sel])
                    rec.gps_time = t[sel]
                    rec.point_source_id = np.full(int(sel.sum()), pm.pass_id, np.uint16)
                    rec.classification = np.full(int(sel.sum()), cls, np.uint8)
                    rec["ring"] = ring[sel]
                    rec["range_m"] = rng[sel].astype(np.float32)
                    w.write_points(rec)
                n_ground += int(g.sum())
                n_other += int((~g).sum())
            counts[pm.pass_id] = (n_ground, n_other)
    finally:
        gw.close()
        nw.close()
    (out / "passes").mkdir()
    rows = []
    for pm in result.passes:
        tum = _tum_rows(pm, result.origin)
        np.savetxt(out / "passes" / f"pass{pm.pass_id}.tum", tum, fmt="%.6f")
        rows.append(tum)
    allrows = np.concatenate(rows)
    np.savetxt(out / "trajectory.tum", allrows[np.argsort(allrows[:, 0])], fmt="%.6f")
    return counts


def quality_rows(result, counts) -> list[dict]:
    shift = {a["pass"]: a for a in result.alignment}
    rows = []
    for pm in result.passes:
        g, o = counts[pm.pass_id]
        duration = float(pm.stamp_s[-1] - pm.stamp_s[0])
        a = shift.get(pm.pass_id, {"shift_m": [0.0, 0.0, 0.0], "rotation_deg": 0.0})
        geo = pm.georef if "scale" in pm.georef else {}
        rows.append({
            "pass": pm.pass_id, "source": pm.source, "scans": len(pm),
            "points": g + o, "ground_points": g,
            "length_m": round(pm.length_m, 3), "duration_s": round(duration, 3),
            "odometry_scans_per_s": round(len(pm) / pm.seconds, 1) if pm.seconds else "",
            "gnss_scale": round(geo["scale"], 6) if geo else "",
            "gnss_rms_m": round(geo["rms_m"], 4) if geo else "",
            "drift_estimate_m": round(max(geo["rms_m_similarity"], geo["rms_m_windows"],
                                          geo["largest_window_shift_m"]), 4) if geo else "",
            "drift_estimate_deg": round(geo["largest_window_rotation_deg"], 4) if geo else "",
            "track_carried_pct": round(100 * float(np.mean(geo["track_carried"])), 1)
            if "track_carried" in geo else "",
            "offset_to_pass1_m": round(float(np.linalg.norm(a["shift_m"])), 4),
            "offset_dx_m": round(a["shift_m"][0], 4), "offset_dy_m": round(a["shift_m"][1], 4),
            "offset_dz_m": round(a["shift_m"][2], 4),
            "offset_rotation_deg": round(a["rotation_deg"], 4),
            "imu_levelling_deg": round(pm.imu["largest_deg"], 4) if pm.imu else ""})
    return rows


def _frame_of(result, config: RoadmetryConfig):
    """The road frame along the reference pass's trajectory (map coordinates)."""
    k = config.path.reference_pass
    ref = result.passes[k if k < len(result.passes) else 0]
    raw = RoadPath(ref.positions[:, :2] + result.origin[:2], ref.positions[:, 2], ref.stamp_s,
                   source="odometry")
    p = config.path
    # a short recording keeps enough poses for its frame
    cleaned = clean_path(raw, min_spacing_m=min(p.min_pose_spacing_m, ref.length_m / 10),
                         reversal_angle_deg=p.reversal_angle_deg, turn_length_m=p.turn_length_m,
                         gap_distance_m=p.gap_distance_m, gap_time_s=p.gap_time_s,
                         min_pass_length_m=0.0)
    return frame_for(cleaned.passes[0], config.frame)


def scan_paths(inputs) -> list[Path]:
    """The recordings of ``inputs``: a folder holding only folders is one pass per folder."""
    paths = []
    for p in inputs:
        p = Path(p)
        subs = sorted(q for q in p.iterdir() if q.is_dir()) if p.is_dir() and not \
            any(q.is_file() for q in p.iterdir()) else []
        paths.extend(subs or [p])
    return paths


def map_inputs(inputs, config: RoadmetryConfig, *, gnss=(), imu=(), topic=None, meta=None,
               model=None, progress=None):
    """Open and map ``inputs`` (``imu``: IMU files, else the recordings' own); returns the
    map, every scan's ground mask and the track."""
    sources = [open_scans(p, topic=topic, meta=meta, model=model) for p in scan_paths(inputs)]
    cfg = config.mapping
    track = merge_tracks([read_track(g, time_offset_s=cfg.gnss_time_offset_s) for g in gnss]) \
        if gnss else None
    if track is not None and track.crs is None and config.read.crs:
        track = Track(track.time_s, track.xyz, parse_crs(config.read.crs), track.source)
    inertial = merge_imus([read_imu(m) for m in imu]) if imu else None
    result = map_scans(sources, cfg, config.ground, track=track, imu=inertial,
                       path_config=config.path, progress=progress)
    return result, classify(result, config.ground, _frame_of(result, config)), track


def write_outputs(result, masks, track, out_dir, config: RoadmetryConfig, *,
                  overwrite: bool = False, seconds: float = 0.0) -> dict:
    """Write a map (see the module) into ``out_dir``, atomically."""
    with atomic_dir(out_dir, overwrite=overwrite) as tmp:
        counts = write_map(result, masks, tmp)
        rows = quality_rows(result, counts)
        with open(tmp / "quality.csv", "w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        summary = {"inputs": result.inputs, "passes": rows, "alignment": result.alignment,
                   "crs": result.crs.to_wkt() if result.crs is not None else None,
                   "gnss": track.source if track is not None else
                   ("from the recording" if any(pm.georef for pm in result.passes) else None),
                   "imu": [pm.imu for pm in result.passes] if any(pm.imu for pm in
                                                                   result.passes) else None,
                   "ground_filter": result.ground_filter,
                   "attitude_refinement": [pm.georef.get("attitude", {})
                                           for pm in result.passes],
                   "seconds_total": round(seconds, 2)}
        (tmp / "map_summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
        (tmp / "config.yaml").write_text(dump_config(config), encoding="utf-8")
    return summary


def run_map(inputs, out_dir, config: RoadmetryConfig, *, gnss=(), imu=(), topic=None,
            meta=None, model=None, overwrite: bool = False, progress=None) -> dict:
    """Map ``inputs`` (bags, pcaps or scan folders; a folder of folders: one pass each)
    into ``out_dir``; returns the summary written as ``map_summary.json``."""
    t0 = time.perf_counter()
    out_dir = check_output(out_dir, overwrite=overwrite, inputs=inputs)
    for p in inputs:
        if not Path(p).exists():
            raise InputError(f"{p}: no such file or folder; check the scan input")
    result, masks, track = map_inputs(inputs, config, gnss=gnss, imu=imu, topic=topic,
                                      meta=meta, model=model, progress=progress)
    return write_outputs(result, masks, track, out_dir, config, overwrite=overwrite,
                         seconds=time.perf_counter() - t0)
