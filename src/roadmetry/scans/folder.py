# SPDX-License-Identifier: BSD-3-Clause
"""A folder of scans, one file per revolution in name order: KITTI ``.bin`` (float32 x, y, z,
intensity), PCD or PLY (read by :mod:`roadmetry.io`, with ``time``/``ring`` fields where
they have them). Scan times come from the points' absolute times, else a KITTI
``times.txt`` beside the scans (one line per scan), else the scan rate; a point time field
within +-1 s counts as relative to its scan's time."""

from __future__ import annotations

import re
from collections.abc import Iterator

import numpy as np

from roadmetry.errors import FormatError, InputError
from roadmetry.io import iter_points, open_cloud
from roadmetry.io.base import PointChunk
from roadmetry.scans.base import Scan, ScanSource

SUFFIXES = (".bin", ".pcd", ".ply")


def _natural(name: str):
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", name)]


class ScanFolder(ScanSource):
    """Scans from the files of one folder."""

    format_name = "scan folder"

    def __init__(self, path, *, rate_hz: float = 10.0):
        super().__init__(path)
        files = [p for p in self.path.iterdir() if p.suffix.lower() in SUFFIXES]
        if not files:
            raise InputError(f"{self.path}: no .bin, .pcd or .ply scans in the folder; give a "
                             "folder of scans, a bag or a pcap")
        kinds = {p.suffix.lower() for p in files}
        if len(kinds) > 1:
            raise InputError(f"{self.path}: scans of several formats ({', '.join(sorted(kinds))})"
                             "; keep one format per folder")
        self.files = sorted(files, key=lambda p: _natural(p.name))
        self.rate_hz = rate_hz
        self.times = None
        times = self.path / "times.txt"
        if times.exists():
            t = np.loadtxt(times, ndmin=1)
            if len(t) != len(self.files):
                raise InputError(f"{times}: {len(t)} times for {len(self.files)} scans; give one "
                                 "line per scan")
            self.times = t
        self.sensor = "scan files"

    def __len__(self) -> int:
        return len(self.files)

    def __iter__(self) -> Iterator[Scan]:
        for k, f in enumerate(self.files):
            yield self.read(k, f)

    def read(self, k: int, f) -> Scan:
        stamp = float(self.times[k]) if self.times is not None else k / self.rate_hz
        if f.suffix.lower() == ".bin":
            raw = np.fromfile(f, dtype=np.float32)
            if raw.size % 4:
                raise FormatError(f"{f}: {raw.size * 4} bytes is not a KITTI scan (float32 x, "
                                  "y, z, intensity per point); the file is cut short")
            raw = raw.reshape(-1, 4)
            return Scan(stamp, raw[:, :3].astype(np.float64), raw[:, 3].copy())
        reader = open_cloud(f)
        pts = PointChunk.concatenate(list(iter_points(reader)))
        a = pts.attrs
        time_s = a.get("time", a.get("gps_time"))
        if time_s is not None and len(time_s):
            time_s = np.asarray(time_s, dtype=np.float64)
            if np.nanmax(np.abs(time_s)) < 1.0:
                time_s = stamp + time_s  # relative to the scan's time (within a revolution)
            else:
                stamp = float(np.nanmin(time_s))
        ring = a.get("ring")
        label = a.get("label", a.get("classification"))
        inten = a.get("intensity", np.zeros(len(pts)))
        return Scan(stamp, np.column_stack([pts.x, pts.y, pts.z]),
                    np.asarray(inten, dtype=np.float32), time_s,
                    None if ring is None else np.asarray(ring, dtype=np.uint16),
                    None if label is None else np.asarray(label))
