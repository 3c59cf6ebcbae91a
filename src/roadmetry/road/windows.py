# SPDX-License-Identifier: BSD-3-Clause
"""Station windows: points bucketed by station so each window is processed alone.

Points arrive in file order; :class:`WindowStore` sorts them into windows of
``window_m`` of station. Up to ``memory_points`` points are held in memory;
beyond that every window held is appended to its files in a scratch folder.
Reading a window back gives all its points, so per-window work
(the grid, and its exact medians) needs the memory of one window only, and
windows are independent units that can be spread over workers.

Columns are kept compactly: station in float64, offset in float32 (1 um at 10 m),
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
ATTRIBUTES = {"intensity": "f4", "red": "u2", "green": "u2", "blue": "u2", "pass": "i4",
              "ring": "u2"}


class WindowStore:
    """Bucket road-frame points by station window, spilling to ``scratch`` when large.

    Each window holds its points column by column (``s``, ``t``, ``z`` and the kept
    attributes), in parts as they arrived; a spilled window's columns are appended to
    one file per window and column.
    """

    def __init__(self, *, window_m: float, scratch, memory_points: int = 20_000_000):
        self.window_m = float(window_m)
        self.scratch = Path(scratch)
        self.memory_points = int(memory_points)
        self.columns: dict[str, np.dtype] | None = None
        self.z_ref_m = 0.0
        self._mem: dict[int, list[list[np.ndarray]]] = {}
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
        if self.columns is None:
            unknown = set(given) - set(ATTRIBUTES)
            if unknown:
                raise ValueError(f"unknown window attributes {sorted(unknown)}")
            self.columns = {"s": np.dtype("f8"), "t": np.dtype("f4"), "z": np.dtype("f4")}
            self.columns.update({k: np.dtype(ATTRIBUTES[k]) for k in ATTRIBUTES if k in given})
            self.z_ref_m = float(np.round(np.median(z), 1))
        missing = set(self.columns) - {"s", "t", "z"} - set(given)
        if missing:
            raise ValueError(f"attributes {sorted(missing)} missing from a later chunk")
        s = np.ascontiguousarray(s, dtype=np.float64)
        first = int(np.floor(s.min() / self.window_m))
        count = int(np.floor(s.max() / self.window_m)) - first + 1
        n_blocks = max(1, min(n // 65536, 4 * numba.get_num_threads()))
        win, block_sizes = _window_of(s, self.window_m, first, count, n_blocks)
        sizes = block_sizes.sum(axis=0)
        starts = np.concatenate([[0], np.cumsum(sizes)])
        # where block b writes its first point of window w: stable, and blocks run in parallel
        offsets = starts[:-1] + np.cumsum(block_sizes, axis=0) - block_sizes
        values = {"s": s, "t": t, "z": z} | given
        # One pass per column writes the rows window after window (a few sequential output
        # streams, no random reads); each window keeps a view of its rows.
        parts = {j: [] for j in range(count) if sizes[j]}
        for name, dtype in self.columns.items():
            out = np.empty(n, dtype=dtype)
            ref = self.z_ref_m if name == "z" else 0.0
            _scatter(win, np.ascontiguousarray(values[name]), ref, offsets, out)
            for j in parts:
                parts[j].append(out[starts[j]:starts[j + 1]])
        for j, cols in parts.items():
            self._mem.setdefault(first + j, []).append(cols)
            self._mem_count[first + j] = self._mem_count.get(first + j, 0) + len(cols[0])
        self.held += n
        self.total += n
        if self.held > self.memory_points:
            # Views share their chunk's memory, so the whole store goes to disk at once:
            # that frees every chunk, whatever order the points came in.
            for k in list(self._mem):
                self._spill(k)

    def _file(self, k: int, name: str) -> Path:
        return self.scratch / f"window_{k}_{name}.bin"

    def _spill(self, k: int) -> None:
        self.scratch.mkdir(parents=True, exist_ok=True)
        parts = self._mem.pop(k)
        for c, name in enumerate(self.columns):
            with open(self._file(k, name), "ab") as fh:
                for cols in parts:
                    cols[c].tofile(fh)
        n = self._mem_count.pop(k)
        self._disk[k] = self._disk.get(k, 0) + n
        self.held -= n
        self.spilled += n

    @property
    def window_keys(self) -> list[int]:
        return sorted(set(self._mem) | set(self._disk))

    def spill_all(self) -> None:
        """Write every window still in memory to ``scratch`` (for workers that read the
        windows from there)."""
        for k in list(self._mem):
            self._spill(k)

    def window_files(self, k: int) -> dict[str, tuple[str, str]]:
        """Window ``k``'s columns on disk (after :meth:`spill_all`): name -> (file, dtype)."""
        if k in self._mem:
            raise ValueError(f"window {k} is still in memory; call spill_all() first")
        return {name: (str(self._file(k, name)), np.dtype(dtype).str)
                for name, dtype in self.columns.items()}

    def windows(self) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
        """(window number, its columns) in station order; each is released once yielded.

        ``s`` and ``z`` come as float64 metres, ``t`` as float32 metres, attributes as kept.
        """
        for k in self.window_keys:
            parts = self._mem.pop(k, [])
            self.held -= self._mem_count.pop(k, 0)
            cols = {}
            for c, (name, dtype) in enumerate(self.columns.items()):
                pieces = []
                if k in self._disk:
                    pieces.append(np.fromfile(self._file(k, name), dtype=dtype))
                    os.unlink(self._file(k, name))
                pieces.extend(p[c] for p in parts)
                cols[name] = np.concatenate(pieces) if len(pieces) > 1 else pieces[0]
            cols["z"] = cols["z"] + np.float64(self.z_ref_m)
            yield k, cols


def is_url(place) -> bool:
    """Whether a scratch place is an fsspec URL (``s3://...``, ``file:///...``) rather than
    a folder."""
    return "://" in str(place)


def publish_window(files: dict[str, tuple[str, str]], root_url: str) -> dict:
    """Copy a spilled window's files to ``root_url`` (an fsspec URL every worker can
    read, such as an object store's bucket) and remove the local ones; the files as
    :func:`read_window` takes them."""
    import fsspec

    fs, root = fsspec.core.url_to_fs(root_url)
    fs.makedirs(root, exist_ok=True)  # (object stores have no folders: nothing to do)
    out = {}
    for name, (path, dtype) in files.items():
        target = f"{root.rstrip('/')}/{Path(path).name}"
        fs.put_file(path, target)
        os.unlink(path)
        out[name] = (fs.unstrip_protocol(target), dtype)
    return out


def remove_window(files: dict[str, tuple[str, str]]) -> None:
    """Remove a window's files (local or behind fsspec URLs) once it is gridded."""
    for path, _ in files.values():
        if is_url(path):
            import fsspec

            fs, p = fsspec.core.url_to_fs(path)
            fs.rm_file(p)
        else:
            os.unlink(path)


def remove_shared(root_url: str) -> None:
    """Remove what is left under a shared scratch URL (a run stopped before its windows
    were all gridded)."""
    import fsspec

    fs, root = fsspec.core.url_to_fs(root_url)
    if fs.exists(root):
        fs.rm(root, recursive=True)


def read_window(files: dict[str, tuple[str, str]], z_ref_m: float) -> dict[str, np.ndarray]:
    """A spilled window's columns from :meth:`WindowStore.window_files` or
    :func:`publish_window` (``z`` in metres again), as :meth:`WindowStore.windows` gives
    them; the files are left in place."""
    cols = {}
    for name, (path, dtype) in files.items():
        if is_url(path):
            import fsspec

            with fsspec.open(path, "rb") as fh:
                cols[name] = np.frombuffer(fh.read(), dtype=np.dtype(dtype)).copy()
        else:
            cols[name] = np.fromfile(path, dtype=np.dtype(dtype))
    cols["z"] = cols["z"] + np.float64(z_ref_m)
    return cols


@numba.njit(cache=True, parallel=True)
def _window_of(s, window_m, first, count, n_blocks):
    """Each point's window (0..count-1 from ``first``) and each block's window sizes."""
    n = s.shape[0]
    win = np.empty(n, dtype=np.int32)
    sizes = np.zeros((n_blocks, count), dtype=np.int64)
    for b in numba.prange(n_blocks):
        for p in range(b * n // n_blocks, (b + 1) * n // n_blocks):
            w = min(max(int(np.floor(s[p] / window_m)) - first, 0), count - 1)
            win[p] = w
            sizes[b, w] += 1
    return win, sizes


@numba.njit(cache=True, parallel=True, nogil=True)
def _scatter(win, values, ref, offsets, out):
    n = win.shape[0]
    n_blocks = offsets.shape[0]
    for b in numba.prange(n_blocks):
        fill = offsets[b].copy()
        for p in range(b * n // n_blocks, (b + 1) * n // n_blocks):
            w = win[p]
            out[fill[w]] = values[p] - ref
            fill[w] += 1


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
