# SPDX-License-Identifier: BSD-3-Clause
"""The IMU beside the LiDAR (roadmetry.scans.inertial): rates integrated exactly, gravity's
direction on static and turning drives, the odometry's tilt drift levelled, the IMU read
from files and from a bag's sensor_msgs/Imu, and the simulator's IMU against its truth."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from roadmetry.errors import InputError
from roadmetry.scans import Imu
from roadmetry.scans.inertial import (
    GRAVITY_M_S2,
    Orientation,
    gravity_up,
    in_sensor_axes,
    level_by_gravity,
    read_imu,
)
from roadmetry.scans.mapping import PassMap


def _imu(t, gyro, accel):
    n = len(t)
    return Imu(np.asarray(t, float), np.broadcast_to(gyro, (n, 3)).astype(float),
               np.broadcast_to(accel, (n, 3)).astype(float), "test")


def test_rates_integrate_into_the_exact_turn():
    t = np.arange(0, 2.0001, 0.01)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    o = Orientation(_imu(t, 0.2 * axis, [0, 0, GRAVITY_M_S2]))
    # a constant rate: the turn between any two times is the rotation by rate x time
    for t0, t1 in ((0.0, 1.0), (0.123, 1.877), (0.5, 0.55)):
        want = Rotation.from_rotvec(0.2 * axis * (t1 - t0)).as_matrix()
        assert np.abs(o.turn(t0, t1) - want).max() < 1e-9
    # a rate that changes at each sample is held until the next, as integrated
    w = np.zeros((len(t), 3))
    w[:100, 2], w[100:, 0] = 0.3, -0.1
    o = Orientation(Imu(t, w, np.zeros((len(t), 3))))
    want = Rotation.from_rotvec([0, 0, 0.3]) * Rotation.from_rotvec([-0.1, 0, 0])
    assert np.abs(o.turn(0.0, 2.0) - want.as_matrix()).max() < 1e-9
    # no turn is made up across a gap in the record
    t2 = np.concatenate([t, t + 10.0])
    o = Orientation(_imu(t2, [0, 0, 0.1], [0, 0, GRAVITY_M_S2]))
    assert o.covers(0.1, 1.9) and not o.covers(1.0, 10.5)


def test_static_tilted_imu_gives_its_up():
    tilt = Rotation.from_euler("xyz", [3.0, -2.0, 40.0], degrees=True)  # sensor to world
    f = tilt.inv().apply([0, 0, GRAVITY_M_S2])  # at rest: gravity's reaction, sensor axes
    t = np.arange(0, 10.0001, 0.01)
    o = Orientation(_imu(t, [0, 0, 0], f))
    up = gravity_up(o, np.array([2.0, 5.0]), np.zeros((2, 3)), window_s=1.0)
    assert np.abs(up - tilt.inv().apply([0, 0, 1])).max() < 1e-12


def _circle(tilt_rate_rad_s=0.0):
    """A sensor driven level around a 50 m circle at 5 m/s for 20 s (10 Hz poses, 100 Hz
    IMU), and odometry poses whose pitch drifts by ``tilt_rate`` with positions stepping
    along the tilted axes, as a drifting odometry's do."""
    v, radius = 5.0, 50.0
    w = v / radius
    ts = np.arange(0, 20.0001, 0.1)
    ti = np.arange(0, 20.0001, 0.01)
    # the IMU: yaw rate, and specific force = centripetal (to the left) + gravity
    imu = _imu(ti, [0, 0, w], [0, v * w, GRAVITY_M_S2])
    heading = w * ts
    pos = np.column_stack([radius * np.sin(heading), radius * (1 - np.cos(heading)),
                           np.zeros_like(ts)])
    poses = np.tile(np.eye(4), (len(ts), 1, 1))
    est = [pos[0]]
    for k, h in enumerate(heading):
        drift = Rotation.from_rotvec([0, tilt_rate_rad_s * ts[k], 0])  # about the sensor's y
        poses[k, :3, :3] = (Rotation.from_rotvec([0, 0, h]) * drift).as_matrix()
        if k:
            step = Rotation.from_rotvec([0, 0, heading[k - 1]]).inv().apply(pos[k] - pos[k - 1])
            est.append(est[-1] + poses[k - 1, :3, :3] @ step)
    poses[:, :3, 3] = est
    pm = PassMap("circle", ts, poses, [None] * len(ts))
    return pm, Orientation(imu), pos


def test_centripetal_force_is_not_taken_for_tilt():
    pm, o, _ = _circle()
    vel = np.column_stack([np.full(len(pm.stamp_s), 5.0), np.zeros((len(pm.stamp_s), 2))])
    up = gravity_up(o, pm.stamp_s, vel, window_s=1.0)
    # 0.5 m/s2 sideways would read as 2.9 degrees of roll; the w x v term takes it out
    assert np.degrees(np.arcsin(np.hypot(up[:, 0], up[:, 1]))).max() < 1e-6


def test_levelling_removes_a_drifting_pitch_and_its_climb():
    pm, o, truth = _circle(tilt_rate_rad_s=np.radians(0.1))  # 2 degrees over the drive
    before = np.abs(pm.positions[:, 2]).max()
    info = level_by_gravity(pm, o, window_s=1.0)
    tilt = np.degrees(np.arcsin(np.hypot(pm.poses[:, 2, 0], pm.poses[:, 2, 1])))
    assert before > 1.0  # 2 degrees of pitch climb about 1.7 m over the 100 m driven
    assert tilt.max() < 0.02 and info["largest_deg"] == pytest.approx(2.0, abs=0.02)
    # the heights come back to the level drive's within 2 cm over the 100 m (the velocity for
    # the centripetal term comes from the drifted positions, one-sided at the ends: 1.4 cm)
    assert np.abs(pm.positions[:, 2]).max() < 0.02
    assert np.abs(pm.positions[:, :2] - truth[:, :2]).max() < 0.02


def test_extrinsic_rotation_and_time_offset():
    t = np.arange(0, 1.0001, 0.01)
    imu = _imu(t, [0.1, 0.0, 0.0], [GRAVITY_M_S2, 0, 0])  # IMU x along the LiDAR's -y
    out = in_sensor_axes(imu, (0.0, 0.0, -90.0), time_offset_s=5.0)
    assert np.allclose(out.gyro_rad_s[0], [0.0, -0.1, 0.0], atol=1e-12)
    assert np.allclose(out.accel_m_s2[0], [0.0, -GRAVITY_M_S2, 0.0], atol=1e-12)
    assert out.time_s[0] == 5.0


def test_imu_files(tmp_path):
    a = np.column_stack([np.arange(5) * 0.01, np.zeros((5, 5)), np.full(5, 9.8)])
    np.savetxt(tmp_path / "imu.txt", a, header="t wx wy wz ax ay az")
    np.savetxt(tmp_path / "imu.csv", a, delimiter=",")
    for name in ("imu.txt", "imu.csv"):
        imu = read_imu(tmp_path / name, time_offset_s=1.0)
        assert len(imu) == 5 and imu.time_s[0] == 1.0 and imu.accel_m_s2[0, 2] == 9.8
    np.savetxt(tmp_path / "six.txt", a[:, :6])
    with pytest.raises(InputError, match="need 7 values"):
        read_imu(tmp_path / "six.txt")
    with pytest.raises(InputError, match="no such IMU file"):
        read_imu(tmp_path / "none.txt")


def test_bag_imu_topic(tmp_path):
    pytest.importorskip("rosbags")
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    from roadmetry.scans import open_scans

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    pc2, field = T["sensor_msgs/msg/PointCloud2"], T["sensor_msgs/msg/PointField"]
    header, stamp = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    imu_t, vec, quat = T["sensor_msgs/msg/Imu"], T["geometry_msgs/msg/Vector3"], \
        T["geometry_msgs/msg/Quaternion"]
    pts = np.zeros(3, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    with Writer(tmp_path / "bag") as w:
        c1 = w.add_connection("/points", pc2.__msgtype__, typestore=store)
        c2 = w.add_connection("/imu", imu_t.__msgtype__, typestore=store)
        msg = pc2(header=header(stamp=stamp(sec=100, nanosec=0), frame_id="lidar"), height=1,
                  width=3, fields=[field(name=n, offset=4 * i, datatype=7, count=1)
                                   for i, n in enumerate("xyz")], is_bigendian=False,
                  point_step=12, row_step=36, data=np.frombuffer(pts.tobytes(), np.uint8),
                  is_dense=True)
        w.write(c1, 100 * 10**9, store.serialize_cdr(msg, pc2.__msgtype__))
        for k in range(4):
            cov = np.zeros(9)
            acov = cov.copy()
            if k == 2:
                acov[0] = -1.0  # no acceleration in this message: skipped
            m = imu_t(header=header(stamp=stamp(sec=100, nanosec=k * 10_000_000), frame_id="imu"),
                      orientation=quat(x=0.0, y=0.0, z=0.0, w=1.0),
                      orientation_covariance=np.full(9, -1.0),
                      angular_velocity=vec(x=0.01 * k, y=0.0, z=0.1),
                      angular_velocity_covariance=cov,
                      linear_acceleration=vec(x=0.0, y=0.2, z=9.81),
                      linear_acceleration_covariance=acov)
            w.write(c2, 100 * 10**9 + k * 10_000_000, store.serialize_cdr(m, imu_t.__msgtype__))
    imu = open_scans(tmp_path / "bag").imu()
    assert imu.source.endswith(":/imu") and len(imu) == 3
    assert imu.time_s == pytest.approx([100.0, 100.01, 100.03])
    assert imu.gyro_rad_s[:, 0] == pytest.approx([0.0, 0.01, 0.03])
    assert imu.accel_m_s2 == pytest.approx(np.tile([0.0, 0.2, 9.81], (3, 1)))


def test_simulated_imu_against_its_drive():
    from conftest import DATA

    from roadmetry.simulate.lidar import ImuModel, LidarModel, imu_samples
    from roadmetry.simulate.presets import from_yaml

    sc = from_yaml(DATA / "scenarios" / "mapping-street.yaml")
    model = LidarModel(wander_m=0.0)  # the drive follows its lane exactly
    exact = ImuModel(gyro_noise=0.0, gyro_bias=0.0, accel_noise=0.0, accel_bias=0.0)
    imu = imu_samples(sc.surface, sc.alignment, model, start_m=0.0, sign=1.0, lane=-1.75,
                      duration_s=10.0, rng=np.random.default_rng(0), imu=exact)
    assert imu.shape == (1001, 7)
    # the street turns by 30 m / 300 m = 0.1 rad in its arc; at 20 km/h the 10 s reach 55.6 m
    turn = np.trapezoid(imu[:, 3], imu[:, 0])
    _, _, h0 = sc.alignment.point(np.array([0.0]))
    _, _, h1 = sc.alignment.point(np.array([10.0 * 20 / 3.6]))
    assert turn == pytest.approx(float(h1[0] - h0[0]), abs=0.005)
    # gravity up; on the arc the centripetal v^2 / r to the left, r = 300 m + 1.75 m for the
    # right-hand lane of a left turn; none on the straight
    assert imu[:, 6].mean() == pytest.approx(GRAVITY_M_S2, abs=0.01)
    arc = imu[:, 0] > 30 / (20 / 3.6) + 0.5
    straight = imu[:, 0] < 30 / (20 / 3.6) - 0.5
    assert imu[arc, 5].mean() == pytest.approx((20 / 3.6) ** 2 / 301.75, abs=0.003)
    assert imu[straight, 5].mean() == pytest.approx(0.0, abs=0.003)
    # the default MEMS model adds its noise (0.02 m/s2 a sample) and a bias
    noisy = imu_samples(sc.surface, sc.alignment, model, start_m=0.0, sign=1.0, lane=-1.75,
                        duration_s=10.0, rng=np.random.default_rng(0))
    assert np.std(noisy[:, 6] - imu[:, 6]) == pytest.approx(0.02, rel=0.1)
