# SPDX-License-Identifier: BSD-3-Clause
"""Raw scan sources on real recordings: a VLP-16 rosbag2 against the nebula decoder's
output, a Velodyne pcap made of the same packets, the Ouster OS-1-128 capture, scan
folders; and their bad inputs."""

import struct

import numpy as np
import pytest
from scipy.spatial import cKDTree

from roadmetry.errors import FormatError, InputError
from roadmetry.io.pcd import parse_pcd_header
from roadmetry.scans import open_scans

pytest.importorskip("velodyne_decoder")
pytest.importorskip("rosbags")

from conftest import DATA, VLP16_PCD  # noqa: E402

BAG = DATA / "vlp16" / "rosbag2_vlp16"
OUSTER = DATA / "ouster" / "OS-1-128_v2.3.0_1024x10_lb_n3.pcap"


def _nebula():
    h = parse_pcd_header(VLP16_PCD)
    return np.fromfile(VLP16_PCD, dtype=h["dtype"], offset=h["body"], count=h["count"])


def test_vlp16_bag_decodes_as_the_nebula_decoder_does():
    src = open_scans(BAG)
    assert src.topic == "/velodyne_packets" and src.messages == 4
    scans = list(src)
    assert len(scans) == 4 and src.sensor == "VLP16"
    ours = scans[-1]  # the message whose decoding nebula's PCD holds
    ref = _nebula()
    # 15 points more in nebula's scan (14,831 against 14,816): its scan is cut at another
    # azimuth, a firing of the upper lasers more
    assert len(ref) == 14831 and len(ours) == 14816
    assert ours.ring.max() == 15 and np.ptp(ours.time_s) == pytest.approx(0.1, abs=0.002)
    # velodyne-decoder applies the VLP-16 manual's per-laser vertical offsets (up to
    # 11.2 mm, in z); nebula does not: take them out, then compare laser by laser
    import velodyne_decoder as vd
    import yaml

    cal = yaml.safe_load(vd.Calibration.default_calibs[vd.Model.VLP16].to_string())
    offset = {round(np.degrees(la["vert_correction"])): la["vert_offset_correction"]
              for la in cal["lasers"]}
    assert max(offset.values()) == pytest.approx(0.0112, abs=1e-4)
    dist, late = [], []
    for ring in range(16):
        a = ref[ref["channel"] == ring]
        b = ours.xyz[ours.ring == ring].copy()
        if not len(a):
            continue
        b[:, 2] -= offset[-15 + 2 * ring]
        d, _ = cKDTree(b).query(np.column_stack([a["x"], a["y"], a["z"]]))
        dist.append(d)
        late.append(a["time_stamp"] > 1.1e6)  # ns into the packet: its last firings
    dist, late = np.concatenate(dist), np.concatenate(late)
    assert np.median(dist) < 1e-4  # the same points, to the float precision
    assert (dist < 0.01).mean() > 0.95
    # the rest lie in the last firings of each packet, whose azimuth the two decoders
    # extrapolate differently (there is no next block to interpolate to)
    assert late[dist > 0.01].mean() > 0.8


def _pcap(path, payloads, *, cut: int = 0):
    out = bytearray(struct.pack("<IHHiIII", 0xA1B2C3D4, 2, 4, 0, 0, 65535, 1))
    for k, (t, p) in enumerate(payloads):
        udp = struct.pack(">HHHH", 2368, 2368, 8 + len(p), 0) + p
        ip = struct.pack(">BBHHHBBH4s4s", 0x45, 0, 20 + len(udp), k & 0xFFFF, 0, 64, 17, 0,
                         bytes([192, 168, 1, 201]), bytes([255, 255, 255, 255])) + udp
        frame = b"\xff" * 6 + b"\x60\x76\x88\x00\x00\x00" + b"\x08\x00" + ip
        out += struct.pack("<IIII", int(t), int((t % 1) * 1e6), len(frame), len(frame))
        out += frame
    path.write_bytes(bytes(out[:len(out) - cut]))
    return path


def _bag_packets():
    from rosbags.highlevel import AnyReader

    from roadmetry.scans.rosbag import typestore

    with AnyReader([BAG], default_typestore=typestore()) as r:
        for conn, _, raw in r.messages():
            for p in r.deserialize(raw, conn.msgtype).packets:
                yield p.stamp.sec + p.stamp.nanosec * 1e-9, bytes(p.data)


def test_velodyne_pcap_of_the_same_packets(tmp_path):
    packets = list(_bag_packets())
    assert len(packets) == 603 and all(len(p) == 1206 for _, p in packets)
    src = open_scans(_pcap(tmp_path / "vlp.pcap", packets))
    assert type(src).__name__ == "VelodynePcapSource" and src.sensor == "VLP16"
    scans = list(src)
    bag_points = sum(len(s) for s in open_scans(BAG))
    # the stream decoder cuts revolutions at an azimuth, the bag at its messages: the
    # same points overall
    assert sum(len(s) for s in scans) == bag_points
    assert all(np.all(np.diff(s.time_s[np.argsort(s.time_s)]) >= 0) for s in scans)


def test_truncated_and_unknown_captures(tmp_path):
    packets = list(_bag_packets())[:20]
    with pytest.raises(FormatError, match="truncated after 19 packets"):
        open_scans(_pcap(tmp_path / "cut.pcap", packets, cut=100))
    with pytest.raises(FormatError, match=r"unknown packet format \(5 x 100 B\)"):
        open_scans(_pcap(tmp_path / "other.pcap", [(1.0 + k, b"\x01" * 100) for k in range(5)]))
    (tmp_path / "text.pcap").write_text("not a capture")
    with pytest.raises(FormatError, match="not a pcap"):
        open_scans(tmp_path / "text.pcap")


def test_bag_without_point_cloud_lists_its_topics(tmp_path):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    String = store.types["std_msgs/msg/String"]
    with Writer(tmp_path / "bag") as w:
        conn = w.add_connection("/chatter", String.__msgtype__, typestore=store)
        w.write(conn, 1, store.serialize_cdr(String(data="hi"), String.__msgtype__))
    with pytest.raises(InputError, match=r"no point-cloud topic .*the bag has: /chatter "
                                         r"\(std_msgs/msg/String\)"):
        open_scans(tmp_path / "bag")
    with pytest.raises(InputError, match="no topic '/points'"):
        open_scans(tmp_path / "bag", topic="/points")


def test_pointcloud2_bag_with_relative_point_times(tmp_path):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    pc2 = store.types["sensor_msgs/msg/PointCloud2"]
    field = store.types["sensor_msgs/msg/PointField"]
    header = store.types["std_msgs/msg/Header"]
    stamp = store.types["builtin_interfaces/msg/Time"]
    dtype = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"),
                      ("ring", "<u2"), ("time", "<f4")])
    rng = np.random.default_rng(1)
    with Writer(tmp_path / "bag") as w:
        conn = w.add_connection("/velodyne_points", pc2.__msgtype__, typestore=store)
        for k in range(3):
            a = np.zeros(200, dtype=dtype)
            a["x"], a["y"], a["z"] = rng.normal(0, 5, (3, 200))
            a["x"][0] = np.nan  # dropped
            a["ring"] = np.arange(200) % 16
            a["time"] = np.linspace(-0.1, 0.0, 200)
            fields = [field(name=n, offset=dtype.fields[n][1], datatype=d, count=1)
                      for n, d in (("x", 7), ("y", 7), ("z", 7), ("intensity", 7), ("ring", 4),
                                   ("time", 7))]
            msg = pc2(header=header(stamp=stamp(sec=100 + k, nanosec=0), frame_id="velodyne"),
                      height=1, width=200, fields=fields, is_bigendian=False,
                      point_step=dtype.itemsize, row_step=200 * dtype.itemsize,
                      data=np.frombuffer(a.tobytes(), np.uint8), is_dense=False)
            w.write(conn, (100 + k) * 10**9, store.serialize_cdr(msg, pc2.__msgtype__))
    scans = list(open_scans(tmp_path / "bag"))
    assert [len(s) for s in scans] == [199, 199, 199]
    assert scans[1].time_s.min() == pytest.approx(101.0 - 0.1 + 0.1 / 199, abs=1e-6)
    assert scans[1].time_s.max() == pytest.approx(101.0, abs=1e-6)
    assert list(scans[0].ring[:3]) == [1, 2, 3]


def test_ouster_capture_decodes_into_its_three_frames():
    pytest.importorskip("ouster.sdk")
    src = open_scans(OUSTER)
    assert type(src).__name__ == "OusterPcapSource" and src.sensor == "OS-1-128"
    scans = list(src)
    # 192 lidar packets of 16 columns: 3 frames of 1024 x 128, about 107.5 k returns each
    assert len(scans) == 3
    assert all(107_000 < len(s) < 108_000 for s in scans)
    for s in scans:
        assert s.ring.min() == 0 and s.ring.max() == 127
        assert np.ptp(s.time_s) == pytest.approx(0.1, abs=0.001)  # 10 Hz, a time per column
        assert np.percentile(s.xyz[:, 2], 5) == pytest.approx(-2.1, abs=0.05)  # the street
    assert np.diff([s.stamp_s for s in scans]) == pytest.approx([0.1, 0.1], abs=0.001)


def test_scan_folder_kitti_bin_and_times(tmp_path):
    rng = np.random.default_rng(0)
    for k in range(3):
        rng.normal(0, 5, (50, 4)).astype(np.float32).tofile(tmp_path / f"{k:06d}.bin")
    np.savetxt(tmp_path / "times.txt", [0.0, 0.1, 0.2])
    scans = list(open_scans(tmp_path))
    assert [s.stamp_s for s in scans] == [0.0, 0.1, 0.2] and len(scans[2]) == 50
    np.savetxt(tmp_path / "times.txt", [0.0, 0.1])
    with pytest.raises(InputError, match="2 times for 3 scans"):
        open_scans(tmp_path)
    (tmp_path / "times.txt").unlink()
    (tmp_path / "000003.bin").write_bytes(b"\x00" * 10)
    with pytest.raises(FormatError, match="cut short"):
        list(open_scans(tmp_path))


def test_ros1_bag_with_points_and_gnss_fixes(tmp_path):
    """A ROS 1 bag: PointCloud2 scans and NavSatFix fixes, the track projected to UTM."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    T = store.types
    pc2, field = T["sensor_msgs/msg/PointCloud2"], T["sensor_msgs/msg/PointField"]
    header, stamp = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    fix, status = T["sensor_msgs/msg/NavSatFix"], T["sensor_msgs/msg/NavSatStatus"]
    dtype = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4")])
    path = tmp_path / "drive.bag"
    with Writer(path) as w:
        cc = w.add_connection("/points", pc2.__msgtype__, typestore=store)
        cf = w.add_connection("/fix", fix.__msgtype__, typestore=store)
        for k in range(5):
            a = np.zeros(100, dtype=dtype)
            a["x"] = np.arange(100) + 1.0
            hdr = header(seq=k, stamp=stamp(sec=1000 + k, nanosec=0), frame_id="lidar")
            fields = [field(name=n, offset=4 * i, datatype=7, count=1)
                      for i, n in enumerate(dtype.names)]
            msg = pc2(header=hdr, height=1, width=100, fields=fields, is_bigendian=False,
                      point_step=16, row_step=1600, data=np.frombuffer(a.tobytes(), np.uint8),
                      is_dense=True)
            w.write(cc, (1000 + k) * 10**9, store.serialize_ros1(msg, pc2.__msgtype__))
            f = fix(header=hdr, status=status(status=0, service=1), latitude=52.37,
                    longitude=4.89 + 1e-5 * k, altitude=2.0,
                    position_covariance=np.zeros(9), position_covariance_type=0)
            w.write(cf, (1000 + k) * 10**9, store.serialize_ros1(f, fix.__msgtype__))
    src = open_scans(path)
    assert src.topic == "/points" and [len(s) for s in src] == [100] * 5
    track = src.track()
    assert track.crs.to_epsg() == 32631  # UTM zone 31N for Amsterdam
    assert len(track) == 5 and np.diff(track.time_s) == pytest.approx([1.0] * 4)
    # 1e-5 degree of longitude at 52.37 N is 0.68 m
    assert np.linalg.norm(np.diff(track.xyz[:, :2], axis=0), axis=1) == \
        pytest.approx([0.68] * 4, abs=0.01)
