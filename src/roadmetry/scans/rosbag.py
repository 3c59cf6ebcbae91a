# SPDX-License-Identifier: BSD-3-Clause
"""ROS 1 and ROS 2 bags read with ``rosbags`` (no ROS install): ``sensor_msgs/PointCloud2``
or ``velodyne_msgs/VelodyneScan`` (decoded with ``velodyne-decoder``) scans, the
vehicle's positions from ``sensor_msgs/NavSatFix`` (projected to UTM) or
``nav_msgs/Odometry``, and its ``sensor_msgs/Imu`` samples."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from pyproj import CRS, Transformer
from pyproj.aoi import AreaOfInterest
from pyproj.database import query_utm_crs_info

from roadmetry.errors import FormatError, InputError, require
from roadmetry.scans import velodyne as vel
from roadmetry.scans.base import Imu, Scan, ScanSource, Track

POINTS = ("sensor_msgs/msg/PointCloud2", "velodyne_msgs/msg/VelodyneScan")
#: velodyne_msgs is not among rosbags' bundled types: its two messages, as in velodyne_msgs.
VELODYNE_MSGS = {
    "velodyne_msgs/msg/VelodynePacket": "builtin_interfaces/Time stamp\nuint8[1206] data",
    "velodyne_msgs/msg/VelodyneScan": "std_msgs/Header header\n"
                                      "velodyne_msgs/VelodynePacket[] packets",
}
#: PointField datatypes (sensor_msgs/PointField) as numpy types.
FIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
TIME_FIELDS = ("time", "t", "timestamp", "time_stamp", "offset_time")


def _stamp(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def typestore():
    stores = require("rosbags.typesys", "scans")
    store = stores.get_typestore(stores.Stores.ROS2_HUMBLE)
    types = {}
    for name, text in VELODYNE_MSGS.items():
        types.update(stores.get_types_from_msg(text, name))
    store.register(types)
    return store


def cloud2_array(msg, path) -> np.ndarray:
    """A PointCloud2 message's points as a structured array (padding skipped)."""
    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for f in msg.fields:
        code = FIELD_TYPES.get(f.datatype)
        if code is None:
            raise FormatError(f"{path}: PointCloud2 field {f.name!r} has unknown datatype "
                              f"{f.datatype}")
        if f.name in names or f.count != 1:
            continue
        names.append(f.name)
        formats.append(order + code)
        offsets.append(f.offset)
    for axis in "xyz":
        if axis not in names:
            raise FormatError(f"{path}: PointCloud2 without a {axis!r} field; give a topic of "
                              "3D points")
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets,
                      "itemsize": msg.point_step})
    n = msg.width * msg.height
    data = np.asarray(msg.data, dtype=np.uint8)
    if data.size < n * msg.point_step:
        raise FormatError(f"{path}: a PointCloud2 message holds {data.size} bytes for {n} points "
                          f"of {msg.point_step}; the bag is corrupt")
    if msg.row_step and msg.height > 1 and msg.row_step != msg.width * msg.point_step:
        rows = data[:msg.row_step * msg.height].reshape(msg.height, msg.row_step)
        data = rows[:, :msg.width * msg.point_step].ravel()
    return np.frombuffer(data[:n * msg.point_step].tobytes(), dtype=dtype)


def cloud2_scan(msg, path) -> Scan:
    """A PointCloud2 as a :class:`Scan`: NaN points dropped; a time field relative to the
    header stamp (velodyne_pointcloud ``time`` in s, ouster ``t`` in ns) or absolute."""
    a = cloud2_array(msg, path)
    if len(a) == 0:
        return Scan(_stamp(msg.header), np.zeros((0, 3)), np.zeros(0, np.float32))
    xyz = np.column_stack([a["x"], a["y"], a["z"]]).astype(np.float64)
    ok = np.isfinite(xyz).all(axis=1) & (np.abs(xyz).sum(axis=1) > 0)
    stamp = _stamp(msg.header)
    names = a.dtype.names
    inten = next((a[n] for n in ("intensity", "reflectivity", "i") if n in names),
                 np.zeros(len(a)))
    ring = next((a[n] for n in ("ring", "channel", "laser_id") if n in names), None)
    time_s = None
    for name in TIME_FIELDS:
        if name in names:
            t = a[name].astype(np.float64)
            if a.dtype[name].kind in "ui" and a.dtype[name].itemsize >= 4 and t.max() > 1e3:
                t = t * 1e-9  # integer nanoseconds (Ouster ``t``)
            time_s = t if np.nanmedian(np.abs(t)) > 1e6 else stamp + t
            break
    scan = Scan(stamp, xyz, inten.astype(np.float32), time_s,
                None if ring is None else ring.astype(np.uint16))
    return scan.select(ok)


class RosbagSource(ScanSource):
    """Scans from one point-cloud topic of a ROS 1 or ROS 2 bag."""

    format_name = "ROS bag"

    def __init__(self, path, *, topic: str | None = None, model: str | None = None):
        super().__init__(path)
        highlevel = require("rosbags.highlevel", "scans")
        self._store = typestore()
        self._model = model
        try:
            with highlevel.AnyReader([self.path], default_typestore=self._store) as reader:
                self.topics = {c.topic: c.msgtype for c in reader.connections}
                counts = {}
                for c in reader.connections:
                    counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        except Exception as exc:  # rosbags raises its own reader errors
            raise FormatError(f"{self.path}: cannot read the bag ({exc}); give a ROS 1 .bag or "
                              "a ROS 2 bag folder") from None
        listing = ", ".join(f"{t} ({m})" for t, m in sorted(self.topics.items())) or "none"
        clouds = [t for t, m in self.topics.items() if m in POINTS]
        if topic is not None:
            if topic not in self.topics:
                raise InputError(f"{self.path}: no topic {topic!r}; the bag has: {listing}")
            if self.topics[topic] not in POINTS:
                raise InputError(f"{self.path}: topic {topic} is {self.topics[topic]}, not "
                                 "PointCloud2 or VelodyneScan; the bag has: " + listing)
        elif not clouds:
            raise InputError(f"{self.path}: no point-cloud topic (PointCloud2 or VelodyneScan); "
                             f"the bag has: {listing}")
        elif len(clouds) > 1:
            raise InputError(f"{self.path}: several point-cloud topics ({', '.join(clouds)}); "
                             "choose one with --topic")
        self.topic = topic or clouds[0]
        self.messages = counts[self.topic]
        self.sensor = "Velodyne" if self.topics[self.topic].endswith("VelodyneScan") else \
            "PointCloud2"

    def _reader(self):
        highlevel = require("rosbags.highlevel", "scans")
        return highlevel.AnyReader([self.path], default_typestore=self._store)

    def __iter__(self) -> Iterator[Scan]:
        velodyne = self.topics[self.topic].endswith("VelodyneScan")
        decoder = None
        with self._reader() as reader:
            conns = [c for c in reader.connections if c.topic == self.topic]
            for conn, _, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                if not velodyne:
                    yield cloud2_scan(msg, self.path)
                    continue
                if not msg.packets:
                    continue
                vd = vel.decoder_module()
                if decoder is None:
                    model = vel.model_of(bytes(msg.packets[0].data), self.path, self._model)
                    self.sensor = model.name
                    decoder = vd.ScanDecoder(vd.Config(model=model))
                packets = vd.PacketVector()
                for p in msg.packets:
                    packets.append(vd.VelodynePacket(_stamp(p), p.data))
                stamp, points = decoder.decode(packets, True)
                yield vel.to_scan(stamp, points)

    def track(self) -> Track | None:
        """Positions from the bag's first NavSatFix topic (projected to its UTM zone), else
        its first Odometry topic (in the odometry's own frame)."""
        fixes = [t for t, m in self.topics.items() if m == "sensor_msgs/msg/NavSatFix"]
        odoms = [t for t, m in self.topics.items() if m == "nav_msgs/msg/Odometry"]
        if not fixes and not odoms:
            return None
        topic = (fixes or odoms)[0]
        rows = []
        with self._reader() as reader:
            conns = [c for c in reader.connections if c.topic == topic]
            for conn, _, raw in reader.messages(connections=conns):
                m = reader.deserialize(raw, conn.msgtype)
                if fixes:
                    if m.status.status >= 0 and np.isfinite(m.latitude):
                        rows.append((_stamp(m.header), m.longitude, m.latitude, m.altitude))
                else:
                    p = m.pose.pose.position
                    rows.append((_stamp(m.header), p.x, p.y, p.z))
        if not rows:
            return None
        a = np.asarray(rows, dtype=np.float64)
        if not fixes:
            return Track(a[:, 0], a[:, 1:4], None, f"{self.path}:{topic}")
        return geographic_track(a[:, 0], a[:, 1], a[:, 2], a[:, 3], f"{self.path}:{topic}")


    def imu(self) -> Imu | None:
        """Angular rates and specific forces of the bag's first ``sensor_msgs/Imu`` topic
        (header stamps); None without one. Messages whose rate or force is unknown
        (covariance[0] = -1, as sensor_msgs documents) are skipped."""
        topics = sorted(t for t, m in self.topics.items() if m == "sensor_msgs/msg/Imu")
        if not topics:
            return None
        rows = []
        with self._reader() as reader:
            conns = [c for c in reader.connections if c.topic == topics[0]]
            for conn, _, raw in reader.messages(connections=conns):
                m = reader.deserialize(raw, conn.msgtype)
                if m.angular_velocity_covariance[0] == -1 or \
                        m.linear_acceleration_covariance[0] == -1:
                    continue
                w, a = m.angular_velocity, m.linear_acceleration
                rows.append((_stamp(m.header), w.x, w.y, w.z, a.x, a.y, a.z))
        if len(rows) < 2:
            return None
        r = np.asarray(rows, dtype=np.float64)
        r = r[np.argsort(r[:, 0], kind="stable")]
        return Imu(r[:, 0], r[:, 1:4], r[:, 4:7], f"{self.path}:{topics[0]}")


def geographic_track(time_s, lon, lat, height, source: str) -> Track:
    """Longitude/latitude/height (WGS 84) projected into the UTM zone of their centre."""
    info = query_utm_crs_info(datum_name="WGS 84", area_of_interest=AreaOfInterest(
        float(np.min(lon)), float(np.min(lat)), float(np.max(lon)), float(np.max(lat))))
    crs = CRS.from_epsg(info[0].code)
    x, y = Transformer.from_crs("EPSG:4326", crs, always_xy=True).transform(lon, lat)
    return Track(np.asarray(time_s), np.column_stack([x, y, height]), crs, source)
