# SPDX-License-Identifier: BSD-3-Clause
"""A car-roof spinning LiDAR (default: Velodyne VLP-16) driven along a simulated road.

Geometry: ``lasers`` elevation angles (VLP-16: -15 to +15 deg in 2 deg steps), a full
turn every 1 / ``rate_hz`` s in ``azimuth_step_deg`` steps, every point with its own
firing time (so the car moves within a revolution), mounted ``height_m`` above the road
on a car driving at ``speed_kmh`` along a lane with a slow sideways wander. The sensor
is held level (its pitch and roll do not yet follow the road's grade and cross slope:
the rings fall as a level sensor's would).

Each beam is cast against the road surface (the horizontal distance where the beam
meets the surface is bracketed and found by bisection) and against the obstacles
(exact ray intersection, :mod:`roadmetry.simulate.objects`); the nearer hit counts, so
vehicles, poles and walls cast shadows on the road. Beams at or above the horizon can
only hit obstacles. Intensity follows the material hit (markings bright).

What the sensor then reports carries its errors: range noise (Gaussian, ``noise_m``),
its own calibration (per-laser elevation offsets of a few hundredths of a degree and
range offsets of about 1 cm, the same on every pass), and, for the georeferenced cloud,
the pose error of each pass (an offset, a slow drift, and roll/pitch errors whose effect
grows with range). The reported point is the measured range along the *nominal* beam
from the *estimated* pose, as a mapping system would place it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from roadmetry.errors import ConfigError
from roadmetry.io.base import PointChunk
from roadmetry.io.pcd import write_pcd
from roadmetry.road.frame import RoadFrame
from roadmetry.scans.inertial import GRAVITY_M_S2
from roadmetry.simulate import objects
from roadmetry.simulate.sensors import classes_of, intensity_of

VLP16_ELEVATIONS_DEG = tuple(float(e) for e in range(-15, 16, 2))
#: Elevation spans (deg, lowest and highest laser, evenly spaced between) of common
#: multi-beam sensors by their number of lasers: VLP-16, HDL-32E, HDL-64E, OS-1-128.
BEAM_SPANS_DEG = {16: (-15.0, 15.0), 32: (-30.67, 10.67), 64: (-24.9, 2.0), 128: (-22.5, 22.5)}


def elevations_deg(beams: int) -> tuple[float, ...]:
    """The lasers' elevation angles (deg) of a sensor with ``beams`` lasers (16, 32, 64
    or 128: :data:`BEAM_SPANS_DEG`)."""
    if beams not in BEAM_SPANS_DEG:
        raise ConfigError(f"lidar beams {beams}: use one of {', '.join(map(str, BEAM_SPANS_DEG))}")
    lo, hi = BEAM_SPANS_DEG[beams]
    return tuple(float(e) for e in np.round(np.linspace(lo, hi, beams), 4))


@dataclass(frozen=True)
class LidarModel:
    """Sensor, mounting and drive."""

    elevations_deg: tuple[float, ...] = VLP16_ELEVATIONS_DEG
    rate_hz: float = 10.0
    azimuth_step_deg: float = 0.2
    max_range_m: float = 100.0
    min_range_m: float = 1.0
    noise_m: float = 0.025
    height_m: float = 1.9
    speed_kmh: float = 20.0
    lane_offset_m: float = -1.75
    wander_m: float = 0.2
    wander_period_m: float = 60.0
    elevation_error_deg: float = 0.03  # per-laser calibration, std
    range_error_m: float = 0.01  # per-laser calibration, std
    calibration_seed: int = 100  # the sensor's own, the same on every pass


@dataclass(frozen=True)
class PoseError:
    """A pass's georeferencing error: offset (m), drift (m per 100 m), roll/pitch (deg)."""

    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    drift_m_per_100m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    roll_deg: float = 0.0
    pitch_deg: float = 0.0

    @classmethod
    def random(cls, rng, *, offset_m: float = 0.02, drift_m: float = 0.01,
               angle_deg: float = 0.02) -> "PoseError":
        return cls(tuple(rng.normal(0, offset_m, 3)), tuple(rng.normal(0, drift_m, 3)),
                   float(rng.normal(0, angle_deg)), float(rng.normal(0, angle_deg)))


@dataclass
class LidarPass:
    """Points of one pass (georeferenced from the estimated poses) and the poses."""

    points: PointChunk
    time_s: np.ndarray = field(repr=False)
    true_poses: np.ndarray = field(repr=False)  # (n, 7): x y z qx qy qz qw per revolution
    estimated_poses: np.ndarray = field(repr=False)
    sensor_xyz: np.ndarray = field(repr=False, default=None)  # (m, 3) in the sensor frame
    revolution: np.ndarray = field(repr=False, default=None)  # (m,) revolution of each point
    imu: np.ndarray = field(repr=False, default=None)  # (k, 7): t wx wy wz ax ay az

    def write_scans(self, folder) -> int:
        """One scan per revolution, ``NNNNNN.pcd`` (binary) in the sensor frame as the
        sensor measured it: x (forward), y (left), z (up), intensity, ring, time (s from
        the revolution's start) and label (the LAS class of what the beam hit), with the
        revolutions' start times in ``times.txt`` (KITTI's convention)."""

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        a = self.points.attrs
        order = np.argsort(self.revolution, kind="stable")
        revs, starts = np.unique(self.revolution[order], return_index=True)
        bounds = np.append(starts, len(order))
        for k in range(len(self.true_poses)):
            j = np.searchsorted(revs, k)
            sel = order[bounds[j]:bounds[j + 1]] if j < len(revs) and revs[j] == k \
                else order[:0]
            xyz = self.sensor_xyz[sel]
            write_pcd(folder / f"{k:06d}.pcd", {
                "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2],
                "intensity": a["intensity"][sel].astype(np.float32),
                "ring": a["ring"][sel].astype(np.uint16),
                "time": (a["gps_time"][sel] - self.time_s[k]).astype(np.float32),
                "label": a["classification"][sel].astype(np.uint8)})
        np.savetxt(folder / "times.txt", self.time_s, fmt="%.6f")
        return len(self.true_poses)


def calibration(model: LidarModel):
    """The sensor's per-laser elevation (rad) and range (m) offsets."""
    rng = np.random.default_rng(model.calibration_seed)
    n = len(model.elevations_deg)
    return (np.deg2rad(rng.normal(0, model.elevation_error_deg, n)),
            rng.normal(0, model.range_error_m, n))


def drive(surface, alignment, model: LidarModel, *, start_m: float, end_m: float,
          pose_error: PoseError = PoseError(), pass_id: int = 1, seed: int = 0,
          reverse: bool = False, time_offset_s: float = 0.0, world=None) -> LidarPass:
    """One pass from ``start_m`` to ``end_m`` (``reverse``: driving back, lane mirrored);
    ``world``: the obstacles (:func:`roadmetry.simulate.objects.place`)."""
    rng = np.random.default_rng(seed)
    v = model.speed_kmh / 3.6
    duration = abs(end_m - start_m) / v
    n_rev = max(1, int(duration * model.rate_hz))
    steps = int(round(360.0 / model.azimuth_step_deg))
    lasers = np.deg2rad(np.asarray(model.elevations_deg))
    d_elev, d_range = calibration(model)
    # firing times: revolution, then azimuth step; all lasers of a step fire together
    tau = (np.arange(n_rev)[:, None] + np.arange(steps)[None, :] / steps) / model.rate_hz
    tau = tau.ravel()
    azimuth = np.tile(np.deg2rad(np.arange(steps) * model.azimuth_step_deg), n_rev)
    sign = -1.0 if reverse else 1.0
    lane = model.lane_offset_m * (-1.0 if reverse else 1.0)
    s_car, t_car = _on_lane(model, start_m, sign, lane, tau)
    frame = _frame(alignment, model.max_range_m)
    xs, ys, heading = _pose(alignment, s_car, t_car, reverse)
    zs = surface.height(s_car, t_car) + model.height_m
    clutter = world is not None and len(world) > 0
    rows = []
    for k in range(len(lasers)) if clutter else np.flatnonzero(lasers < 0):
        elev_true = lasers[k] + d_elev[k]
        direction = heading + azimuth
        if elev_true < 0:
            rho, s_at, t_at = _cast(surface, frame, xs, ys, zs, direction, elev_true, model)
        else:
            rho = s_at = t_at = np.full(len(xs), np.nan)
        code = np.full(len(xs), 255, dtype=np.uint8)  # 255: the ground, material below
        if clutter:
            ce = np.cos(elev_true)
            reach = np.where(np.isfinite(rho), rho / ce, model.max_range_m)
            r_o, row = objects.cast(world, xs, ys, zs, ce * np.cos(direction),
                                    ce * np.sin(direction), np.sin(elev_true), pass_id,
                                    max_m=reach)
            nearer = r_o * ce < np.where(np.isfinite(rho), rho, np.inf)
            rho = np.where(nearer, r_o * ce, rho)
            code = np.where(nearer, world[np.maximum(row, 0), 1], code).astype(np.uint8)
        hit = np.isfinite(rho)
        r_true = rho[hit] / np.cos(elev_true)
        r_meas = r_true + d_range[k] + rng.normal(0, model.noise_m, hit.sum())
        keep = (r_meas >= model.min_range_m) & (r_meas <= model.max_range_m)
        idx = np.flatnonzero(hit)[keep]
        ground = code[idx] == 255
        code_k = code[idx].copy()
        code_k[ground] = surface.material(s_at[idx][ground], t_at[idx][ground])
        rows.append((k, idx, r_meas[keep], code_k))
    # georeference with the estimated pose and the nominal beam
    travelled = v * tau
    err = pose_error
    ex = np.asarray(err.offset_m)[:, None] + np.asarray(err.drift_m_per_100m)[:, None] \
        * travelled[None, :] / 100.0
    out_x, out_y, out_z, out_t, out_ring, out_s = [], [], [], [], [], []
    out_sensor, out_rev = [], []
    roll, pitch = np.deg2rad(err.roll_deg), np.deg2rad(err.pitch_deg)
    for k, idx, r, code_k in rows:
        el = lasers[k]
        # the sensor's frame tilted by the pose's roll/pitch error: a small rotation
        fwd = r * np.cos(el) * np.cos(azimuth[idx])
        left = r * np.cos(el) * np.sin(azimuth[idx])
        out_sensor.append(np.column_stack([fwd, left, r * np.sin(el)]))  # as the sensor sees
        out_rev.append(idx // steps)
        up = r * np.sin(el) - pitch * fwd + roll * left
        cos_h, sin_h = np.cos(heading[idx]), np.sin(heading[idx])
        out_x.append(xs[idx] + ex[0, idx] + fwd * cos_h - left * sin_h)
        out_y.append(ys[idx] + ex[1, idx] + fwd * sin_h + left * cos_h)
        out_z.append(zs[idx] + ex[2, idx] + up)
        out_t.append(tau[idx] + time_offset_s)
        out_ring.append(np.full(len(idx), k, dtype=np.uint16))
        out_s.append(code_k)  # what the beam really hit, for the intensity
    x, y, z = (np.concatenate(a) for a in (out_x, out_y, out_z))
    time_s = np.concatenate(out_t)
    order = np.argsort(time_s, kind="stable")
    codes = np.concatenate(out_s)
    attrs = {"intensity": intensity_of(codes, rng, scale=1 / 500)[order],
             "classification": classes_of(codes)[order],
             "gps_time": time_s[order],
             "point_source_id": np.full(len(x), pass_id, dtype=np.uint16),
             "ring": np.concatenate(out_ring)[order]}
    rev = np.arange(n_rev) * steps
    true_poses = _tum(xs[rev], ys[rev], zs[rev], heading[rev])
    est = _tum(xs[rev] + ex[0, rev], ys[rev] + ex[1, rev], zs[rev] + ex[2, rev], heading[rev])
    imu = imu_samples(surface, alignment, model, start_m=start_m, sign=sign, lane=lane,
                      duration_s=n_rev / model.rate_hz, rng=np.random.default_rng([seed, 3]))
    imu[:, 0] += time_offset_s
    return LidarPass(PointChunk(x[order], y[order], z[order], attrs), tau[rev] + time_offset_s,
                     true_poses, est, np.concatenate(out_sensor)[order].astype(np.float32),
                     np.concatenate(out_rev)[order], imu)


@dataclass(frozen=True)
class ImuModel:
    """An automotive MEMS IMU on the sensor, its axes the sensor's: sample rate, white noise
    per sample and a constant bias per pass (std of the draw) of the gyro (rad/s) and the
    accelerometer (m/s2)."""

    rate_hz: float = 100.0
    gyro_noise: float = 0.002
    gyro_bias: float = 2e-4
    accel_noise: float = 0.02
    accel_bias: float = 0.005


def imu_samples(surface, alignment, model: LidarModel, *, start_m: float, sign: float,
                lane: float, duration_s: float, rng, imu: ImuModel = ImuModel()) -> np.ndarray:
    """What an IMU on the drive's sensor measures (k, 7): time from the pass's start, angular
    rate (rad/s) and specific force (m/s2) in the sensor's frame. The sensor is level (see
    the module docstring), so the rate is the heading's and the force gravity's plus the
    car's acceleration along its path, from the grade line, cross section and wander; the
    road's millimetre roughness is left to the suspension."""
    tau = np.arange(0.0, duration_s + 1e-9, 1.0 / imu.rate_hz)
    h = 0.05  # s, central differences (clipped inside the pass: its ends have no outside)
    mid = np.clip(tau, h, max(h, duration_s - h))

    def place(tt):
        s_car, t_car = _on_lane(model, start_m, sign, lane, tt)
        x, y, head = _pose(alignment, s_car, t_car, sign < 0)
        z = surface.vertical_m(s_car) + surface.cross_section_m(s_car, t_car) + model.height_m
        return np.column_stack([x, y, z]), head

    (p0, ha), (p1, h1), (p2, hb) = place(mid - h), place(mid), place(mid + h)
    acc = (p2 - 2 * p1 + p0) / h ** 2
    rate = np.angle(np.exp(1j * (hb - ha))) / (2 * h)
    c, s = np.cos(h1), np.sin(h1)
    up = acc[:, 2] + GRAVITY_M_S2
    force = np.column_stack([c * acc[:, 0] + s * acc[:, 1], -s * acc[:, 0] + c * acc[:, 1], up])
    gyro = np.column_stack([np.zeros_like(rate), np.zeros_like(rate), rate])
    gyro = gyro + rng.normal(0, imu.gyro_bias, 3) + rng.normal(0, imu.gyro_noise, gyro.shape)
    force = force + rng.normal(0, imu.accel_bias, 3) + rng.normal(0, imu.accel_noise,
                                                                  force.shape)
    return np.column_stack([tau, gyro, force])


def _on_lane(model: LidarModel, start_m: float, sign: float, lane: float, tau):
    """Station and offset of the car at times ``tau`` from the pass's start: its speed
    along the road, its lane with the slow sideways wander."""
    s_car = start_m + sign * model.speed_kmh / 3.6 * np.asarray(tau, dtype=float)
    return s_car, lane + model.wander_m * np.sin(2 * np.pi * s_car / model.wander_period_m)


def _frame(alignment, reach_m: float) -> RoadFrame:
    # the ground continues beside the road (no clutter yet): the frame reaches as far as
    # the sensor does
    s = np.arange(0.0, alignment.length_m + 1e-9, 0.5)
    x, y = alignment.to_world(s, np.zeros_like(s))
    return RoadFrame.from_path(np.column_stack([x, y]), half_width_m=reach_m,
                               interpolation="linear", lookup_cell_m=2.0)


def _pose(alignment, s, t, reverse):
    x, y = alignment.to_world(s, t)
    _, _, heading = alignment.point(s)
    return x, y, heading + (np.pi if reverse else 0.0)


def _cast(surface, frame, xs, ys, zs, direction, elevation, model, iterations: int = 27):
    """Horizontal distance to where each beam meets the surface, and the road-frame
    (s, t) of that spot (NaN: no hit in range).

    The beam starts above the road and, within range and 2 m of sinking below the road
    at the sensor, ends below it (else no hit); bisection between the two finds the
    crossing (27 halvings of 100 m: under 1 um).
    Where the surface along a grazing beam is steeper than the beam (a rut flank seen
    from far), the crossing found may lie behind the first one.
    """
    down = np.tan(-elevation)
    c, s_ = np.cos(direction), np.sin(direction)

    def gap(rho):  # beam height above the surface at horizontal distance rho (NaN: off road)
        ss, tt, ok = frame.to_road(xs + rho * c, ys + rho * s_)
        z = surface.height(np.nan_to_num(ss), np.nan_to_num(tt))
        return np.where(ok, zs - rho * down - z, np.nan)

    lo = np.full(len(xs), 0.05)
    # the search ends where the beam has sunk 2 m below the road at the sensor (or at the
    # sensor's range): a beam's far end past the road's end would otherwise leave the
    # scene and lose a hit a few metres ahead of the car
    z0 = surface.height(*frame.to_road(xs, ys)[:2])
    sink = (zs - z0 + 2.0) / max(down, 1e-9)
    hi = np.minimum(model.max_range_m * np.cos(elevation), sink)
    g_hi = gap(hi)
    valid = np.isfinite(gap(lo)) & np.isfinite(g_hi) & (g_hi < 0)
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        above = gap(mid) > 0  # NaN (off the road) counts as below: the beam left the scene
        lo = np.where(above, mid, lo)
        hi = np.where(above, hi, mid)
    rho = np.where(valid, 0.5 * (lo + hi), np.nan)
    s_at, t_at, _ = frame.to_road(xs + np.nan_to_num(rho) * c, ys + np.nan_to_num(rho) * s_)
    return rho, s_at, t_at


def _tum(x, y, z, heading):
    q = np.column_stack([np.zeros_like(heading), np.zeros_like(heading), np.sin(heading / 2),
                         np.cos(heading / 2)])
    return np.column_stack([x, y, z, q])
