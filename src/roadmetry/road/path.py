# SPDX-License-Identifier: BSD-3-Clause
"""Paths: the line a road is straightened along.

A path is either a vehicle *trajectory* (timed poses: TUM, KITTI, CSV with a time
column) or a *centreline* (an untimed polyline: GeoJSON/GeoPackage LineString, CSV
of x, y[, z]). :func:`clean_path` applies the car-roof study's cleaning: poses
closer than 1.5 m to the last kept one are dropped (the car stood at a traffic
light), the trajectory is split into passes at U-turns and direction reversals,
and gaps are reported.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pyogrio.errors
import pyogrio.raw
import shapely
from scipy.spatial.transform import Rotation

from roadmetry.errors import PathError
from roadmetry.io.crs import parse_crs

log = logging.getLogger(__name__)

#: Formats :func:`read_path` understands, by name.
PATH_FORMATS = ("tum", "kitti", "csv", "vector")


@dataclass(frozen=True)
class RoadPath:
    """An ordered polyline in the survey CRS's units (or metres once scaled).

    ``xy`` is (n, 2); ``z`` and ``time_s`` are (n,) or ``None``; ``rpy_rad`` holds
    roll, pitch, yaw per pose when the source gives them.
    """

    xy: np.ndarray
    z: np.ndarray | None = None
    time_s: np.ndarray | None = None
    rpy_rad: np.ndarray | None = None
    kind: str = "trajectory"  # or "centreline"
    crs: object | None = None
    source: str = ""

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    def subset(self, index) -> "RoadPath":
        def take(a):
            return None if a is None else a[index]

        return replace(self, xy=self.xy[index], z=take(self.z), time_s=take(self.time_s),
                       rpy_rad=take(self.rpy_rad))

    def scaled(self, factor_m: float) -> "RoadPath":
        """The path with its lengths multiplied by ``factor_m`` (to metres)."""
        return replace(self, xy=self.xy * factor_m, z=None if self.z is None else self.z * factor_m)

    @property
    def length_m(self) -> float:
        return float(np.hypot(*np.diff(self.xy, axis=0).T).sum()) if len(self) > 1 else 0.0


@dataclass(frozen=True)
class Gap:
    """A stretch where consecutive poses lie far apart in distance or time."""

    index: int  # the pose before the gap, in the cleaned pass
    station_m: float
    distance_m: float
    duration_s: float | None


@dataclass(frozen=True)
class CleanPath:
    """The result of :func:`clean_path`."""

    passes: list[RoadPath]
    gaps: list[list[Gap]] = field(default_factory=list)
    dropped_poses: int = 0
    input_poses: int = 0


# --------------------------------------------------------------------------- reading


def load_table(path: Path, what: str, **kwargs) -> np.ndarray:
    try:
        return np.loadtxt(path, ndmin=2, comments="#", **kwargs)
    except ValueError as exc:
        raise PathError(f"{path}: cannot read it as {what} ({exc})") from None


def read_tum(path) -> RoadPath:
    """TUM trajectory: ``t x y z qx qy qz qw`` per line."""
    path = Path(path)
    a = load_table(path, "TUM (t x y z qx qy qz qw)")
    if a.shape[1] != 8:
        raise PathError(f"{path}: TUM lines need 8 values (t x y z qx qy qz qw), found "
                        f"{a.shape[1]}; use --path-format csv for other layouts")
    return RoadPath(a[:, 1:3].copy(), a[:, 3].copy(), a[:, 0].copy(),
                    _quat_to_rpy(a[:, 4:8]), "trajectory", None, str(path))


def read_kitti(path, timestamps=None) -> RoadPath:
    """KITTI poses: 12 values per line, the 3x4 matrix [R | t] row by row.

    Poses are taken as given in the cloud's frame with z up (LiDAR odometry output).
    ``timestamps`` is a file with one time in seconds per line (KITTI ``times.txt``).
    """
    path = Path(path)
    a = load_table(path, "KITTI poses (12 values a line)")
    if a.shape[1] != 12:
        raise PathError(f"{path}: KITTI pose lines need 12 values (3x4 matrix), found {a.shape[1]}")
    m = a.reshape(-1, 3, 4)
    t = None
    if timestamps is not None:
        t = load_table(Path(timestamps), "timestamps (one a line)")[:, 0]
        if len(t) != len(m):
            raise PathError(f"{timestamps}: {len(t)} timestamps for {len(m)} poses in {path}; "
                            "give one timestamp per pose")
    return RoadPath(m[:, :2, 3].copy(), m[:, 2, 3].copy(), t, _matrix_to_rpy(m[:, :, :3]),
                    "trajectory", None, str(path))


_TIME_NAMES = ("t", "time", "timestamp", "time_s", "gps_time")


def read_csv_path(path) -> RoadPath:
    """CSV with a header naming x, y and optionally z, t (or time), roll, pitch, yaw.

    With a time column it is a trajectory; without, a centreline polyline.
    Angles are in degrees unless the column names end in ``_rad``.
    """
    path = Path(path)
    with open(path, encoding="utf-8") as fh:
        header = fh.readline()
    delimiter = "," if "," in header else (";" if ";" in header else None)
    names = [h.strip().lower() for h in (header.split(delimiter) if delimiter else header.split())]
    if "x" not in names or "y" not in names:
        raise PathError(f"{path}: a CSV path needs a header line naming the columns x and y "
                        f"(found {names})")
    a = load_table(path, "CSV path", delimiter=delimiter, skiprows=1)
    col = {n: a[:, i] for i, n in enumerate(names)}
    tname = next((n for n in _TIME_NAMES if n in col), None)
    rpy = None
    for suffix, scale in (("", np.pi / 180.0), ("_deg", np.pi / 180.0), ("_rad", 1.0)):
        keys = [f"roll{suffix}", f"pitch{suffix}", f"yaw{suffix}"]
        if all(k in col for k in keys):
            rpy = np.column_stack([col[k] for k in keys]) * scale
    return RoadPath(np.column_stack([col["x"], col["y"]]), col.get("z"),
                    None if tname is None else col[tname], rpy,
                    "trajectory" if tname else "centreline", None, str(path))


def read_vector_path(path, layer=None) -> RoadPath:
    """A centreline LineString from GeoJSON or GeoPackage (any OGR vector format)."""
    path = Path(path)
    try:
        meta, _, geometry, _ = pyogrio.raw.read(path, layer=layer)
    except (pyogrio.errors.DataSourceError, pyogrio.errors.DataLayerError) as exc:
        raise PathError(f"{path}: cannot read it as a vector file ({exc})") from None
    geoms = [g for g in shapely.from_wkb(geometry) if g is not None and not g.is_empty]
    lines = []
    for g in geoms:
        parts = list(g.geoms) if hasattr(g, "geoms") else [g]
        for part in parts:
            if part.geom_type != "LineString":
                raise PathError(f"{path}: holds a {part.geom_type}; a centreline must be a "
                                "LineString")
            lines.append(np.asarray(part.coords))
    if not lines:
        raise PathError(f"{path}: holds no LineString; draw the centreline as one line")
    coords = _chain(lines, path)
    crs = parse_crs(meta.get("crs")) if meta.get("crs") else None
    return RoadPath(coords[:, :2].copy(), coords[:, 2].copy() if coords.shape[1] > 2 else None,
                    None, None, "centreline", crs, str(path))


def _chain(lines: list[np.ndarray], path) -> np.ndarray:
    """Join lines that continue one another end to start (within 1 % of their length)."""
    out = lines[0]
    for nxt in lines[1:]:
        tol = 0.01 * max(np.hypot(*np.ptp(nxt[:, :2], axis=0)), 1e-9)
        if np.hypot(*(nxt[0, :2] - out[-1, :2])) <= tol:
            out = np.vstack([out, nxt[1:]])
        elif np.hypot(*(nxt[-1, :2] - out[-1, :2])) <= tol:
            out = np.vstack([out, nxt[::-1][1:]])
        else:
            raise PathError(f"{path}: holds {len(lines)} separate lines; a centreline must be one "
                            "connected line (merge them, or keep one feature)")
    return out


def read_path(path, *, fmt: str | None = None, timestamps=None, layer=None) -> RoadPath:
    """Read a trajectory or centreline, the format from ``fmt`` or the file's extension.

    ``.txt``/``.tum`` files with 8 columns are TUM, with 12 KITTI; ``.csv`` is
    :func:`read_csv_path`; ``.geojson``, ``.json``, ``.gpkg``, ``.shp`` are vector files.
    """
    path = Path(path)
    if not path.exists():
        raise PathError(f"{path}: no such path file; check the --path argument")
    if path.is_dir() and path.suffix.lower() != ".gdb":
        raise PathError(f"{path}: is a folder; give the trajectory or centreline file in it "
                        "to --path")
    if fmt is None:
        suffix = path.suffix.lower()
        if suffix in (".geojson", ".json", ".gpkg", ".shp", ".fgb", ".gml", ".kml"):
            fmt = "vector"
        elif suffix == ".csv":
            fmt = "csv"
        else:
            a = load_table(path, "a pose file")
            fmt = {8: "tum", 12: "kitti"}.get(a.shape[1])
            if fmt is None:
                raise PathError(f"{path}: {a.shape[1]} values a line is neither TUM (8) nor KITTI "
                                "(12); pass --path-format")
    if fmt == "tum":
        return read_tum(path)
    if fmt == "kitti":
        return read_kitti(path, timestamps)
    if fmt == "csv":
        return read_csv_path(path)
    if fmt == "vector":
        return read_vector_path(path, layer)
    raise PathError(f"unknown path format {fmt!r}; use one of {', '.join(PATH_FORMATS)}")


def _quat_to_rpy(q: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(q, axis=1)
    ok = norms > 0
    out = np.full((len(q), 3), np.nan)
    if ok.any():
        out[ok] = Rotation.from_quat(q[ok]).as_euler("xyz")
    return out


def _matrix_to_rpy(m: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(m).as_euler("xyz")


# --------------------------------------------------------------------------- cleaning


def thin_poses(xy: np.ndarray, *, min_spacing_m: float = 1.5) -> np.ndarray:
    """Indices of the poses kept when each must lie ``min_spacing_m`` from the last kept one.

    The final pose is kept too, so that the path reaches the end of the drive: it
    replaces the last kept pose when that lies within half the spacing of it. A vehicle
    that never left the first pose's radius keeps that pose alone.

    >>> thin_poses(np.array([[0., 0], [0.5, 0], [1.6, 0], [1.7, 0], [3.2, 0], [3.9, 0]]))
    array([0, 2, 5])
    """
    keep = [0]
    last = xy[0]
    for i in range(1, len(xy)):
        if np.hypot(xy[i, 0] - last[0], xy[i, 1] - last[1]) >= min_spacing_m:
            keep.append(i)
            last = xy[i]
    end = len(xy) - 1
    if len(keep) > 1 and keep[-1] != end:
        gap = np.hypot(*(xy[end] - xy[keep[-1]]))
        if gap < 0.5 * min_spacing_m:
            keep[-1] = end
        elif gap > 0:
            keep.append(end)
    return np.asarray(keep, dtype=np.int64)


def reversal_splits(xy: np.ndarray, *, angle_deg: float = 150.0,
                    turn_length_m: float = 30.0) -> list[int]:
    """Pose indices at which the direction of travel reverses (U-turns, backing up).

    A reversal is a heading change of at least ``angle_deg`` within ``turn_length_m``
    of travel; the split falls at the apex, the pose that got furthest along the
    direction of approach.
    """
    if len(xy) < 3:
        return []
    d = np.diff(xy, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    seg_s = np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))])[:-1]
    limit = np.deg2rad(angle_deg)
    splits, k = [], 1
    while k < len(heading):
        j = int(np.searchsorted(seg_s, seg_s[k] - turn_length_m, side="left"))
        window = heading[j:k + 1]
        if np.abs(window - heading[k]).max() >= limit:
            # The approach direction is the heading at the window start; the apex is the
            # pose furthest along it among the poses of the turn.
            start = j
            approach = np.array([np.cos(heading[start]), np.sin(heading[start])])
            end = min(len(xy) - 1, k + 1)
            along = (xy[start:end + 1] - xy[start]) @ approach
            apex = start + int(np.argmax(along))
            apex = min(max(apex, 1), len(xy) - 2)
            if not splits or apex > splits[-1]:
                splits.append(apex)
            # Skip past the turn: continue once the heading window no longer spans the apex.
            k = max(k + 1, int(np.searchsorted(seg_s, seg_s[apex] + turn_length_m)))
            continue
        k += 1
    return splits


def find_gaps(path: RoadPath, *, gap_distance_m: float, gap_time_s: float) -> list[Gap]:
    """Consecutive poses further apart than ``gap_distance_m`` or ``gap_time_s``."""
    if len(path) < 2:
        return []
    step = np.hypot(*np.diff(path.xy, axis=0).T)
    station = np.concatenate([[0.0], np.cumsum(step)])
    dt = None if path.time_s is None else np.diff(path.time_s)
    bad = step > gap_distance_m
    if dt is not None:
        bad |= dt > gap_time_s
    return [Gap(int(i), float(station[i]), float(step[i]), None if dt is None else float(dt[i]))
            for i in np.flatnonzero(bad)]


def clean_path(path: RoadPath, *, min_spacing_m: float = 1.5, reversal_angle_deg: float = 150.0,
               turn_length_m: float = 30.0, gap_distance_m: float = 10.0,
               gap_time_s: float = 1.0, min_pass_length_m: float = 10.0) -> CleanPath:
    """Thin, split into passes and look for gaps (car-roof study, section III-B).

    Centrelines are only thinned of repeated vertices; trajectories get the full
    treatment. Passes shorter than ``min_pass_length_m`` (the turns themselves)
    are dropped.
    """
    n = len(path)
    finite = np.isfinite(path.xy).all(axis=1)
    if not finite.all():
        raise PathError(f"{path.source}: {int((~finite).sum())} pose(s) have NaN/inf coordinates; "
                        "remove them from the path file")
    spacing = min_spacing_m if path.kind == "trajectory" else 1e-6
    if path.time_s is not None and np.any(np.diff(path.time_s) < 0):
        order = np.argsort(path.time_s, kind="stable")
        path = path.subset(order)
    kept = path.subset(thin_poses(path.xy, min_spacing_m=spacing))
    if len(kept) < 2:
        raise PathError(f"{path.source}: fewer than 2 distinct poses ({n} given, all within "
                        f"{spacing:g} m of the first); give a path along the road")
    cuts = reversal_splits(kept.xy, angle_deg=reversal_angle_deg, turn_length_m=turn_length_m)
    if cuts and path.kind != "trajectory":
        # a line without times cannot be split into passes: it would fold the frame
        along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(kept.xy, axis=0).T))])
        raise PathError(f"{path.source}: the centreline doubles back at {along[cuts[0]]:.1f} m "
                        f"along it (a turn of {reversal_angle_deg:g} deg or more within "
                        f"{turn_length_m:g} m); give a line that runs along the road once, or "
                        "a trajectory with times (it is split into passes)")
    bounds = [0] + cuts + [len(kept) - 1]
    passes = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        piece = kept.subset(slice(a, b + 1))
        if len(piece) >= 2 and piece.length_m >= min_pass_length_m:
            passes.append(piece)
    if not passes:
        passes = [kept]
    gaps = [find_gaps(p, gap_distance_m=gap_distance_m, gap_time_s=gap_time_s)
            if p.kind == "trajectory" else [] for p in passes]
    for i, g in enumerate(gaps):
        for gap in g:
            log.warning("pass %d: gap of %.1f m%s at station %.1f m", i, gap.distance_m,
                        "" if gap.duration_s is None else f" / {gap.duration_s:.2f} s",
                        gap.station_m)
    return CleanPath(passes, gaps, n - len(kept), n)


def assign_passes(gps_time: np.ndarray, passes: list[RoadPath]) -> np.ndarray:
    """Pass index of each point from its time (-1 where no pass covers it)."""
    out = np.full(len(gps_time), -1, dtype=np.int16)
    for i, p in enumerate(passes):
        if p.time_s is None:
            continue
        inside = (gps_time >= p.time_s[0]) & (gps_time <= p.time_s[-1])
        out[inside & (out < 0)] = i
    return out
