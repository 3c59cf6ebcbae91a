# SPDX-License-Identifier: BSD-3-Clause
"""The IMU beside the LiDAR: its rates predict each scan's turn for the odometry, its
gravity levels the odometry's roll and pitch.

A 16-laser scanner's odometry drifts in pitch by degrees over a few hundred scans (on the
simulated street KISS-ICP alone tilts by 1.5-2.6 degrees in 60 m), and a 0.1 degree pitch
error is 3.5 cm of height at 20 m. Gravity fixes the tilt absolutely:

1. :class:`Orientation`: the rates integrated (piecewise constant between samples) into the
   IMU's orientation relative to its first sample; between two times, the sensor's turn.
2. :func:`gravity_up`: the specific force of every sample carried into that first frame
   by the integrated orientation, less the vehicle's own acceleration there (the
   odometry's velocity in the sensor's axes: the centripetal term w x v from the rates,
   the change of speed from the odometry), averaged with Gaussian weights over
   ``window_s`` around each scan: the direction of up, seen from the sensor at that scan.
   The integrated orientation's slow drift (gyro bias) and the odometry's speed error
   enter through that window only.
3. :func:`level_by_gravity`: each pose turned by the smallest rotation that takes its up
   to the map's z (its heading kept), and the trajectory rebuilt from its steps turned
   alike, so that a pitch error no longer climbs into height.

The IMU's axes are brought into the LiDAR's by the extrinsic rotation
(``mapping.imu_rotation_deg``); its lever arm does not matter to rates or to gravity's
direction (the lever arm's centripetal term is neglected: 1 m at 0.1 rad/s is 0.01 m/s2).
"""

from __future__ import annotations

from pathlib import Path

import numba
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from roadmetry.errors import InputError
from roadmetry.geometry import turn
from roadmetry.scans.base import Imu, track_at

#: Standard gravity (m/s2).
GRAVITY_M_S2 = 9.80665


def read_imu(path, *, time_offset_s: float = 0.0) -> Imu:
    """An IMU file: ``t wx wy wz ax ay az`` per line (s, rad/s, m/s2; spaces or commas,
    ``#`` comments)."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such IMU file; check --imu")
    try:
        a = np.loadtxt(path, ndmin=2, comments="#",
                       delimiter="," if "," in path.read_text(errors="replace")[:4096]
                       else None)
    except ValueError as exc:
        raise InputError(f"{path}: cannot read it as IMU samples ({exc}); give t wx wy wz ax "
                         "ay az per line") from None
    if a.shape[1] != 7:
        raise InputError(f"{path}: IMU lines need 7 values (t wx wy wz ax ay az), found "
                         f"{a.shape[1]}")
    if len(a) < 2:
        raise InputError(f"{path}: an IMU record needs two samples or more")
    a = a[np.argsort(a[:, 0], kind="stable")]
    return Imu(a[:, 0] + time_offset_s, a[:, 1:4], a[:, 4:7], str(path))


def merge_imus(imus) -> Imu | None:
    imus = [m for m in imus if m is not None and len(m)]
    if not imus:
        return None
    t = np.concatenate([m.time_s for m in imus])
    order = np.argsort(t, kind="stable")
    return Imu(t[order], np.concatenate([m.gyro_rad_s for m in imus])[order],
               np.concatenate([m.accel_m_s2 for m in imus])[order],
               ", ".join(m.source for m in imus))


def extrinsic(rotation_deg) -> np.ndarray:
    """The rotation taking IMU axes to LiDAR axes from (roll, pitch, yaw) in degrees,
    applied yaw, then pitch, then roll (R = Rz Ry Rx)."""
    roll, pitch, yaw = rotation_deg
    return Rotation.from_euler("ZYX", [yaw, pitch, roll], degrees=True).as_matrix()


def in_sensor_axes(imu: Imu, rotation_deg, *, time_offset_s: float = 0.0) -> Imu:
    """``imu`` with its rates and forces in the LiDAR's axes and its times shifted."""
    r = extrinsic(rotation_deg)
    return Imu(imu.time_s + time_offset_s, imu.gyro_rad_s @ r.T, imu.accel_m_s2 @ r.T,
               imu.source)


#: A pause between IMU samples longer than this (s) ends a continuous record.
MAX_GAP_S = 0.5


@numba.njit(cache=True)
def _integrate(t, w, max_gap):
    """Unit quaternions (x, y, z, w) of the body frame relative to the first sample, the
    rate of each sample held until the next (rotation vector w dt composed on the right);
    no turn across a gap longer than ``max_gap``."""
    n = len(t)
    q = np.empty((n, 4))
    q[0] = (0.0, 0.0, 0.0, 1.0)
    for i in range(1, n):
        dt = t[i] - t[i - 1]
        if dt > max_gap:
            dt = 0.0
        wx, wy, wz = w[i - 1, 0] * dt, w[i - 1, 1] * dt, w[i - 1, 2] * dt
        ang = np.sqrt(wx * wx + wy * wy + wz * wz)
        if ang > 1e-12:
            s = np.sin(ang / 2) / ang
            bx, by, bz, bw = wx * s, wy * s, wz * s, np.cos(ang / 2)
        else:
            bx, by, bz, bw = wx / 2, wy / 2, wz / 2, 1.0
        ax, ay, az, aw = q[i - 1, 0], q[i - 1, 1], q[i - 1, 2], q[i - 1, 3]
        x = aw * bx + ax * bw + ay * bz - az * by
        y = aw * by - ax * bz + ay * bw + az * bx
        z = aw * bz + ax * by - ay * bx + az * bw
        ww = aw * bw - ax * bx - ay * by - az * bz
        norm = np.sqrt(x * x + y * y + z * z + ww * ww)
        q[i] = (x / norm, y / norm, z / norm, ww / norm)
    return q


class Orientation:
    """The IMU's rates integrated: the sensor's orientation relative to the first sample
    at any time within the record (:meth:`at`), and its turn between two times."""

    def __init__(self, imu: Imu):
        self.imu = imu
        t = np.ascontiguousarray(imu.time_s, dtype=np.float64)
        keep = np.concatenate([[True], np.diff(t) > 0])  # repeated stamps: the first
        self.t = t[keep]
        self.q = _integrate(self.t, np.ascontiguousarray(imu.gyro_rad_s[keep], np.float64),
                            MAX_GAP_S)
        self._slerp = Slerp(self.t, Rotation.from_quat(self.q))
        self._segment = np.concatenate([[0], np.cumsum(np.diff(self.t) > MAX_GAP_S)])

    def segment(self, t):
        """The continuous stretch of the record each time in ``t`` falls in."""
        i = np.clip(np.searchsorted(self.t, np.asarray(t, dtype=float), side="right") - 1, 0,
                    len(self.t) - 1)
        return self._segment[i]

    def at(self, t):
        """Orientations (scipy Rotation, body to the first sample's frame) at ``t``,
        clipped to the record."""
        return self._slerp(np.clip(np.asarray(t, dtype=float), self.t[0], self.t[-1]))

    def covers(self, t0: float, t1: float) -> bool:
        """True where the record runs without a gap from ``t0`` to ``t1``."""
        if not (self.t[0] <= t0 and t1 <= self.t[-1]):
            return False
        a, b = self.segment([t0, t1])
        return bool(a == b)

    def turn(self, t0: float, t1: float) -> np.ndarray:
        """The sensor's rotation from ``t0`` to ``t1`` (3 x 3, the frame at ``t1`` in the
        frame at ``t0``)."""
        a, b = self.at([t0, t1])
        return (a.inv() * b).as_matrix()


def gravity_up(orientation: Orientation, stamps, velocity_body, *, window_s: float = 5.0,
               speed_change: bool = False):
    """Unit up vectors (n, 3) in the sensor's axes at ``stamps``, from the IMU's specific
    force (see the module docstring). ``velocity_body``: the vehicle's velocity at
    ``stamps`` in the sensor's axes (m/s), for its own acceleration: w x v, and with
    ``speed_change`` the change of v too (else taken as zero over the window); NaN rows
    where the window holds no sample."""
    imu = orientation.imu
    t = imu.time_s
    inside = (t >= orientation.t[0]) & (t <= orientation.t[-1])
    t, f, w = t[inside], imu.accel_m_s2[inside], imu.gyro_rad_s[inside]
    stamps = np.asarray(stamps, dtype=float)
    v = np.column_stack([np.interp(t, stamps, velocity_body[:, k]) for k in range(3)])
    # the vehicle's acceleration in the sensor's axes: w x v and the change of v along it
    acc_body = np.cross(w, v)
    if speed_change and len(t) > 2:
        acc_body += np.column_stack([np.gradient(v[:, k], t) for k in range(3)])
    rot = orientation.at(t)
    g_first = rot.apply(f - acc_body)  # gravity's reaction in the first sample's frame
    out = np.full((len(stamps), 3), np.nan)
    frames = orientation.at(stamps)
    seg, seg_at = orientation.segment(t), orientation.segment(stamps)
    lo = np.searchsorted(t, stamps - 3 * window_s)
    hi = np.searchsorted(t, stamps + 3 * window_s, side="right")
    for k, ts in enumerate(stamps):
        near = slice(lo[k], hi[k])
        same = seg[near] == seg_at[k]
        if same.sum() < 3:
            continue
        wt = np.exp(-0.5 * ((t[near][same] - ts) / window_s) ** 2)
        g = (g_first[near][same] * wt[:, None]).sum(axis=0) / wt.sum()
        out[k] = frames[k].inv().apply(g / np.linalg.norm(g))
    return out


def _velocity(stamps, positions, half_s: float = 0.5):
    """Velocities (n, 3) of a trajectory: the slope of a line through its positions within
    ``half_s`` of each stamp."""
    out = np.zeros((len(stamps), 3))
    lo = np.searchsorted(stamps, stamps - half_s)
    hi = np.searchsorted(stamps, stamps + half_s, side="right")
    for k, ts in enumerate(stamps):
        if hi[k] - lo[k] >= 2:
            tt = stamps[lo[k]:hi[k]] - ts
            pp = positions[lo[k]:hi[k]] - positions[lo[k]:hi[k]].mean(axis=0)
            out[k] = (tt[:, None] * pp).sum(axis=0) / max((tt * (tt - tt.mean())).sum(), 1e-12)
    return out


def level_by_gravity(pm, orientation: Orientation, *, window_s: float = 5.0,
                     track=None) -> dict:
    """Turn the poses of ``pm`` (a :class:`roadmetry.scans.mapping.PassMap`) so that each one's up,
    by the IMU's gravity, is the map's z; returns the largest and RMS correction (deg).

    The vehicle's velocity comes from ``track`` (GNSS, in the map's coordinates) where given,
    with its change of speed; else from the odometry, whose speed slides on featureless
    roads: its direction and size give the centripetal term, its change is taken as zero
    (on the simulated street the odometry's change of speed tilts the pitch by up to 4
    degrees, a steady speed assumed by under 0.12)."""
    stamps, rot = pm.stamp_s, pm.poses[:, :3, :3]
    inside = (stamps >= orientation.t[0]) & (stamps <= orientation.t[-1])
    if inside.sum() < 2:
        return {}
    vel_world = _velocity(stamps, pm.positions)
    gnss = False
    if track is not None:
        at = track_at(track, stamps)
        if np.isfinite(at).all():
            vel_world, gnss = _velocity(stamps, at), True
    vel_body = np.einsum("kji,kj->ki", rot, vel_world)  # R^T v
    up = gravity_up(orientation, stamps, vel_body, window_s=window_s, speed_change=gnss)
    good = inside & np.isfinite(up).all(axis=1)
    if good.sum() < 2:
        return {}
    up_world = np.einsum("kij,kj->ki", rot, up)
    corr = np.array([turn(u / np.linalg.norm(u), np.array([0.0, 0.0, 1.0]))
                     if ok else np.eye(3) for u, ok in zip(up_world, good)])
    # a scan without its own (outside the record, or a gap) takes the next scan's, the
    # last's after the end
    idx = np.flatnonzero(good)
    nearest = idx[np.clip(np.searchsorted(idx, np.arange(len(stamps))), 0, len(idx) - 1)]
    corr = corr[nearest]
    poses = pm.poses.copy()
    poses[:, :3, :3] = corr @ rot
    steps = np.diff(pm.positions, axis=0)
    turned = np.einsum("kij,kj->ki", corr[:-1], steps)
    poses[1:, :3, 3] = pm.positions[0] + np.cumsum(turned, axis=0)
    pm.poses = poses
    angle = np.degrees(np.arccos(np.clip((np.trace(corr, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    return {"largest_deg": float(angle.max()), "rms_deg": float(np.sqrt(np.mean(angle ** 2))),
            "scans": int(good.sum()), "velocity": "gnss" if gnss else "odometry"}
