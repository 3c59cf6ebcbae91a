# SPDX-License-Identifier: BSD-3-Clause
"""Velodyne packets to points with ``velodyne-decoder``: the model from the packets' factory
byte, the decoder's calibration (the manual's per-laser vertical offsets included)."""

from __future__ import annotations

import numpy as np

from roadmetry.errors import FormatError, require
from roadmetry.scans.base import Scan

#: The product id byte (the packet's last byte) of each model velodyne-decoder knows.
PRODUCT_IDS = {0x21: "HDL32E", 0x22: "VLP16", 0x24: "PuckHiRes", 0x28: "VLP32C",
               0x31: "AlphaPrime", 0xA1: "VLS128"}
PACKET_BYTES = 1206


def decoder_module():
    return require("velodyne_decoder", "scans")


def model_of(packet: bytes, path, given: str | None = None):
    """The velodyne-decoder model: ``given`` by name, else from the packet's product byte."""
    vd = decoder_module()
    names = vd.Model.__members__
    if given is not None:
        key = given.replace("-", "").replace("_", "").upper()
        for name in names:
            if name.upper() == key:
                return names[name]
        raise FormatError(f"{path}: unknown Velodyne model {given!r}; use one of "
                          f"{', '.join(names)}")
    if len(packet) != PACKET_BYTES:
        raise FormatError(f"{path}: a {len(packet)}-byte packet is not a Velodyne data packet "
                          f"({PACKET_BYTES} bytes); check the topic or the capture")
    name = PRODUCT_IDS.get(packet[-1])
    if name is None:
        raise FormatError(f"{path}: unknown Velodyne product id 0x{packet[-1]:02x} in the "
                          "packets; give the model (--model VLP16, HDL32E, ...)")
    return names[name]


def to_scan(stamp, points) -> Scan:
    """A decoded cloud (velodyne-decoder's PCL structs) as a :class:`Scan`: per-point time
    is the host stamp of the scan plus the decoder's relative ``time``."""
    t0 = float(stamp.host)
    xyz = np.column_stack([points["x"], points["y"], points["z"]]).astype(np.float64)
    time_s = t0 + points["time"].astype(np.float64)
    return Scan(float(time_s.min()) if len(time_s) else t0, xyz,
                points["intensity"].astype(np.float32), time_s,
                points["ring"].astype(np.uint16))
