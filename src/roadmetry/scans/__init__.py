# SPDX-License-Identifier: BSD-3-Clause
"""Raw LiDAR scans: ROS 1 and ROS 2 bags (PointCloud2 or Velodyne packets), Velodyne and
Ouster pcap captures, and folders of KITTI ``.bin``, PCD or PLY scans.

:func:`open_scans` picks the source by what ``path`` is; every source yields
:class:`~roadmetry.scans.base.Scan` objects (one revolution, sensor frame, per-point time
where the recording has it) and may carry a GNSS/odometry :class:`~roadmetry.scans.base.Track`
and inertial samples (:class:`~roadmetry.scans.base.Imu`).
"""

from __future__ import annotations

from pathlib import Path

from roadmetry.errors import FormatError, InputError
from roadmetry.scans.base import Imu, Scan, ScanSource, Track
from roadmetry.scans.folder import ScanFolder
from roadmetry.scans.pcap import open_pcap
from roadmetry.scans.rosbag import RosbagSource

__all__ = ["Imu", "Scan", "ScanSource", "Track", "open_scans", "is_scan_input"]

BAG_SUFFIXES = (".bag", ".db3", ".mcap")
PCAP_SUFFIXES = (".pcap", ".pcapng")


def is_scan_input(path) -> bool:
    """True for what :func:`open_scans` reads (a bag, a pcap or a folder of scans) rather
    than a mapped point cloud."""
    path = Path(path)
    if path.is_dir():
        return True
    return path.suffix.lower() in BAG_SUFFIXES + PCAP_SUFFIXES


def open_scans(path, *, topic: str | None = None, meta=None, model: str | None = None,
               rate_hz: float = 10.0) -> ScanSource:
    """The scan source for ``path``.

    Parameters
    ----------
    path : path-like
        A ROS 1 ``.bag``, a ROS 2 bag folder (``metadata.yaml`` and ``.db3``/``.mcap``), a
        Velodyne or Ouster ``.pcap``, or a folder of ``.bin``/``.pcd``/``.ply`` scans.
    topic : str, optional
        The bag's point-cloud topic when it has several.
    meta : path-like, optional
        Ouster sensor metadata (JSON); default: the ``.json`` beside the pcap.
    model : str, optional
        Velodyne model (``VLP16``, ``HDL32E``, ``VLP32C``, ...); default: read from the packets.
    rate_hz : float
        Scan rate, for folders of scans without times.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file or folder; check the scan input")
    if path.is_dir() and (path / "metadata.yaml").exists() or path.suffix.lower() in BAG_SUFFIXES:
        return RosbagSource(path, topic=topic, model=model)
    if path.suffix.lower() in PCAP_SUFFIXES:
        return open_pcap(path, meta=meta, model=model)
    if path.is_dir():
        return ScanFolder(path, rate_hz=rate_hz)
    raise FormatError(f"{path}: not a scan recording; give a ROS bag, a ROS 2 bag folder, a "
                      "Velodyne/Ouster .pcap or a folder of .bin/.pcd/.ply scans")
