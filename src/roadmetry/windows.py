# SPDX-License-Identifier: BSD-3-Clause
"""Station windows: points bucketed by station so each window is processed alone.

Points arrive in file order; :class:`WindowStore` sorts them into windows of
``window_m`` of station. Up to ``memory_points`` points are held in memory;
beyond that the largest windows are appended to one file per window in a
scratch folder. Reading a window back gives all its points, so per-window work
(the grid, and its exact medians) needs the memory of one window only, and
windows are independent units that can be spread over workers.

Rows are kept compactly: station in float64, offset in float32 (1 um at 10 m),
height in float32 relative to the first chunk's median height (under 1 um within
+-8 m of it), and only the attributes the points carry.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numba
import numpy as np

#: The optional attributes and their stored types.
ATTRIBUTES = {"intensity": "f4", "red": "u2", "green": "u2", "blue": "u2", "pass": "i4"}


class WindowStore:
    """Bucket road-frame points by station window, spilling to ``scratch`` when large."""

    def __init__(self, *, window_m: float, scratch, memory_points: int = 20_000_000):
        self.window_m = float(window_m)
        self.scratch = Path(scratch)
        self.memory_points = int(memory_points)
        self.dtype: np.dtype | None = None
        self.z_ref_m = 0.0
        self._mem: dict[int, list[np.ndarray]] = {}
        self._mem_count: dict[int, int] = {}
        self._disk: dict[int, int] = {}
        self.held = 0
        self.total = 0
        self.spilled = 0

    def add_points(self, s, t, z, **attrs) -> None:
        """Add points: station, offset, height (m) and the attributes of :data:`ATTRIBUTES`.

        The first call fixes which attributes are kept (``None`` ones are not).
        """
        n = len(s)
        if n == 0:
            return
        given = {k: v for k, v in attrs.items() if v is not None}
        if self.dtype is None:
            unknown = set(given) - set(ATTRIBUTES)
            if unknown:
                raise ValueError(f"unknown window attributes {sorted(unknown)}")
            self.dtype = np.dtype([("s", "f8"), ("t", "f4"), ("z", "f4")]
                                  + [(k, ATTRIBUTES[k]) for k in ATTRIBUTES if k in given])
            self.z_ref_m = float(np.round(np.median(z), 1))
        s = np.ascontiguousarray(s, dtype=np.float64)
        first = int(np.floor(s.min() / self.window_m))
        count = int(np.floor(s.max() / self.window_m)) - first + 1
        order, starts = _counting_order(s, self.window_m, first, count)
        names = self.dtype.names
        inputs = [s, np.ascontiguousarray(t), np.ascontiguousarray(z)]
        for name in names[3:]:
            if name not in given:
                raise ValueError(f"attribute {name!r} missing from a later chunk")
            inputs.append(np.ascontiguousarray(given[name]))
        # Each window's rows get an array of their own, so spilling one frees its memory.
        for j in range(count):
            a, b = starts[j], starts[j + 1]
            if b > a:
                rec = np.empty(b - a, dtype=self.dtype)
                idx = order[a:b]
                _gather_f8(idx, inputs[0], 0.0, rec["s"])
                _gather_f4(idx, inputs[1], 0.0, rec["t"])
                _gather_f4(idx, inputs[2], self.z_ref_m, rec["z"])
                for name, values in zip(names[3:], inputs[3:]):
                    _gather_any(idx, values, rec[name])
                self._hold(first + j, rec)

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

    def windows(self) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
        """(window number, its columns) in station order; each is released once yielded.

        The columns are ``s``, ``t``, ``z`` (float64, metres) and the kept attributes.
        """
        for k in self.window_keys:
            parts = []
            if k in self._disk:
                f = self.scratch / f"window_{k}.bin"
                parts.append(np.fromfile(f, dtype=self.dtype))
                os.unlink(f)
            parts.extend(self._mem.pop(k, []))
            self.held -= self._mem_count.pop(k, 0)
            rec = np.concatenate(parts) if len(parts) > 1 else parts[0]
            cols = {name: rec[name] for name in self.dtype.names}
            cols["s"] = np.ascontiguousarray(cols["s"])
            cols["t"] = cols["t"].astype(np.float64)
            cols["z"] = cols["z"].astype(np.float64) + self.z_ref_m
            yield k, cols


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
def _gather_f8(idx, values, ref, out):
    for k in numba.prange(idx.shape[0]):
        out[k] = values[idx[k]] - ref


@numba.njit(cache=True, parallel=True, nogil=True)
def _gather_f4(idx, values, ref, out):
    for k in numba.prange(idx.shape[0]):
        out[k] = np.float32(values[idx[k]] - ref)


@numba.njit(cache=True, parallel=True, nogil=True)
def _gather_any(idx, values, out):
    for k in numba.prange(idx.shape[0]):
        out[k] = values[idx[k]]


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
