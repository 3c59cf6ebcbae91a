# SPDX-License-Identifier: BSD-3-Clause
"""Longitudinal profile files: plain text columns and ERD.

* **Plain text / CSV**: blank- or comma-separated, with or without a header line;
  ``#`` starts a comment. Columns: distance, then the left (or only) track, then
  optionally the right track. :func:`write_profile_csv` writes ``distance_m,
  left_m, right_m``.
* **ERD** (the text form of the UMTRI Engineering Research Division file, which
  ProVAL, RoadRuf and the LTPP profile data use): a first line ``ERDFILEV2.00``; a
  second line of comma-separated numbers of which the 1st is the number of
  channels, the 2nd the number of samples and the 6th the sample interval; keyword
  lines (8-character keyword, then one 8-character field per channel for
  ``SHORTNAM``, ``LONGNAME`` and ``UNITSNAM``; ``XUNITS`` the distance unit); ``END``;
  then one row per sample, the channels separated by blanks. The distance column is
  implicit: sample i lies at start + i x interval. Binary ERD (data in a ``.bin``
  file) is not read. :func:`write_erd` writes the layout of the LTPP ERD files
  (elevations in mm, distance in m, the other numbers of line 2 as LTPP writes
  them); the first sample's distance, which the format has no place for, goes in
  an ``XSTART`` keyword line that other readers skip. Missing samples are written
  as ``NaN``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roadmetry.errors import InputError
from roadmetry.io.base import reported_as_format, short_reason, text_input
from roadmetry.io.crs import unit_factor


@dataclass(frozen=True)
class Profile:
    """Distances (m) and elevation tracks (m); ``names`` labels the tracks."""

    distance_m: np.ndarray
    tracks: tuple[np.ndarray, ...]
    names: tuple[str, ...]

    @property
    def regular(self) -> bool:
        step = np.diff(self.distance_m)
        return bool(len(step) and np.allclose(step, np.median(step), rtol=1e-6, atol=1e-9))

    @property
    def dx_m(self) -> float:
        return float(np.median(np.diff(self.distance_m)))


def read_profile(path, *, distance_units="m", height_units="m") -> Profile:
    """Read a profile file (see the module docstring); units convert to metres.

    ERD files (first line ``ERDFILEV``) carry their own units; the unit arguments
    apply to plain text only.
    """
    path = text_input(path, "profile file", "a profile (CSV, TXT or ERD)")
    with open(path, "rb") as fh:
        erd = fh.read(8).upper() == b"ERDFILEV"
    with reported_as_format(path, "profile file"):
        if erd:
            return read_erd(path)
        return _read_plain_profile(path, distance_units, height_units)


def _read_plain_profile(path, distance_units, height_units) -> Profile:
    with open(path, encoding="utf-8", errors="replace") as fh:
        lines = [ln for ln in fh if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputError(f"{path}: the profile file holds no rows")
    delimiter = "," if "," in lines[0] else None
    first = lines[0].split(delimiter)
    try:
        [float(v) for v in first]
        header = None
    except ValueError:
        header = [v.strip() for v in first]
        lines = lines[1:]
    try:
        table = np.loadtxt(lines, delimiter=delimiter, ndmin=2)
    except ValueError as exc:
        raise InputError(f"{path}: unreadable profile row ({exc}); rows need distance and 1 or "
                         "2 elevations") from None
    if table.shape[1] not in (2, 3) or len(table) < 2:
        raise InputError(f"{path}: {table.shape[1]} columns; a profile has distance and 1 or 2 "
                         "elevation columns, 2 rows or more")
    d = table[:, 0] * unit_factor(distance_units)
    if np.any(np.diff(d) <= 0):
        raise InputError(f"{path}: distances must increase strictly; sort the rows")
    z = unit_factor(height_units)
    tracks = tuple(table[:, c] * z for c in range(1, table.shape[1]))
    names = tuple(header[1:]) if header else (("left", "right") if len(tracks) == 2
                                                 else ("profile",))
    return Profile(d, tracks, names)


_ERD_UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "in": 0.0254, "inch": 0.0254,
              "inches": 0.0254, "ft": 0.3048, "feet": 0.3048, "mils": 2.54e-5}


def _erd_fields(text: str, n: int) -> list[str]:
    fields = [text[8 * i:8 * (i + 1)].strip() for i in range(n)]
    if not any(fields):
        return []
    return fields


def read_erd(path) -> Profile:
    """Read a text ERD profile file (see the module docstring)."""
    path = Path(path)
    lines = path.read_text(encoding="latin-1").splitlines()
    if len(lines) < 3 or not lines[0].upper().startswith("ERDFILEV"):
        raise InputError(f"{path}: not an ERD file (first line ERDFILEV2.00 expected)")
    numbers = [v.strip() for v in lines[1].split(",") if v.strip()]
    try:
        nchan, npts, dx = int(numbers[0]), int(numbers[1]), float(numbers[5])
    except (IndexError, ValueError):
        raise InputError(f"{path}: ERD line 2 {lines[1].strip()!r} lacks the channel count, "
                         "sample count and interval (fields 1, 2 and 6)") from None
    if nchan < 1 or npts < 2 or not dx > 0:
        raise InputError(f"{path}: ERD line 2 gives {nchan} channels, {npts} samples, "
                         f"interval {dx}; a profile needs >= 1, >= 2 and > 0")
    ends = [i for i, line in enumerate(lines) if i >= 2 and line[:8].strip().upper() == "END"]
    if not ends:
        raise InputError(f"{path}: the ERD header has no END line")
    end = ends[0]
    keys: dict[str, str] = {}
    for line in lines[2:end]:
        keys.setdefault(line[:8].strip().upper(), line[8:])
    body = [ln for ln in lines[end + 1:] if ln.strip()]
    if not body:
        raise InputError(f"{path}: no data after END; binary ERD files (.bin) are not read, "
                         "export the profile as text ERD")
    try:
        table = np.loadtxt(body, ndmin=2)
    except ValueError as exc:
        raise InputError(f"{path}: unreadable ERD data row ({exc})") from None
    if table.size != nchan * npts:
        raise InputError(f"{path}: {table.size} values after END; the header promises "
                         f"{nchan} channels x {npts} samples")
    table = table.reshape(npts, nchan)
    xunit = keys.get("XUNITS", "m").strip().lower() or "m"
    units = _erd_fields(keys.get("UNITSNAM", ""), nchan) or ["m"] * nchan
    names = _erd_fields(keys.get("SHORTNAM", ""), nchan) or \
        (["left", "right"] if nchan == 2 else [f"channel {i + 1}" for i in range(nchan)])
    for u in [xunit, *units]:
        if u.lower() not in _ERD_UNITS:
            raise InputError(f"{path}: unknown ERD unit {u!r}; use one of "
                             f"{', '.join(sorted(_ERD_UNITS))}")
    fx = _ERD_UNITS[xunit]
    start = float(keys.get("XSTART", "0").split()[0] or 0.0)
    d = (start + dx * np.arange(npts)) * fx
    tracks = tuple(table[:, c] * _ERD_UNITS[units[c].lower()] for c in range(nchan))
    return Profile(d, tracks, tuple(names))


def wheel_paths(profile: Profile) -> tuple[np.ndarray, np.ndarray]:
    """(left, right) tracks of a two-track profile, by the tracks' names where they say
    left and right (an ERD's SHORTNAM: ``left``/``right``, ``L``/``R``, ``left wp``, ...),
    else in the file's order, left first (ProVAL's and the LTPP files' convention)."""
    if len(profile.tracks) != 2:
        raise InputError(f"{len(profile.tracks)} tracks: left and right wheel paths need two")
    side = [_side(n) for n in profile.names]
    if set(side) == {"left", "right"}:
        return profile.tracks[side.index("left")], profile.tracks[side.index("right")]
    return profile.tracks[0], profile.tracks[1]


def _side(name: str) -> str | None:
    word = name.strip().lower()
    for side in ("left", "right"):
        if side in word or (word[:1] == side[0] and (len(word) == 1 or not word[1].isalpha()
                                                     or word[1:] in ("wp", "elev"))):
            return side
    return None


def write_erd(path, profile: Profile, *, title: str = "roadmetry longitudinal profile"):
    """Write a regularly spaced profile as text ERD (elevations in mm, distance in m).

    The caller takes care of temporary names and overwriting (see
    :func:`roadmetry.export.atomic_file`).
    """
    if not profile.regular:
        raise InputError("ERD holds regularly spaced profiles only; resample the profile "
                         "first (roadmetry.measures.iri.resample_profile)")
    n = len(profile.distance_m)
    nchan = len(profile.tracks)
    lines = ["ERDFILEV2.00",
             f"{nchan:7d},{n:8d},     -1,      1,      5, {profile.dx_m:12.6g},     -1,",
             f"TITLE   {title}",
             "SHORTNAM" + "".join(f"{name[:7]:<8s}" for name in profile.names),
             "UNITSNAM" + "mm      " * nchan,
             "XUNITS  m",
             f"XSTART  {float(profile.distance_m[0]):.6f}",
             "END"]
    data = np.column_stack(profile.tracks) * 1000.0
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        fh.write("\n".join(lines) + "\n")
        np.savetxt(fh, data, fmt="%.4f")


def write_profile_csv(path, profile: Profile):
    """Write ``distance_m`` and one column per track (``<name>_m``), heights in m."""
    names = ["distance_m"] + [f"{n.strip().replace(' ', '_').lower()}_m"
                              for n in profile.names]
    np.savetxt(path, np.column_stack([profile.distance_m, *profile.tracks]), delimiter=",",
               header=",".join(names), comments="", fmt="%.6f")


#: Column names of a transverse profile CSV (case aside): offset, height, station.
OFFSET_COLUMNS = ("t_m", "t", "offset", "offset_m")
HEIGHT_COLUMNS = ("z_m", "z", "z_mean_m", "height", "height_m", "elevation")
STATION_COLUMNS = ("s_m", "s", "station", "station_m")


def read_transverse_csv(path, *, height_units: str = "m"):
    """Transverse profiles from a CSV with offset and height columns and, for several
    profiles, a station column (found by name: :data:`OFFSET_COLUMNS`,
    :data:`HEIGHT_COLUMNS`, :data:`STATION_COLUMNS`; e.g. a run's grid.csv): (stations,
    offsets, heights in metres); stations 0 without a station column."""
    path = text_input(path, "profile file", "a transverse profile CSV (offset and height "
                      "columns)")
    with reported_as_format(path, "transverse profile CSV"):
        return _read_transverse(path, height_units)


def _read_transverse(path, height_units):
    header = path.read_text(encoding="utf-8", errors="replace").splitlines()[0].split(",")
    names = [h.strip().lower() for h in header]

    def column(options, what):
        for o in options:
            if o in names:
                return names.index(o)
        if what == "station":
            return None
        raise InputError(f"{path}: no {what} column (one of {', '.join(options)})")

    ti, zi = column(OFFSET_COLUMNS, "offset"), column(HEIGHT_COLUMNS, "height")
    si = column(STATION_COLUMNS, "station")
    try:
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise InputError(f"{path}: unreadable profile row ({short_reason(exc)}); rows need "
                         "numbers in every column") from None
    if len(table) == 0:
        raise InputError(f"{path}: the profile file holds no rows")
    stations = table[:, si] if si is not None else np.zeros(len(table))
    return stations, table[:, ti], table[:, zi] * unit_factor(height_units)

