# SPDX-License-Identifier: BSD-3-Clause
"""LAS/LAZ output of points with their road-frame coordinates as extra dimensions."""

from __future__ import annotations

import laspy
import numpy as np

from roadmetry.io.base import PointChunk

#: Attributes copied into standard LAS dimensions of point format 7 (or 6 without colour);
#: ``scan_angle`` (degrees) too, in the format's 0.006 degree units.
STANDARD = ("intensity", "return_number", "number_of_returns", "classification",
            "scan_direction_flag", "edge_of_flight_line", "synthetic", "key_point", "withheld",
            "user_data", "point_source_id", "gps_time", "red", "green", "blue")
#: The road-frame dimensions added, with their descriptions.
FRAME_DIMS = {"station_m": "station along the path (m)",
              "offset_m": "offset, left positive (m)"}  # LAS allows 32 bytes


class FrameLasWriter:
    """Write points (in the input's own units again) with station and offset, chunk by chunk."""

    def __init__(self, path, *, crs=None, xy_unit_m: float = 1.0, z_unit_m: float = 1.0,
                 has_rgb: bool = False, extra: dict[str, np.dtype] | None = None,
                 scale: float = 0.001, offsets=(0.0, 0.0, 0.0), compress: bool | None = None):
        header = laspy.LasHeader(point_format=7 if has_rgb else 6, version="1.4")
        header.scales = np.array([scale / xy_unit_m, scale / xy_unit_m, scale / z_unit_m])
        header.offsets = np.asarray(offsets, dtype=np.float64)
        self.extra = {k: np.dtype(v) for k, v in (extra or {}).items()}
        params = [laspy.ExtraBytesParams(name=k, type=v) for k, v in self.extra.items()]
        params += [laspy.ExtraBytesParams(name=k, type=np.float64, description=d)
                   for k, d in FRAME_DIMS.items()]
        header.add_extra_dims(params)
        if crs is not None:
            header.add_crs(crs)
        self.header = header
        self.xy_unit_m, self.z_unit_m = xy_unit_m, z_unit_m
        if compress is None:
            compress = str(path).lower().endswith(".laz")
        self._writer = laspy.open(path, mode="w", header=header, do_compress=compress)

    def write(self, chunk: PointChunk, station_m: np.ndarray, offset_m: np.ndarray):
        rec = laspy.ScaleAwarePointRecord.zeros(len(chunk), header=self.header)
        rec.x = chunk.x / self.xy_unit_m
        rec.y = chunk.y / self.xy_unit_m
        rec.z = chunk.z / self.z_unit_m
        names = set(rec.point_format.dimension_names)
        for name in STANDARD:
            if name in chunk.attrs and name in names:
                rec[name] = chunk.attrs[name]
        if "scan_angle" in chunk.attrs:
            rec["scan_angle"] = np.round(chunk.attrs["scan_angle"] / 0.006).astype(np.int16)
        for name, dtype in self.extra.items():
            if name in chunk.attrs:
                rec[name] = chunk.attrs[name].astype(dtype)
        rec["station_m"] = station_m
        rec["offset_m"] = offset_m
        self._writer.write_points(rec)

    def close(self):
        self._writer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
