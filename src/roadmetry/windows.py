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
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numba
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

    def add_points(self, s, t, z, *, intensity=None, red=None, green=None, blue=None,
                   passes=None) -> None:
        """Add points as arrays; they are written into :data:`RECORD` rows window by window."""
        n = len(s)
        if n == 0:
            return
        s = np.ascontiguousarray(s, dtype=np.float64)
        first = int(np.floor(s.min() / self.window_m))
        count = int(np.floor(s.max() / self.window_m)) - first + 1
        order, starts = _counting_order(s, self.window_m, first, count)
        no_f, no_u, no_i = np.empty(0, np.float64), np.empty(0, np.uint16), np.empty(0, np.int32)

        def col(values, empty, dtype):
            return empty if values is None else np.ascontiguousarray(values, dtype=dtype)

        columns = (s, np.ascontiguousarray(t, dtype=np.float64),
                   np.ascontiguousarray(z, dtype=np.float64), col(intensity, no_f, np.float64),
                   col(red, no_u, np.uint16), col(green, no_u, np.uint16),
                   col(blue, no_u, np.uint16), col(passes, no_i, np.int32))
        # Each window's rows get an array of their own, so spilling one frees its memory.
        for j in range(count):
            a, b = starts[j], starts[j + 1]
            if b > a:
                rec = np.empty(b - a, dtype=RECORD)
                _gather(order[a:b], *columns, rec["s"], rec["t"], rec["z"], rec["intensity"],
                        rec["red"], rec["green"], rec["blue"], rec["pass"])
                self._hold(first + j, rec)

    def add(self, records: np.ndarray) -> None:
        """Add points given as a :data:`RECORD` array."""
        if len(records) == 0:
            return
        s = np.ascontiguousarray(records["s"])
        first = int(np.floor(s.min() / self.window_m))
        count = int(np.floor(s.max() / self.window_m)) - first + 1
        order, starts = _counting_order(s, self.window_m, first, count)
        for j in range(count):
            if starts[j + 1] > starts[j]:
                self._hold(first + j, records[order[starts[j]:starts[j + 1]]])

    def _hold(self, k: int, part: np.ndarray) -> None:
        self._mem.setdefault(k, []).append(part)
        self._mem_count[k] = self._mem_count.get(k, 0) + len(part)
        self.held += len(part)
        self.total += len(part)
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


@numba.njit(cache=True)
def _counting_order(s, window_m, first, count):
    """Stable order of points by station window (first..first+count-1) and each window's start."""
    n = s.shape[0]
    win = np.empty(n, dtype=np.int64)
    starts = np.zeros(count + 1, dtype=np.int64)
    for p in range(n):
        w = min(max(int(np.floor(s[p] / window_m)) - first, 0), count - 1)
        win[p] = w
        starts[w + 1] += 1
    for j in range(count):
        starts[j + 1] += starts[j]
    fill = starts[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for p in range(n):
        order[fill[win[p]]] = p
        fill[win[p]] += 1
    return order, starts


@numba.njit(cache=True, parallel=True, nogil=True)
def _gather(order, s, t, z, inten, red, green, blue, passes, os_, ot, oz, oi, orr, og, ob, op):
    # One pass writing every field of the records in window order (empty inputs: defaults).
    for k in numba.prange(order.shape[0]):
        p = order[k]
        os_[k] = s[p]
        ot[k] = t[p]
        oz[k] = z[p]
        oi[k] = inten[p] if inten.shape[0] else np.nan
        orr[k] = red[p] if red.shape[0] else 0
        og[k] = green[p] if green.shape[0] else 0
        ob[k] = blue[p] if blue.shape[0] else 0
        op[k] = passes[p] if passes.shape[0] else 0


def map_windows(fn: Callable, windows: Iterable, *, workers: int = 1) -> Iterator:
    """``fn`` over windows on ``workers`` threads, results in order, at most ``workers``
    windows in memory beyond the one being consumed (the kernels release the GIL)."""
    if workers <= 1:
        for item in windows:
            yield fn(item)
        return
    with ThreadPoolExecutor(max_workers=workers) as pool:
        pending: deque = deque()
        for item in windows:
            pending.append(pool.submit(fn, item))
            if len(pending) >= workers:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()
