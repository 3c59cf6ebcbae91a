# SPDX-License-Identifier: BSD-3-Clause
"""Checks of argument values, one function per kind of value, used by the commands before
any work starts and by the library functions they call. Each failure is a
:class:`~roadmetry.errors.ConfigError` naming the option, the value and what to give."""

from __future__ import annotations

import math

from roadmetry.errors import ConfigError, InputError

#: Bytes per cell a surface grid takes in memory (an estimate: its seven height statistics
#: and the intensity and colour means, 8 bytes each), for the memory check.
GRID_BYTES_PER_CELL = 88
#: Share of the machine's available memory a grid may take.
GRID_MEMORY_SHARE = 0.5


def _number(name, value, what):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} {value!r}: give {what}") from None
    if not math.isfinite(v):
        raise ConfigError(f"{name} {value}: give {what} (a finite number)")
    return v


def positive(name: str, value, what: str = "a number > 0") -> float:
    """``value`` as a finite float > 0."""
    v = _number(name, value, what)
    if v <= 0:
        raise ConfigError(f"{name} {value:g}: give {what}")
    return v


def non_negative(name: str, value, what: str = "a number >= 0") -> float:
    """``value`` as a finite float >= 0."""
    v = _number(name, value, what)
    if v < 0:
        raise ConfigError(f"{name} {value:g}: give {what}")
    return v


def count(name: str, value, minimum: int = 1, what: str | None = None) -> int:
    """``value`` as a whole number >= ``minimum``."""
    what = what or f"a whole number >= {minimum}"
    if isinstance(value, bool):
        raise ConfigError(f"{name} {value!r}: give {what}")
    v = _number(name, value, what)
    if v != int(v) or v < minimum:
        raise ConfigError(f"{name} {value:g}: give {what}")
    return int(v)


def interval(name: str, text: str, example: str = "-1.75:1.75") -> tuple[float, float]:
    """``'T0:T1'`` -> (T0, T1), finite and rising (right to left for lane limits)."""
    a, sep, b = str(text).partition(":")
    try:
        lo, hi = float(a), float(b)
    except ValueError:
        raise ConfigError(f"{name} {text!r}: write T0:T1 in metres, e.g. {example}") from None
    if not sep or not (math.isfinite(lo) and math.isfinite(hi)):
        raise ConfigError(f"{name} {text!r}: write T0:T1 in metres, e.g. {example}")
    if hi <= lo:
        raise ConfigError(f"{name} {text!r}: the limits are reversed or equal; give the "
                          f"right limit first, e.g. {hi:g}:{lo:g}" if hi < lo else
                          f"{name} {text!r}: the two limits are equal; give a lane's width")
    return lo, hi


def available_memory_bytes() -> int:
    """Memory available to this process now (Linux: MemAvailable; else physical pages)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    import os

    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 1 << 62


def grid_fits(cells: float, *, cell_s_m: float, cell_t_m: float, shape: tuple,
              limit_bytes: int | None = None) -> None:
    """Refuse surface grids of ``cells`` cells in all (the largest is ``shape``) that
    would not fit in memory, before anything is read or allocated."""
    need = float(cells) * GRID_BYTES_PER_CELL
    have = limit_bytes if limit_bytes is not None else \
        GRID_MEMORY_SHARE * available_memory_bytes()
    if need > have:
        raise InputError(
            f"--cell-s {cell_s_m:g} / --cell-t {cell_t_m:g}: the grid would have "
            f"{shape[0]:.0f} x {shape[1]:.0f} cells ({need / 2**30:.1f} GiB), more than the "
            f"{have / 2**30:.1f} GiB this machine has free; use larger cells (the studies use "
            "1 m x 0.05 m) or a narrower --half-width")
