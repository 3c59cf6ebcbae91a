# SPDX-License-Identifier: BSD-3-Clause
"""One LiDAR revolution in its sensor's frame, and the interface every scan source keeps."""

from __future__ import annotations

import abc
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class Scan:
    """A sensor revolution: points in the sensor's frame (m; x forward, y left, z up as the
    sensor defines them), with the time of each point where the source has it.

    ``stamp_s`` is the scan's time on the source's clock (s); ``time_s`` the absolute time of
    every point (for deskewing) or None; ``ring`` the laser (row) of every point or None;
    ``label`` a per-point class where the source knows it (simulated scans) or None.
    """

    stamp_s: float
    xyz: np.ndarray
    intensity: np.ndarray
    time_s: np.ndarray | None = field(default=None, repr=False)
    ring: np.ndarray | None = field(default=None, repr=False)
    label: np.ndarray | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return int(self.xyz.shape[0])

    @property
    def range_m(self) -> np.ndarray:
        return np.sqrt((self.xyz.astype(np.float64) ** 2).sum(axis=1))

    def select(self, index) -> "Scan":
        def take(a):
            return None if a is None else a[index]

        return Scan(self.stamp_s, self.xyz[index], self.intensity[index], take(self.time_s),
                    take(self.ring), take(self.label))


@dataclass(frozen=True)
class Track:
    """Aiding positions of the vehicle (GNSS antenna, INS or a pose file): time (s) and
    x, y, z in ``crs`` (metres), or in a local frame when ``crs`` is None."""

    time_s: np.ndarray
    xyz: np.ndarray
    crs: object | None = None
    source: str = ""

    def __len__(self) -> int:
        return int(self.time_s.shape[0])


@dataclass(frozen=True)
class Imu:
    """Inertial samples: time (s), angular rate (rad/s) and specific force (m/s2, gravity
    included: about +9.8 up at rest), both in the IMU's own axes."""

    time_s: np.ndarray
    gyro_rad_s: np.ndarray
    accel_m_s2: np.ndarray
    source: str = ""

    def __len__(self) -> int:
        return int(self.time_s.shape[0])


class ScanSource(abc.ABC):
    """A recording of scans. Iterating yields :class:`Scan` objects in time order."""

    #: what the source is, for messages and the survey's metadata
    format_name: str = ""

    def __init__(self, path):
        self.path = Path(path)
        self.sensor = "unknown"

    @abc.abstractmethod
    def __iter__(self) -> Iterator[Scan]:
        """The scans, one revolution each."""

    def track(self) -> Track | None:
        """GNSS or odometry positions recorded beside the scans (None: none)."""
        return None

    def imu(self) -> Imu | None:
        """Inertial samples recorded beside the scans (None: none)."""
        return None

    def describe(self) -> dict:
        return {"path": str(self.path), "format": self.format_name, "sensor": self.sensor}


def track_at(track: Track, t: np.ndarray, *, max_gap_s: float = 1.0):
    """The track's positions at times ``t`` (linear), NaN where no fix lies within
    ``max_gap_s``."""
    order = np.argsort(track.time_s)
    tt, xyz = track.time_s[order], track.xyz[order]
    out = np.column_stack([np.interp(t, tt, xyz[:, k]) for k in range(3)])
    j = np.clip(np.searchsorted(tt, t), 1, len(tt) - 1)
    near = np.minimum(np.abs(tt[j] - t), np.abs(tt[j - 1] - t))
    out[(near > max_gap_s) | (t < tt[0] - max_gap_s) | (t > tt[-1] + max_gap_s)] = np.nan
    return out
