# SPDX-License-Identifier: BSD-3-Clause
"""A network's surveys listed in a manifest (CSV or YAML) for ``roadmetry network run``.

CSV: a header and one survey a line, columns ``input``, ``road``, ``date`` (required) and
``path``, ``sensor``, ``gnss``, ``imu``, ``crs`` (optional; several GNSS or IMU files
separated by ``;``). YAML: ``surveys:`` a list of mappings with the same keys (``gnss`` and
``imu`` may be lists). Relative file names are taken from the manifest's folder.
``sensor``: ``cloud`` (a point cloud), ``scans`` (raw scans, mapped first) or ``images``
(drone images, reconstructed first); default: from the input, as ``roadmetry run`` decides.

:func:`input_checksum` is the SHA-256 over a survey's input files (a folder: every file
in it, by name), its path file and its GNSS and IMU files: a re-run skips surveys whose
checksum the database already holds for that road and date.
"""

from __future__ import annotations

import csv
import hashlib
import re
from dataclasses import dataclass, field
from datetime import date as Date
from pathlib import Path

from roadmetry.errors import InputError

SENSORS = ("cloud", "scans", "images")
COLUMNS = ("input", "road", "date", "path", "sensor", "gnss", "imu", "crs")


@dataclass(frozen=True)
class ManifestSurvey:
    """One survey of a manifest (files resolved against the manifest's folder)."""

    line: int
    input: Path
    road: str
    date: str
    path: Path | None = None
    sensor: str | None = None
    gnss: tuple[Path, ...] = field(default_factory=tuple)
    imu: tuple[Path, ...] = field(default_factory=tuple)
    crs: str | None = None

    @property
    def name(self) -> str:
        """The survey's run folder name: road and date, safe on any filesystem."""
        return re.sub(r"[^A-Za-z0-9_.-]+", "_", f"{self.road}_{self.date}").strip("._")


def _files(value) -> tuple[str, ...]:
    if value is None or value == "":
        return ()
    items = value if isinstance(value, (list, tuple)) else str(value).split(";")
    return tuple(str(v).strip() for v in items if str(v).strip())


def read_manifest(path) -> list[ManifestSurvey]:
    """The surveys of manifest ``path``; a bad manifest is one :class:`InputError` naming
    the line and the fix."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such manifest file; give a CSV or YAML list of surveys "
                         "(input, road, date[, path, sensor, gnss, imu, crs])")
    text = path.read_text(encoding="utf-8", errors="replace")
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise InputError(f"{path}: not YAML ({str(exc).splitlines()[0]}); write "
                             "'surveys:' and a list of input/road/date mappings") from None
        rows = data.get("surveys") if isinstance(data, dict) else None
        if not isinstance(rows, list):
            raise InputError(f"{path}: no 'surveys:' list; write 'surveys:' and a list of "
                             "input/road/date mappings")
        numbered = list(enumerate(rows, 1))
    else:
        reader = csv.DictReader(text.splitlines())
        missing = {"input", "road", "date"} - set(reader.fieldnames or ())
        if missing:
            raise InputError(f"{path}: the header lacks {', '.join(sorted(missing))}; the "
                             f"columns are {', '.join(COLUMNS)}")
        numbered = [(k + 2, r) for k, r in enumerate(reader)]
    base = path.parent
    surveys, seen = [], {}
    for line, row in numbered:
        where = f"{path}:{line}"
        if not isinstance(row, dict):
            raise InputError(f"{where}: give input, road and date of the survey")
        unknown = set(row) - set(COLUMNS)
        if unknown:
            raise InputError(f"{where}: unknown field(s) {', '.join(sorted(map(str, unknown)))}"
                             f"; the fields are {', '.join(COLUMNS)}")
        for key in ("input", "road", "date"):
            if not str(row.get(key) or "").strip():
                raise InputError(f"{where}: no {key}; give the survey's {key}")
        day = str(row["date"]).strip()
        try:
            Date.fromisoformat(day)
        except ValueError:
            raise InputError(f"{where}: date {day!r}: give the survey's date as YYYY-MM-DD"
                             ) from None
        sensor = str(row.get("sensor") or "").strip() or None
        if sensor is not None and sensor not in SENSORS:
            raise InputError(f"{where}: sensor {sensor!r}: use {', '.join(SENSORS)} (or leave "
                             "it empty)")
        road = str(row["road"]).strip()
        if (road, day) in seen:
            raise InputError(f"{where}: road {road!r} on {day} is listed twice (also line "
                             f"{seen[road, day]}); one survey per road and date")
        seen[road, day] = line
        surveys.append(ManifestSurvey(
            line=line, input=base / str(row["input"]).strip(), road=road, date=day,
            path=base / str(row["path"]).strip() if str(row.get("path") or "").strip()
            else None, sensor=sensor,
            gnss=tuple(base / f for f in _files(row.get("gnss"))),
            imu=tuple(base / f for f in _files(row.get("imu"))),
            crs=str(row.get("crs") or "").strip() or None))
    if not surveys:
        raise InputError(f"{path}: lists no survey")
    return surveys


def input_checksum(survey: ManifestSurvey, *, block: int = 1 << 22) -> str:
    """SHA-256 over the survey's files (see the module docstring); a missing file is an
    :class:`InputError` naming it."""
    h = hashlib.sha256()
    items = [survey.input] + ([survey.path] if survey.path else []) + list(survey.gnss) + \
        list(survey.imu)
    for item in items:
        if not item.exists():
            raise InputError(f"{item}: no such file (manifest line {survey.line}); check the "
                             "manifest's file names (relative to its folder)")
        files = sorted(p for p in item.rglob("*") if p.is_file()) if item.is_dir() else [item]
        for f in files:
            h.update(str(f.relative_to(item) if item.is_dir() else f.name).encode())
            with open(f, "rb") as fh:
                while chunk := fh.read(block):
                    h.update(chunk)
    return h.hexdigest()
