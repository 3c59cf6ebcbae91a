# SPDX-License-Identifier: BSD-3-Clause
"""Raw scans to a ground-only road map and the vehicle's trajectory (the car-roof study's
mapping stage, KISS-ICP in the role of its NDT mapping).

1. :func:`odometry`: each recording is registered scan to local map by KISS-ICP, every
   revolution deskewed at constant velocity from its per-point times; a pose is the
   sensor's at the scan's last point. With a GNSS track the first ``start_m`` of scans are
   placed by the track (heading from its direction; pitch from its grade less the slope of
   the ground ahead in the scan) so that a sparse scanner's first scans, which match
   themselves ring to ring, do not slide. With an IMU its rates predict each scan's turn,
   and :func:`roadmetry.scans.inertial.level_by_gravity` then levels the poses by its gravity.
2. :func:`georeference`: with GNSS, the odometry is fitted to the track by a similarity
   in plan, then turned onto the track's direction in ``georef_window_m`` windows every
   ``georef_step_m`` (interpolated between), then made to follow the track's residual
   smoothed over ``gnss_smooth_s``: the odometry's slow drift goes (a 0.1 degree pitch
   error is 3.5 cm at 20 m). :func:`refine_attitude` then makes each scan agree with the
   pass's own ground.
3. :func:`split_passes` cuts a recording at its turns (round trips);
   :func:`align_passes` aligns every pass to the first on the static scene (ICP against a
   voxel map of the first pass) before they are combined.
4. Ground filtering per scan (:func:`roadmetry.scans.ground.ray_ground`) or per pass
   (:func:`roadmetry.scans.ground.csf_ground`), then what stands on the road is removed in the
   road frame (:func:`roadmetry.scans.ground.above_road`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from roadmetry.config import GroundConfig, MappingConfig
from roadmetry.errors import InputError, require
from roadmetry.geometry import cell_keys, turn, umeyama
from roadmetry.road.path import load_table, read_csv_path, read_kitti, reversal_splits
from roadmetry.scans import inertial
from roadmetry.scans.base import Scan, Track, track_at
from roadmetry.scans.ground import above_road, csf_ground, ground_plane, ray_ground, sensor_height

log = logging.getLogger(__name__)


@dataclass
class PassMap:
    """A mapped recording or pass: per scan its pose (sensor to map, 4 x 4, at
    ``stamp_s``, the scan's last point) and its deskewed points in the sensor frame."""

    source: str
    stamp_s: np.ndarray
    poses: np.ndarray
    scans: list = field(repr=False)
    ground: list = field(repr=False, default_factory=list)
    seconds: float = 0.0
    georef: dict = field(default_factory=dict)
    pass_id: int = 1
    imu: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.scans)

    @property
    def positions(self) -> np.ndarray:
        return self.poses[:, :3, 3]

    @property
    def length_m(self) -> float:
        p = self.positions
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0

    def subset(self, index) -> "PassMap":
        index = np.asarray(index)
        return PassMap(self.source, self.stamp_s[index], self.poses[index],
                       [self.scans[i] for i in index],
                       [self.ground[i] for i in index] if self.ground else [],
                       self.seconds, {k: (v[index] if k == "track_carried" else v)
                                      for k, v in self.georef.items()},
                       self.pass_id, dict(self.imu))


def _kiss_config(cfg: MappingConfig):
    parser = require("kiss_icp.config", "scans")
    kc = parser.KISSConfig()
    kc.data.max_range = cfg.max_range_m
    kc.data.min_range = cfg.min_range_m
    kc.data.deskew = cfg.deskew
    kc.mapping.voxel_size = cfg.voxel_m or cfg.max_range_m / 100.0
    kc.registration.max_num_threads = 0
    return kc


def _pose_matrix(xyz, yaw, pitch) -> np.ndarray:
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    m = np.eye(4)
    m[:3, :3] = np.array([[cy * cp, -sy, cy * sp], [sy * cp, cy, sy * sp], [-sp, 0.0, cp]])
    m[:3, 3] = xyz
    return m


def _direction(xyz: np.ndarray) -> np.ndarray:
    """Unit direction of travel through positions in time order (principal axis)."""
    c = xyz - xyz.mean(axis=0)
    u = np.linalg.svd(c, full_matrices=False)[2][0]
    return u if np.dot(u, xyz[-1] - xyz[0]) >= 0 else -u


def _track_direction(track: Track, t: float, half_s: float = 2.0) -> np.ndarray | None:
    """The track's unit direction of travel at ``t``, through the fixes within ``half_s``;
    None where too few fixes or too little motion."""
    near = np.abs(track.time_s - t) <= half_s
    if near.sum() < 5:
        return None
    xyz = track.xyz[near][np.argsort(track.time_s[near])]
    if np.linalg.norm(xyz[-1, :2] - xyz[0, :2]) < 0.5:
        return None
    return _direction(xyz)


def _track_pose(track: Track, t: float, half_s: float = 2.0, ground_slope: float = 0.0):
    """A pose on the track at ``t``: position interpolated, heading from the line through
    the fixes within ``half_s``, pitch such that the ground ahead of the sensor, rising by
    ``ground_slope`` in its own frame, rises along the road as the track does (the sensor's
    tilt on the car kept), roll zero; None where too few fixes."""
    u = _track_direction(track, t, half_s)
    if u is None:
        return None
    at = track_at(track, np.array([t]))[0]
    if not np.isfinite(at).all():
        return None
    grade = np.arctan2(u[2], np.hypot(u[0], u[1]))
    return _pose_matrix(at, np.arctan2(u[1], u[0]), -(grade - np.arctan(ground_slope)))


def check_time_base(track: Track, t0: float, t1: float, source: str) -> None:
    """Refuse a GNSS track that does not overlap the scans' time span."""
    refuse_other_time_base(track.time_s, t0, t1, name=track.source or "the GNSS track",
                           source=source, setting="gnss_time_offset_s", record="a track")


def refuse_other_time_base(times, t0: float, t1: float, *, name: str, source: str,
                           setting: str, record: str) -> None:
    """Refuse a record (GNSS, IMU) whose ``times`` cover less than half the scans' span
    t0..t1, naming the ``mapping.<setting>`` offset that would bring it in."""
    a, b = float(np.min(times)), float(np.max(times))
    if min(b, t1) - max(a, t0) < 0.5 * (t1 - t0):
        raise InputError(f"{name}: its times {a:.3f}-{b:.3f} s do not cover the scans of "
                         f"{source} ({t0:.3f}-{t1:.3f} s): another time base (GPS week "
                         f"seconds, UTC, bag time?); give --set mapping.{setting}="
                         f"{t0 - a:.3f} or {record} in the scans' time base")


def odometry(scans: Iterable[Scan], cfg: MappingConfig, *, track: Track | None = None,
             source: str = "", ground: GroundConfig | None = None, orientation=None,
             progress=None) -> PassMap:
    """Register ``scans`` with KISS-ICP; with ``track`` (in the map's local coordinates) the
    first ``cfg.start_m`` are placed by the track; with ``orientation`` (the IMU's,
    :class:`roadmetry.scans.inertial.Orientation`) each scan's turn since the last is predicted by
    the IMU's rates (KISS-ICP's deskew and initial guess), not by the last turn. With
    ``ground``, each scan's ray-filter ground mask is found on the way (it also serves the
    attitude refinement); ``progress`` is called with the number of scans done."""
    kiss = require("kiss_icp.kiss_icp", "scans")
    pre = require("kiss_icp.preprocess", "scans")
    kc = _kiss_config(cfg)
    odo = kiss.KissICP(kc)
    # the ranges are cut here, so that every point keeps its attributes through the deskew
    odo.preprocessor = pre.Preprocessor(max_range=np.inf, min_range=0.0, deskew=cfg.deskew,
                                        max_num_threads=kc.registration.max_num_threads)
    stamps, poses, kept, masks = [], [], [], []
    t_start = time.perf_counter()
    travelled, last, heights = 0.0, None, []
    carried_flags = []  # per scan: the track carried its position (open road)
    for scan in scans:
        if len(scan) < 100:
            continue
        r = scan.range_m
        keep = (r >= cfg.min_range_m) & (r <= cfg.max_range_m)
        scan = scan.select(keep)
        times = scan.time_s if (cfg.deskew and scan.time_s is not None) else np.zeros(0)
        ref_t = float(scan.time_s.max()) if scan.time_s is not None else scan.stamp_s
        seeded = track is not None and travelled < cfg.start_m
        prior = None
        if seeded:
            slope = ground_plane(scan.xyz)[1]
            prior = _track_pose(track, ref_t, ground_slope=slope if np.isfinite(slope) else 0.0)
        step, carried = None, False
        if prior is not None:
            frame = odo.preprocessor.preprocess(scan.xyz, times, odo.last_delta)
            _, down = odo.voxelize(frame)
            if not poses:
                odo.last_delta = np.eye(4)
            else:
                odo.last_delta = np.linalg.inv(odo.last_pose) @ prior
            odo.local_map.update(down, prior)
            odo.last_pose = prior
        else:
            imu_turn = orientation is not None and bool(stamps) and \
                orientation.covers(stamps[-1], ref_t)
            if imu_turn:
                delta = odo.last_delta.copy()
                delta[:3, :3] = orientation.turn(stamps[-1], ref_t)
                odo.last_delta = delta
            ends = _track_step(track, stamps[-1], ref_t) if track is not None and stamps \
                else None
            step, at = (ends[1] - ends[0], ends[1]) if ends is not None else (None, None)
            if step is not None and not imu_turn:
                dyaw = _track_turn(track, stamps[-1], ref_t)
                if dyaw is not None:  # the constant-turn guess replaced by the track's turn
                    delta = odo.last_delta.copy()
                    r = odo.last_pose[:3, :3]
                    delta[:3, :3] = r.T @ _rot_z(dyaw) @ r
                    odo.last_delta = delta
            if step is None:
                frame, _ = odo.register_frame(scan.xyz, times)
            else:
                frame, carried = _register_aided(odo, scan.xyz, times, at, step, cfg)
        if len(frame) != len(scan):
            raise RuntimeError("KISS-ICP's preprocessing dropped points; the attributes "
                               "would no longer match (ranges are cut before it)")
        carried_flags.append(carried)
        pose = odo.last_pose.copy()
        if last is not None:
            travelled += float(np.linalg.norm(pose[:3, 3] - last))
        last = pose[:3, 3]
        stamps.append(ref_t)
        poses.append(pose)
        xyz = np.asarray(frame, dtype=np.float32)
        kept.append(Scan(ref_t, xyz, scan.intensity, scan.time_s, scan.ring, scan.label))
        if ground is not None:  # the ray filter's mask also serves the attitude refinement
            h = ground.sensor_height_m
            if h is None:
                heights.append(sensor_height(xyz.astype(np.float64)))
                recent = np.asarray(heights[-50:])
                h = float(np.nanmedian(recent)) if np.isfinite(recent).any() else 1.9
            masks.append(ray_ground(xyz, height_m=h, sector_deg=ground.sector_deg,
                                    local_slope_deg=ground.local_slope_deg,
                                    general_slope_deg=ground.general_slope_deg,
                                    step_m=ground.step_m, foot_m=ground.foot_m))
        if progress is not None:
            progress(len(poses))
    seconds = time.perf_counter() - t_start
    if not poses:
        raise InputError(f"{source}: no scan with 100 points or more within "
                         f"{cfg.min_range_m:g}-{cfg.max_range_m:g} m; check the input and "
                         "mapping.min_range_m / max_range_m")
    pm = PassMap(source, np.asarray(stamps), np.asarray(poses), kept, masks, seconds)
    if track is not None:
        pm.georef["track_carried"] = np.asarray(carried_flags, dtype=bool)
    duration = pm.stamp_s[-1] - pm.stamp_s[0]
    if len(pm) < 2 or pm.length_m < max(cfg.min_speed_m_s * duration, 0.05):
        hint = ("check that the recording is not of a parked car; on an open road (no walls "
                "or poles beside it) scan matching slides along the road: give the vehicle's "
                "GNSS/INS track with --gnss, which then carries the motion") if track is None \
            else "check that the recording is not of a parked car"
        raise InputError(f"{source}: the scans show no motion ({pm.length_m:.2f} m in "
                         f"{duration:.1f} s); a map needs a moving vehicle ({hint})")
    if track is None and pm.length_m < cfg.slow_speed_m_s * duration:
        log.warning("%s: the scans show %.1f m in %.1f s (%.1f m/s); if the vehicle drove "
                    "faster, scan matching slid along an open road: give its GNSS/INS track "
                    "with --gnss", source, pm.length_m, duration, pm.length_m / duration)
    return pm


def _track_step(track: Track, t0: float, t1: float) -> np.ndarray | None:
    """The track's positions at ``t0`` and ``t1`` (2 x 3, map axes), None without fixes."""
    ends = track_at(track, np.array([t0, t1]))
    return ends if np.isfinite(ends).all() else None


def _yaw(pose: np.ndarray) -> float:
    """Heading of a pose's forward (x) axis in plan, rad."""
    return float(np.arctan2(pose[1, 0], pose[0, 0]))


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _track_turn(track: Track, t0: float, t1: float, half_s: float = 2.0) -> float | None:
    """The track's change of heading from ``t0`` to ``t1`` (rad; its direction through the
    fixes within ``half_s`` of each), None where too few fixes."""
    heads = []
    for t in (t0, t1):
        u = _track_direction(track, t, half_s)
        if u is None:
            return None
        heads.append(np.arctan2(u[1], u[0]))
    return float(np.angle(np.exp(1j * (heads[1] - heads[0]))))


def _register_aided(odo, xyz, times, at: np.ndarray, step: np.ndarray, cfg: MappingConfig):
    """KISS-ICP's registration of one scan with the GNSS/INS track's position ``at`` the
    scan's time as the initial guess (``step``: the track's displacement since the last scan;
    the rotation stays the odometry's or the IMU's prediction). Along a road without walls or poles scan matching is degenerate along the
    road and slides; where the registered step departs from the track's along the track by
    more than ``cfg.track_slide_m`` plus ``cfg.track_slide_share`` of the step, the track
    carries the position in plan and the prediction the heading (the registration's height,
    roll and pitch kept). The local map is updated with that pose. Returns the deskewed
    frame and whether the track carried."""
    guess = odo.last_pose @ odo.last_delta  # height: the odometry's constant motion
    guess[:2, 3] = at[:2]  # in plan the track's, absolute: no drift kept from scan to scan
    odo.last_delta = np.linalg.inv(odo.last_pose) @ guess  # the deskew's constant motion
    frame = odo.preprocessor.preprocess(xyz, times, odo.last_delta)
    source, down = odo.voxelize(frame)
    sigma = odo.adaptive_threshold.get_threshold()
    pose = odo.registration.align_points_to_map(points=source, voxel_map=odo.local_map,
                                                initial_guess=guess,
                                                max_correspondance_distance=3 * sigma,
                                                kernel=sigma)
    length = float(np.linalg.norm(step))
    carried = False
    if length > 1e-6:
        off = float(np.linalg.norm(pose[:2, 3] - guess[:2, 3]))
        if off > cfg.track_slide_m + cfg.track_slide_share * length:
            # the registration slid: a flat road fixes the height, roll and pitch, not the
            # position in plan or the heading; the track carries the one, the prediction
            # (the IMU's turn, else the track's) the other
            pose = pose.copy()
            pose[:2, 3] = guess[:2, 3]
            pose[:3, :3] = _rot_z(_yaw(guess) - _yaw(pose)) @ pose[:3, :3]
            carried = True
    odo.adaptive_threshold.update_model_deviation(np.linalg.inv(guess) @ pose)
    odo.local_map.update(down, pose)
    odo.last_delta = np.linalg.inv(odo.last_pose) @ pose
    odo.last_pose = pose
    return frame, carried


def _rotvec(m):
    return Rotation.from_matrix(m).as_rotvec()


def georeference(pm: PassMap, track: Track, cfg: MappingConfig) -> PassMap:
    """Fit the pass's odometry to ``track`` (same origin): a similarity in plan (scale,
    heading, shift) with the mean height difference over the whole pass, then in windows
    along it the turn of the odometry's direction of travel onto the track's (heading and
    grade; roll is not seen in a track and stays the odometry's) and the shift of the
    window's centre, interpolated between windows; last, each scan's position is moved by
    the residual to the track smoothed over ``gnss_smooth_s``. Records the scale, the RMS
    residual after each step and the largest window correction (the drift estimate)."""
    g = track_at(track, pm.stamp_s)
    ok = np.isfinite(g).all(axis=1)
    if ok.sum() < 10:
        raise InputError(f"{track.source}: fewer than 10 GNSS fixes fall within the scans of "
                         f"{pm.source}; check the track's time base")
    p = pm.positions
    # in plan: a 2 x 2 rotation (a plan fit padded to 3D with zero heights is rank 2, and
    # its determinant fix may flip the height axis, leaving a reflection in plan)
    s2, r2, t2 = umeyama(p[ok, :2], g[ok, :2])
    rot = np.eye(3)
    rot[:2, :2] = r2
    shift = np.r_[t2[:2], np.mean(g[ok, 2] - p[ok, 2])]
    poses = pm.poses.copy()
    poses[:, :3, :3] = rot @ poses[:, :3, :3]
    poses[:, :3, 3] = (rot @ (p * [s2, s2, 1.0]).T).T + shift
    rms_global = float(np.sqrt(np.mean(np.sum((poses[ok, :3, 3] - g[ok]) ** 2, axis=1))))
    q = poses[:, :3, 3]
    dist = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))]
    at, turns, pivots, shifts = [], [], [], []
    for c in np.arange(0.0, dist[-1] + 1e-9, cfg.georef_step_m):
        w = ok & (np.abs(dist - c) <= cfg.georef_window_m / 2)
        if w.sum() < 6 or np.linalg.norm(q[w][-1] - q[w][0]) < 0.5 * cfg.georef_window_m / 2:
            continue
        turns.append(_rotvec(turn(_direction(q[w]), _direction(g[w]))))
        pivots.append(q[w].mean(axis=0))
        shifts.append(g[w].mean(axis=0) - q[w].mean(axis=0))
        at.append(c)
    corrected = poses.copy()
    largest = (0.0, 0.0)
    if len(at) >= 1:
        at = np.asarray(at)
        d = np.clip(dist, at[0], at[-1])
        rv = np.column_stack([np.interp(d, at, np.asarray(turns)[:, k]) for k in range(3)])
        sh = np.column_stack([np.interp(d, at, np.asarray(shifts)[:, k]) for k in range(3)])
        pv = np.column_stack([np.interp(d, at, np.asarray(pivots)[:, k]) for k in range(3)])
        r_i = Rotation.from_rotvec(rv).as_matrix()
        corrected[:, :3, :3] = r_i @ poses[:, :3, :3]
        corrected[:, :3, 3] = np.einsum("nij,nj->ni", r_i, q - pv) + pv + sh
        largest = (float(np.max(np.linalg.norm(shifts, axis=1))),
                   float(np.degrees(np.max(np.linalg.norm(turns, axis=1)))))
    # what is left, the odometry's sliding along the road and its height wander, follows
    # the track smoothed over +-smooth_s (noise of the fixes averaged, the odometry's shape
    # kept within that time)
    before = corrected[ok, :3, 3] - g[ok]
    rms_windows = float(np.sqrt(np.mean(np.sum(before ** 2, axis=1))))
    if cfg.gnss_smooth_s > 0:
        tk = pm.stamp_s[ok]
        w = np.exp(-0.5 * ((pm.stamp_s[:, None] - tk[None, :]) / cfg.gnss_smooth_s) ** 2)
        corrected[:, :3, 3] -= (w @ before) / np.maximum(w.sum(axis=1), 1e-12)[:, None]
    res = corrected[ok, :3, 3] - g[ok]
    out = PassMap(pm.source, pm.stamp_s, corrected, pm.scans, pm.ground, pm.seconds,
                  dict(pm.georef), pm.pass_id, dict(pm.imu))
    out.georef = {"scale": s2, "rms_m_similarity": rms_global,
                  "rms_m_windows": rms_windows,
                  "rms_m": float(np.sqrt(np.mean(np.sum(res ** 2, axis=1)))),
                  "largest_window_shift_m": largest[0], "largest_window_rotation_deg": largest[1],
                  "fixes": int(ok.sum()),
                  **{k: v for k, v in pm.georef.items() if k.startswith("track_")}}
    return out


def _near_ground(pm: PassMap, k: int, range_m: float) -> np.ndarray:
    """Scan ``k``'s ground points within ``range_m`` of its sensor, placed in the map."""
    xyz = pm.scans[k].xyz[pm.ground[k]].astype(np.float64)
    near = np.hypot(xyz[:, 0], xyz[:, 1]) <= range_m
    return (pm.poses[k][:3, :3] @ xyz[near].T).T + pm.poses[k][:3, 3]


def refine_attitude(pm: PassMap, cfg: MappingConfig) -> dict:
    """Make every scan agree with the pass's ground: the ground points of all scans within
    ``refine_range_m`` of their sensor give a consensus surface (mean height per
    ``refine_cell_m`` cell); each scan's residuals to it, fitted by a plane about its
    sensor along and across its heading, are its height, pitch and roll error, taken out;
    ``refine_rounds`` times. The odometry's tilt jitter (tenths of a degree, centimetres at
    10 m) goes, and a pitch all scans share (the ground ahead then disagrees with the ground
    behind); the pass keeps its mean height and roll. Returns the RMS of the corrections
    (m, deg)."""
    if not pm.ground or cfg.refine_rounds == 0:
        return {}
    cell = cfg.refine_cell_m
    total = np.zeros((len(pm), 3))
    for _ in range(cfg.refine_rounds):
        heading = np.arctan2(pm.poses[:, 1, 0], pm.poses[:, 0, 0])
        pts, owner, rel = [], [], []
        for k in range(len(pm)):
            w = _near_ground(pm, k, cfg.refine_range_m)
            pts.append(w)
            # offsets from the sensor along and across its heading
            d = w[:, :2] - pm.poses[k][:2, 3]
            c, s_ = np.cos(heading[k]), np.sin(heading[k])
            rel.append(np.column_stack([c * d[:, 0] + s_ * d[:, 1], -s_ * d[:, 0] + c * d[:, 1]]))
            owner.append(np.full(len(w), k))
        w, rel, owner = np.concatenate(pts), np.concatenate(rel), np.concatenate(owner)
        key = cell_keys(w[:, :2], cell)
        _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
        mean = np.bincount(inv, w[:, 2]) / cnt
        resid = mean[inv] - w[:, 2]
        use = cnt[inv] >= 3
        corr = np.zeros((len(pm), 3))
        for k in range(len(pm)):
            m = use & (owner == k)
            if m.sum() < 30:
                continue
            a = np.column_stack([np.ones(m.sum()), rel[m]])
            r = resid[m]
            coef = np.linalg.lstsq(a, r, rcond=None)[0]
            keep = np.abs(r - a @ coef) < 3 * max(np.std(r - a @ coef), 1e-3)
            corr[k] = np.linalg.lstsq(a[keep], r[keep], rcond=None)[0]
        # the pass keeps its height (GNSS) and its roll (a car keeping its lane sees each
        # cell from one side only); a pitch shared by all scans shows as the ground ahead
        # disagreeing with the ground behind, and is taken out
        corr[:, 0] -= corr[:, 0].mean()
        corr[:, 2] -= corr[:, 2].mean()
        for k in range(len(pm)):
            dz, b_fwd, b_left = corr[k]
            # z rises by b_fwd per metre ahead and by b_left per metre to the left:
            # rotations about the sensor's left and forward axes, turned into the map
            c, s_ = np.cos(heading[k]), np.sin(heading[k])
            rot = _small_rotation(c * b_left + s_ * b_fwd, s_ * b_left - c * b_fwd)
            pm.poses[k][:3, :3] = rot @ pm.poses[k][:3, :3]
            pm.poses[k][2, 3] += dz
        total += corr
    return {"rms_height_m": float(np.sqrt(np.mean(total[:, 0] ** 2))),
            "rms_tilt_deg": float(np.degrees(np.sqrt(np.mean(total[:, 1] ** 2
                                                             + total[:, 2] ** 2))))}


def level_passes(passes: list[PassMap], cfg: MappingConfig, rounds: int = 2) -> list[dict]:
    """Bring the passes' ground to one height: each pass's ground points against the mean
    of all passes per ``refine_cell_m`` cell, a plane through the residuals (height and
    tilt about the pass's middle) taken out; the corrections average zero over the passes
    (with GNSS each pass was already placed; their mean is the better height)."""
    cell = cfg.refine_cell_m
    total = np.zeros((len(passes), 3))
    for _ in range(rounds):
        ws, owner = [], []
        for i, pm in enumerate(passes):
            for k in range(len(pm)):
                ws.append(_near_ground(pm, k, cfg.refine_range_m))
                owner.append(np.full(len(ws[-1]), i))
        w, owner = np.concatenate(ws), np.concatenate(owner)
        key = cell_keys(w[:, :2], cell)
        # per cell: the mean of the passes' means (each pass weighs the same)
        pk = key * len(passes) + owner
        up, pinv, pcnt = np.unique(pk, return_inverse=True, return_counts=True)
        pmean = np.bincount(pinv, w[:, 2]) / pcnt
        cells, cinv, ccnt = np.unique(up // len(passes), return_inverse=True,
                                      return_counts=True)
        cmean = np.bincount(cinv, pmean) / ccnt
        resid = (cmean[cinv] - pmean)[pinv]
        shared = (ccnt[cinv] >= 2)[pinv]
        corr = np.zeros((len(passes), 3))
        for i, pm in enumerate(passes):
            m = shared & (owner == i)
            if m.sum() < 100:
                continue
            mid = w[m, :2].mean(axis=0)
            a = np.column_stack([np.ones(m.sum()), w[m, :2] - mid])
            corr[i] = np.linalg.lstsq(a, resid[m], rcond=None)[0]
            rot = _small_rotation(corr[i, 2], -corr[i, 1])
            pivot = np.r_[mid, 0.0]
            for k in range(len(pm)):
                pm.poses[k][:3, :3] = rot @ pm.poses[k][:3, :3]
                pm.poses[k][:3, 3] = rot @ (pm.poses[k][:3, 3] - pivot) + pivot
                pm.poses[k][2, 3] += corr[i, 0]
        total += corr
    return [{"pass": pm.pass_id, "height_m": float(total[i, 0]),
             "tilt_deg": float(np.degrees(np.hypot(total[i, 1], total[i, 2])))}
            for i, pm in enumerate(passes)]


def _small_rotation(about_x: float, about_y: float) -> np.ndarray:
    return Rotation.from_rotvec([about_x, about_y, 0.0]).as_matrix()


def split_passes(pm: PassMap, *, reversal_angle_deg: float = 150.0,
                 turn_length_m: float = 30.0, min_pass_length_m: float = 10.0) -> list[PassMap]:
    """A recording cut into passes where the vehicle turns back (round trips)."""
    xy = pm.positions[:, :2]
    cuts = reversal_splits(xy, angle_deg=reversal_angle_deg, turn_length_m=turn_length_m)
    bounds = [0, *cuts, len(pm)]
    parts = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        part = pm.subset(np.arange(a, b))
        if len(part) >= 2 and part.length_m >= min_pass_length_m:
            parts.append(part)
    return parts or [pm]


def _placed(pm: PassMap, voxel: float) -> np.ndarray:
    """Every point of the pass in the map, one per ``voxel``."""
    from kiss_icp.voxelization import voxel_down_sample

    return voxel_down_sample(np.concatenate([world_points(pm, k) for k in range(len(pm))]),
                             voxel)


def align_passes(passes: list[PassMap], cfg: MappingConfig) -> list[dict]:
    """Align every pass to the first on what both saw (ICP of the pass's points against a
    voxel map of the first pass's); the correction is applied to the pass's poses. Returns
    the correction of each pass (shift m, rotation deg)."""
    kc = _kiss_config(cfg)
    mapping = require("kiss_icp.mapping", "scans")
    registration = require("kiss_icp.registration", "scans")
    voxel = kc.mapping.voxel_size
    ref = mapping.VoxelHashMap(voxel, 1e9, kc.mapping.max_points_per_voxel)
    ref.add_points(_placed(passes[0], voxel=voxel * 0.5))
    kc.registration.max_num_iterations = 50
    reg = registration.get_registration(kc)
    out = [{"pass": passes[0].pass_id, "shift_m": [0.0, 0.0, 0.0], "rotation_deg": 0.0}]
    for pm in passes[1:]:
        pts = _placed(pm, voxel=voxel * 1.5)
        t = np.eye(4)
        for threshold in (1.0, 0.3, 0.1):  # coarse to fine
            t = reg.align_points_to_map(pts, ref, t, threshold, threshold / 3)
        pm.poses = np.einsum("ij,njk->nik", t, pm.poses)
        out.append({"pass": pm.pass_id, "shift_m": [float(v) for v in t[:3, 3]],
                    "rotation_deg": float(np.degrees(np.linalg.norm(_rotvec(t[:3, :3]))))})
    return out


def read_track(path, *, time_offset_s: float = 0.0) -> Track:
    """A GNSS/INS track file: ``t x y z`` per line (4 columns), TUM (8), KITTI poses (12,
    with their times in ``times.txt`` beside), or CSV with a header naming ``t``/``time``,
    ``x``, ``y``, ``z`` (TUM, KITTI and CSV read as :mod:`roadmetry.road.path` reads them)."""

    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such GNSS track file; check --gnss")
    if path.suffix.lower() == ".csv":
        rp = read_csv_path(path)
        if rp.time_s is None or rp.z is None:
            raise InputError(f"{path}: not a GNSS track (needs columns t (or time), x, y, z); "
                             "give t x y z per line, TUM, KITTI poses with times.txt, or a "
                             "CSV with t, x, y, z")
        t, xyz = rp.time_s, np.column_stack([rp.xy, rp.z])
    else:
        a = load_table(path, "a GNSS track (t x y z, TUM or KITTI)")
        if a.shape[1] == 12:  # KITTI 3 x 4 poses: their times in times.txt beside
            times = path.parent / "times.txt"
            if not times.exists():
                raise InputError(f"{path}: KITTI poses carry no times; put their times "
                                 f"(one a line) in {times}")
            rp = read_kitti(path, times)
            t, xyz = rp.time_s, np.column_stack([rp.xy, rp.z])
        elif a.shape[1] in (4, 8):
            t, xyz = a[:, 0], a[:, 1:4]
        else:
            raise InputError(f"{path}: not a GNSS track ({a.shape[1]} values a line); give t x "
                             "y z per line, TUM, KITTI poses with times.txt, or a CSV with t, "
                             "x, y, z")
    if len(t) < 2:
        raise InputError(f"{path}: a GNSS track needs two fixes or more")
    return Track(t + time_offset_s, xyz, None, str(path))


def merge_tracks(tracks: list[Track]) -> Track | None:
    tracks = [t for t in tracks if t is not None]
    if not tracks:
        return None
    t = np.concatenate([k.time_s for k in tracks])
    order = np.argsort(t)
    return Track(t[order], np.concatenate([k.xyz for k in tracks])[order], tracks[0].crs,
                 ", ".join(k.source for k in tracks))


@dataclass
class MapResult:
    passes: list
    alignment: list
    origin: np.ndarray
    crs: object | None
    inputs: list
    ground_filter: str


def map_scans(sources: list, cfg: MappingConfig, ground: GroundConfig, *,
              track: Track | None = None, imu=None, path_config=None,
              progress=None) -> MapResult:
    """Map every source (a recording, or one pass each), level each by the IMU's gravity
    where there is an IMU (``imu``, else the sources' own; :mod:`roadmetry.scans.inertial`),
    georeference to ``track`` when given, split recordings into passes, align the passes,
    and filter the ground."""
    if track is None:
        own = [s.track() for s in sources]
        track = merge_tracks(own)
        if track is not None and cfg.gnss_time_offset_s:
            track = Track(track.time_s + cfg.gnss_time_offset_s, track.xyz, track.crs,
                          track.source)
    if len(sources) > 1 and track is None:
        raise InputError("several recordings without GNSS cannot be placed in one map; give "
                         "one continuous recording, or their GNSS track (--gnss)")
    origin = np.zeros(3)
    local = None
    if track is not None:
        origin = np.floor(track.xyz[0])
        local = Track(track.time_s, track.xyz - origin, track.crs, track.source)
    if imu is None and cfg.imu:
        imu = inertial.merge_imus([s.imu() for s in sources])
    orientation = None
    if imu is not None and cfg.imu:
        orientation = inertial.Orientation(inertial.in_sensor_axes(
            imu, cfg.imu_rotation_deg, time_offset_s=cfg.imu_time_offset_s))
    passes = []
    for src in sources:
        pm = odometry(src, cfg, track=local, source=str(src.path), ground=ground,
                      orientation=orientation, progress=progress)
        if orientation is not None:
            refuse_other_time_base(orientation.imu.time_s, float(pm.stamp_s[0]),
                                   float(pm.stamp_s[-1]), name=orientation.imu.source or
                                   "the IMU", source=str(src.path),
                                   setting="imu_time_offset_s", record="an IMU record")
            pm.imu = inertial.level_by_gravity(pm, orientation, window_s=cfg.gravity_window_s,
                                               track=local)
        if local is not None:
            check_time_base(local, float(pm.stamp_s[0]), float(pm.stamp_s[-1]), str(src.path))
            pm = georeference(pm, local, cfg)
        pm.georef["attitude"] = refine_attitude(pm, cfg)
        p = path_config
        parts = split_passes(pm, reversal_angle_deg=p.reversal_angle_deg if p else 150.0,
                             turn_length_m=p.turn_length_m if p else 30.0,
                             min_pass_length_m=p.min_pass_length_m if p else 10.0)
        passes.extend(parts)
    passes.sort(key=lambda q: q.stamp_s[0])
    for k, pm in enumerate(passes):
        pm.pass_id = k + 1
    alignment = align_passes(passes, cfg) if cfg.align_passes and len(passes) > 1 else []
    if cfg.align_passes and len(passes) > 1:
        for a, lv in zip(alignment, level_passes(passes, cfg)):
            a["level_height_m"], a["level_tilt_deg"] = lv["height_m"], lv["tilt_deg"]
    return MapResult(passes, alignment, origin, track.crs if track is not None else None,
                     [s.describe() for s in sources], ground.method)


def world_points(pm: PassMap, k: int) -> np.ndarray:
    """Scan ``k`` of a pass placed by its pose (map coordinates less the origin)."""
    pose = pm.poses[k]
    return (pose[:3, :3] @ pm.scans[k].xyz.T.astype(np.float64)).T + pose[:3, 3]


def classify(result: MapResult, ground: GroundConfig, frame) -> list[list[np.ndarray]]:
    """Ground masks of every scan of every pass: the ray filter's (from the odometry) or
    the cloth filter's on each pass, then minus what stands above the road surface in
    ``frame`` (world coordinates less the origin)."""
    masks = []
    for pm in result.passes:
        if ground.method == "csf":
            pts = [world_points(pm, k) for k in range(len(pm))]
            allp = np.concatenate(pts)
            g = csf_ground(allp, cloth_resolution_m=ground.cloth_resolution_m,
                           class_threshold_m=ground.class_threshold_m,
                           rigidness=ground.rigidness)
            bounds = np.cumsum([0] + [len(p) for p in pts])
            mk = [g[a:b] for a, b in zip(bounds[:-1], bounds[1:])]
        else:
            mk = [m.copy() for m in pm.ground]
        masks.append(mk)
    # what the filter left standing on the road, over all passes together
    gx = np.concatenate([world_points(pm, k)[masks[i][k]] for i, pm in enumerate(result.passes)
                         for k in range(len(pm))])
    s, t, _ = frame.to_road(gx[:, 0] + result.origin[0], gx[:, 1] + result.origin[1])
    standing = above_road(s, t, gx[:, 2], cell_m=ground.surface_cell_m,
                          object_height_m=ground.object_height_m)
    at = 0
    for i, pm in enumerate(result.passes):
        for k in range(len(pm)):
            idx = np.flatnonzero(masks[i][k])
            masks[i][k][idx[standing[at:at + len(idx)]]] = False
            at += len(idx)
    return masks
