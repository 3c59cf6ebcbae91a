# SPDX-License-Identifier: BSD-3-Clause
"""pcap captures: Velodyne (``velodyne-decoder``) and Ouster with its metadata JSON
(``ouster-sdk``). The capture is checked whole before decoding: a truncated last record or
packets of neither kind are refused with what was found."""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from roadmetry.errors import FormatError, InputError, require
from roadmetry.scans import velodyne as vel
from roadmetry.scans.base import Scan, ScanSource

_MAGIC = {b"\xd4\xc3\xb2\xa1": "<", b"\xa1\xb2\xc3\xd4": ">", b"\x4d\x3c\xb2\xa1": "<",
          b"\xa1\xb2\x3c\x4d": ">"}


def udp_payloads(path, *, limit: int | None = None) -> Iterator[tuple[float, bytes]]:
    """(time, UDP payload) of the capture's packets (classic libpcap, Ethernet or raw IP);
    a record cut short raises :class:`FormatError` naming where."""
    path = Path(path)
    with open(path, "rb") as fh:
        head = fh.read(24)
        if len(head) < 24 or head[:4] not in _MAGIC:
            if head[:4] == b"\x0a\x0d\x0d\x0a":
                raise FormatError(f"{path}: a pcapng capture; convert it to pcap (editcap -F "
                                  "pcap in.pcapng out.pcap)")
            raise FormatError(f"{path}: not a pcap capture (no libpcap header)")
        order = _MAGIC[head[:4]]
        nano = head[:4] in (b"\x4d\x3c\xb2\xa1", b"\xa1\xb2\x3c\x4d")
        link = struct.unpack(order + "I", head[20:24])[0]
        n = 0
        while limit is None or n < limit:
            rec = fh.read(16)
            if not rec:
                return
            if len(rec) < 16:
                raise FormatError(f"{path}: truncated after {n} packets (a record header cut "
                                  "short); the capture is incomplete, record it again or cut it "
                                  "at the last whole packet")
            sec, frac, caplen, _ = struct.unpack(order + "IIII", rec)
            data = fh.read(caplen)
            if len(data) < caplen:
                raise FormatError(f"{path}: truncated after {n} packets (packet {n + 1} has "
                                  f"{len(data)} of {caplen} bytes); the capture is incomplete, "
                                  "record it again or cut it at the last whole packet")
            n += 1
            payload = _udp(data, link)
            if payload is not None:
                yield sec + frac * (1e-9 if nano else 1e-6), payload


def _udp(frame: bytes, link: int) -> bytes | None:
    off = 0
    if link == 1:  # Ethernet, with VLAN tags
        off = 14
        ethertype = struct.unpack(">H", frame[12:14])[0]
        while ethertype == 0x8100 and len(frame) >= off + 4:
            ethertype = struct.unpack(">H", frame[off + 2:off + 4])[0]
            off += 4
        if ethertype != 0x0800:
            return None
    elif link == 113:  # Linux cooked capture
        off = 16
    elif link not in (101, 228):  # raw IPv4
        return None
    if len(frame) < off + 20 or frame[off] >> 4 != 4 or frame[off + 9] != 17:
        return None
    ihl = (frame[off] & 0x0F) * 4
    return frame[off + ihl + 8:]


def open_pcap(path, *, meta=None, model: str | None = None) -> ScanSource:
    """A Velodyne or Ouster source, by the capture's packet sizes and ``meta``."""
    path = Path(path)
    sizes: dict[int, int] = {}
    for _, p in udp_payloads(path):  # the whole capture: truncation shows here
        sizes[len(p)] = sizes.get(len(p), 0) + 1
    if not sizes:
        raise FormatError(f"{path}: no UDP packets in the capture; give a LiDAR capture")
    if sizes.get(vel.PACKET_BYTES, 0) > 0 and meta is None:
        return VelodynePcapSource(path, model=model)
    meta = Path(meta) if meta is not None else _metadata_beside(path)
    if meta is not None:
        return OusterPcapSource(path, meta)
    found = ", ".join(f"{n} x {s} B" for s, n in sorted(sizes.items(), key=lambda kv: -kv[1]))
    raise FormatError(f"{path}: unknown packet format ({found}); Velodyne data packets are "
                      f"{vel.PACKET_BYTES} B, an Ouster capture needs its metadata (--meta "
                      "sensor.json)")


def _metadata_beside(path: Path):
    jsons = sorted(path.parent.glob("*.json"))
    named = [j for j in jsons if path.stem.startswith(j.stem)]
    if named:
        return max(named, key=lambda j: len(j.stem))
    return jsons[0] if len(jsons) == 1 else None


class VelodynePcapSource(ScanSource):
    """A Velodyne capture, one scan per revolution (velodyne-decoder's stream decoder)."""

    format_name = "Velodyne pcap"

    def __init__(self, path, *, model: str | None = None):
        super().__init__(path)
        first = next((p for _, p in udp_payloads(self.path) if len(p) == vel.PACKET_BYTES))
        self.model = vel.model_of(first, self.path, model)
        self.sensor = self.model.name

    def __iter__(self) -> Iterator[Scan]:
        vd = vel.decoder_module()
        decoder = vd.StreamDecoder(vd.Config(model=self.model))
        for stamp, payload in udp_payloads(self.path):
            if len(payload) != vel.PACKET_BYTES:
                continue  # position (GPS) packets
            out = decoder.decode(stamp, payload, True)
            if out is not None:
                yield vel.to_scan(*out)
        out = decoder.finish(True)
        if out is not None:
            yield vel.to_scan(*out)


class OusterPcapSource(ScanSource):
    """An Ouster capture with its sensor metadata: one scan per frame, the points from the
    metadata's beam intrinsics (ouster-sdk's XYZ look-up table, sensor frame), intensity the
    calibrated reflectivity, time per column, ring = beam row."""

    format_name = "Ouster pcap"

    def __init__(self, path, meta):
        super().__init__(path)
        self.meta = Path(meta)
        if not self.meta.exists():
            raise InputError(f"{self.meta}: no such metadata file; give the sensor's JSON "
                             "with --meta")
        require("ouster.sdk", "scans")
        self.sensor = self._info().prod_line

    def _source(self):
        from ouster.sdk import open_source

        try:
            return open_source(str(self.path), meta=[str(self.meta)])
        except Exception as exc:  # ouster-sdk raises plain RuntimeErrors
            raise FormatError(f"{self.path}: ouster-sdk cannot open the capture with "
                              f"{self.meta.name} ({exc}); check that the metadata belongs to "
                              "this sensor") from None

    def _info(self):
        src = self._source()
        try:
            return src.sensor_info[0]
        finally:
            src.close()

    def __iter__(self) -> Iterator[Scan]:
        from ouster.sdk import core

        src = self._source()
        try:
            info = src.sensor_info[0]
            lut = core.XYZLut(info)
            for frames in src:
                frame = frames[0] if not hasattr(frames, "w") else frames
                if frame is None:
                    continue
                rng = frame.field(core.ChanField.RANGE)
                xyz = lut(rng).reshape(-1, 3)
                ok = rng.ravel() > 0
                h, w = rng.shape
                t = np.broadcast_to(frame.timestamp.astype(np.float64)[None, :] * 1e-9,
                                    (h, w)).ravel()
                ring = np.broadcast_to(np.arange(h, dtype=np.uint16)[:, None], (h, w)).ravel()
                inten = frame.field(core.ChanField.REFLECTIVITY).ravel().astype(np.float32)
                stamp = float(t[ok].min()) if ok.any() else float(t.min())
                yield Scan(stamp, xyz[ok].astype(np.float64), inten[ok], t[ok], ring[ok])
        finally:
            src.close()
