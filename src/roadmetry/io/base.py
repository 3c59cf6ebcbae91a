# SPDX-License-Identifier: BSD-3-Clause
"""The reader interface: every format yields :class:`PointChunk` objects in metres."""

from __future__ import annotations

import abc
import contextlib
import functools
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from roadmetry.errors import FormatError, InputError, RoadmetryError

#: Default number of points per chunk when streaming.
DEFAULT_CHUNK_POINTS = 2_000_000


@dataclass(frozen=True)
class PointChunk:
    """A block of points: coordinates in metres and named per-point attributes.

    ``x`` and ``y`` are the survey CRS coordinates multiplied by the CRS's unit
    factor (metres), ``z`` is height in metres. ``attrs`` holds every other
    dimension under a common name (``intensity``, ``red``, ``green``, ``blue``,
    ``classification``, ``gps_time``, ``point_source_id``, ...) or the file's own
    name for extra dimensions.
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    attrs: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.x.shape[0])

    def select(self, index) -> "PointChunk":
        """The subset given by a boolean mask or an index array."""
        return PointChunk(
            self.x[index], self.y[index], self.z[index],
            {k: v[index] for k, v in self.attrs.items()}
        )

    @staticmethod
    def concatenate(chunks: list["PointChunk"]) -> "PointChunk":
        """Join chunks that share their attribute names."""
        if not chunks:
            return PointChunk(np.empty(0), np.empty(0), np.empty(0), {})
        names = set(chunks[0].attrs)
        for c in chunks[1:]:
            names &= set(c.attrs)
        return PointChunk(
            np.concatenate([c.x for c in chunks]),
            np.concatenate([c.y for c in chunks]),
            np.concatenate([c.z for c in chunks]),
            {k: np.concatenate([c.attrs[k] for c in chunks])
             for k in chunks[0].attrs if k in names},
        )


@dataclass(frozen=True)
class CloudInfo:
    """What a file's header says (or, for formats without one, a scan found)."""

    path: Path
    format: str
    point_count: int
    dimensions: tuple[str, ...]
    crs: object | None = None  # pyproj.CRS
    xy_unit_m: float = 1.0
    z_unit_m: float = 1.0
    mins: tuple[float, float, float] | None = None  # metres
    maxs: tuple[float, float, float] | None = None  # metres
    details: dict = field(default_factory=dict)


def passes_through(exc: BaseException) -> bool:
    """Whether ``exc`` is not a sign of a bad file: roadmetry's own errors (already worded),
    interrupts, and running out of memory. Everything else a parser raises on a damaged
    file (a ValueError from a number, an IndexError, a library's own exception, a Rust
    panic from a decoder, which derives from BaseException) is reported as a bad file."""
    return isinstance(exc, (RoadmetryError, KeyboardInterrupt, SystemExit, GeneratorExit,
                            MemoryError))


def short_reason(exc: BaseException) -> str:
    """An exception's text on one line, at most 120 characters, printable ASCII."""
    text = " ".join(str(exc).split())
    text = (text[:120] + "...") if len(text) > 120 else text or type(exc).__name__
    return "".join(c if " " <= c <= "~" else "?" for c in text)


def unreadable(reader, exc: BaseException) -> FormatError:
    return FormatError(f"{reader.path}: corrupt or unreadable {reader.format_name} file "
                       f"({short_reason(exc)}); re-export or re-download the file")


def text_input(path, what: str, expected: str) -> Path:
    """``path`` checked as a text input before it is parsed: it exists, is a file, is not
    empty, and holds no NUL bytes in its first 4 KiB (binary content)."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such {what}; check the path")
    if path.is_dir():
        raise InputError(f"{path}: is a folder; give {expected}")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: the file is empty; give {expected}")
    with open(path, "rb") as fh:
        if b"\x00" in fh.read(4096):
            raise FormatError(f"{path}: binary content where text is expected; give "
                              f"{expected}")
    return path


@contextlib.contextmanager
def reported_as_format(path, what: str):
    """Anything a parser raises on a damaged text file (other than roadmetry's own errors
    and interrupts) becomes one FormatError naming the file."""
    try:
        yield
    except BaseException as exc:
        if passes_through(exc):
            raise
        raise FormatError(f"{path}: unreadable {what} ({short_reason(exc)}); check or "
                          "re-export the file") from None


def _guarded(method):
    @functools.wraps(method)
    def info(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except BaseException as exc:
            if passes_through(exc):
                raise
            raise unreadable(self, exc) from None
    return info


def _guarded_iter(method):
    @functools.wraps(method)
    def chunks(self, *args, **kwargs):
        try:
            yield from method(self, *args, **kwargs)
        except BaseException as exc:
            if passes_through(exc):
                raise
            raise unreadable(self, exc) from None
    return chunks


class CloudReader(abc.ABC):
    """One point-cloud file. Subclasses implement :meth:`info` and :meth:`chunks`."""

    #: Short format name shown by ``roadmetry info``.
    format_name: str = ""
    #: File name endings handled (lower case, with the dot).
    extensions: tuple[str, ...] = ()

    def __init_subclass__(cls, **kwargs):
        # every reader, present and future, behind one guard: a damaged file is a
        # FormatError naming it, whatever the parser underneath raises
        super().__init_subclass__(**kwargs)
        if "info" in cls.__dict__:
            cls.info = _guarded(cls.__dict__["info"])
        if "chunks" in cls.__dict__:
            cls.chunks = _guarded_iter(cls.__dict__["chunks"])

    def __init__(self, path: Path, *, crs=None, xy_unit_m: float | None = None,
                 z_unit_m: float | None = None, columns: dict[str, str] | None = None):
        self.path = Path(path)
        self.user_crs = crs
        self.user_xy_unit_m = xy_unit_m
        self.user_z_unit_m = z_unit_m
        self.columns = columns

    @classmethod
    def sniff(cls, head: bytes) -> bool:
        """True when the file's first bytes identify this format."""
        return False

    @abc.abstractmethod
    def info(self) -> CloudInfo:
        """Header information, without reading every point where the format allows."""

    @abc.abstractmethod
    def chunks(self, chunk_points: int = DEFAULT_CHUNK_POINTS) -> Iterator[PointChunk]:
        """Yield the points in blocks of at most ``chunk_points``."""

    def read(self) -> PointChunk:
        """All points at once (small files)."""
        return PointChunk.concatenate(list(self.chunks()))


def check_finite(chunk: PointChunk, path: Path, *, start_index: int,
                 drop_invalid: bool) -> PointChunk:
    """Refuse (or drop, when asked) points with NaN or infinite coordinates."""
    ok = np.isfinite(chunk.x) & np.isfinite(chunk.y) & np.isfinite(chunk.z)
    if ok.all():
        return chunk
    if drop_invalid:
        return chunk.select(ok)
    bad = int((~ok).sum())
    first = start_index + int(np.flatnonzero(~ok)[0])
    raise InputError(
        f"{path}: {bad} point(s) have NaN or infinite coordinates (first at index {first}); "
        "remove them or pass --drop-invalid to skip them"
    )
