# SPDX-License-Identifier: BSD-3-Clause
"""Station windows: points bucketed by station so each window is processed alone.

Points arrive in file order; :class:`WindowStore` sorts them into windows of
``window_m`` of station. Up to ``memory_points`` points are held in memory;
beyond that the largest buffers are appended to one file per window in a
scratch folder. Reading a window back gives all its points, so per-window work
(the grid, and its exact medians) needs the memory of one window only, and
windows are independent units that can be spread over workers.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

#: The record kept per point.
RECORD = np.dtype([("s", "f8"), ("t", "f4"), ("z", "f8"), ("intensity", "f4"),
                   ("red", "u2"), ("green", "u2"), ("blue", "u2"), ("pass", "i2")])


class WindowStore:
    """Bucket road-frame points by station window, spilling to ``scratch`` when large."""

    def __init__(self, *, window_m: float, scratch, memory_points: int = 20_000_000):
        self.window_m = float(window_m)
        self.scratch = Path(scratch)
        self.memory_points = int(memory_points)
        self._mem: dict[int, list[np.ndarray]] = {}
        self._mem_count: dict[int, int] = {}
        self._disk: dict[int, int] = {}
        self.held = 0
        self.total = 0
        self.spilled = 0

    def add(self, records: np.ndarray) -> None:
        """Add points given as a :data:`RECORD` array."""
        if len(records) == 0:
            return
        win = np.floor(records["s"] / self.window_m).astype(np.int64)
        order = np.argsort(win, kind="stable")
        win_sorted = win[order]
        keys, starts = np.unique(win_sorted, return_index=True)
        ends = np.append(starts[1:], len(win_sorted))
        for k, a, b in zip(keys.tolist(), starts, ends):
            part = records[order[a:b]]
            self._mem.setdefault(k, []).append(part)
            self._mem_count[k] = self._mem_count.get(k, 0) + len(part)
        self.held += len(records)
        self.total += len(records)
        while self.held > self.memory_points:
            self._spill(max(self._mem_count, key=self._mem_count.get))

    def _spill(self, k: int) -> None:
        self.scratch.mkdir(parents=True, exist_ok=True)
        with open(self.scratch / f"window_{k}.bin", "ab") as fh:
            for part in self._mem.pop(k):
                part.tofile(fh)
        n = self._mem_count.pop(k)
        self._disk[k] = self._disk.get(k, 0) + n
        self.held -= n
        self.spilled += n

    @property
    def window_keys(self) -> list[int]:
        return sorted(set(self._mem) | set(self._disk))

    def windows(self) -> Iterator[tuple[int, np.ndarray]]:
        """(window number, its records) in station order; each is released once yielded."""
        for k in self.window_keys:
            parts = []
            if k in self._disk:
                f = self.scratch / f"window_{k}.bin"
                parts.append(np.fromfile(f, dtype=RECORD))
                os.unlink(f)
            parts.extend(self._mem.pop(k, []))
            self.held -= self._mem_count.pop(k, 0)
            yield k, (np.concatenate(parts) if len(parts) > 1 else parts[0])
