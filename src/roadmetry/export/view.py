# SPDX-License-Identifier: BSD-3-Clause
"""A run as the GeoPackage, the map rasters and the report see it: its summary, road
frame, CRS and configuration, and its tables, features and rasters by the name of the
file that holds them.

A run just computed is seen from memory (:func:`run_view`, built by the orchestrator from
the stages' results through the same row and feature builders that write the files, so
its values are the files' to the last printed digit); a finished run folder is read back
(:func:`open_run`, for ``roadmetry report OUTDIR``). Either way each table, feature list
or raster is built on first use.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pyproj import CRS

from roadmetry.errors import InputError
from roadmetry.export.grid import read_grid_tiff
from roadmetry.road.frame import RoadFrame
from roadmetry.surface.grid import SurfaceGrid

LOCAL_CRS_WKT = ('ENGCRS["roadmetry local survey frame",EDATUM["survey site"],'
                 'CS[Cartesian,2],AXIS["easting (X)",east,ORDER[1],LENGTHUNIT["metre",1]],'
                 'AXIS["northing (Y)",north,ORDER[2],LENGTHUNIT["metre",1]]]')


@dataclass
class RunView:
    """A run: ``summary`` (summary.json), ``frame`` (metres), ``xy_unit_m`` (the CRS's
    unit), ``crs`` (a pyproj CRS or None), ``config_text`` (config.yaml) and the loaders of
    its tables (file name -> rows of strings, as the CSV holds them), features (GeoJSON
    file name -> features) and rasters (GeoTIFF file name -> grid). ``source``: the run's
    folder, or what it was computed from, for messages."""

    summary: dict
    frame: RoadFrame
    xy_unit_m: float
    crs: object | None
    config_text: str = ""
    source: object = None
    tables: dict[str, Callable[[], list[dict]]] = field(default_factory=dict)
    features: dict[str, Callable[[], list[dict]]] = field(default_factory=dict)
    rasters: dict[str, Callable[[], SurfaceGrid]] = field(default_factory=dict)
    _cache: dict = field(default_factory=dict, repr=False)

    def world(self, s, t):
        """Road (s, t) in metres -> map (x, y) in the CRS's units. Offsets are clamped into
        the frame's width; stations past its ends (cell outlines and the last section reach
        past them) go on straight along the path's direction at that end, so that an
        outline there keeps its area."""
        f = self.frame
        s = np.asarray(s, dtype=float)
        inside = np.clip(s, 0.0, f.length_m)
        t = np.clip(np.asarray(t, dtype=float), -f.half_width_m, f.half_width_m)
        x, y = f.to_world(inside.ravel(), t.ravel())
        past = (s - inside).ravel()
        if np.any(past != 0):
            step = min(0.5, f.length_m)
            ex, ey = f.to_world(np.array([0.0, step, f.length_m - step, f.length_m]),
                                np.zeros(4))
            ends = np.array([[ex[1] - ex[0], ey[1] - ey[0]], [ex[3] - ex[2], ey[3] - ey[2]]])
            ends /= np.hypot(ends[:, 0], ends[:, 1])[:, None]
            d = ends[(past > 0).astype(int)]
            x = x + past * d[:, 0]
            y = y + past * d[:, 1]
        return (x / self.xy_unit_m).reshape(s.shape), (y / self.xy_unit_m).reshape(s.shape)

    def crs_wkt(self) -> str:
        return self.crs.to_wkt() if self.crs is not None else LOCAL_CRS_WKT

    def table(self, name: str) -> list[dict] | None:
        """The rows of table ``name`` (e.g. ``sections.csv``), None where the run has none."""
        return self._get("table", self.tables, name)

    def feature_list(self, name: str) -> list[dict]:
        """The features of ``name`` (e.g. ``markings.geojson``); none where absent."""
        return self._get("features", self.features, name) or []

    def raster(self, name: str) -> SurfaceGrid | None:
        """The road-frame raster ``name`` (e.g. ``deviation.tif``), None where absent."""
        return self._get("raster", self.rasters, name)

    def _get(self, kind, loaders, name):
        key = (kind, name)
        if key not in self._cache:
            self._cache[key] = loaders[name]() if name in loaders else None
        return self._cache[key]


#: path.csv: the road frame's nodes (station, map coordinates in the CRS's units, unit left
#: normal), as written and read back.
PATH_HEADER = ("s_m", "x", "y", "normal_x", "normal_y")
PATH_FORMATS = ("{:.4f}", "{:.4f}", "{:.4f}", "{:.6f}", "{:.6f}")


def path_table(frame: RoadFrame, xy_unit_m: float):
    """path.csv of ``frame`` as a (header, rows) table."""
    xy = frame.nodes / xy_unit_m
    table = np.column_stack([frame.station_m, xy, frame.normals])
    return list(PATH_HEADER), ([f.format(v) for f, v in zip(PATH_FORMATS, row)]
                               for row in table)


def frame_from_path(table, xy_unit_m: float, half_width_m: float) -> RoadFrame:
    """The road frame of path.csv's numbers (an (n, 5) array: station, x, y, normal)."""
    table = np.asarray(table, dtype=np.float64)
    normals = table[:, 3:5] / np.hypot(table[:, 3], table[:, 4])[:, None]
    return RoadFrame.from_nodes(table[:, 1:3] * xy_unit_m, normals, table[:, 0],
                                half_width_m=half_width_m)


def recorded_frame(frame: RoadFrame, xy_unit_m: float) -> RoadFrame:
    """``frame`` as path.csv records it (nodes to 0.1 mm of the CRS's unit, normals to
    1e-6): the map geometry of a run is then the same drawn from memory as drawn again
    from its folder by ``roadmetry report``."""
    _, rows = path_table(frame, xy_unit_m)
    return frame_from_path([[float(v) for v in row] for row in rows], xy_unit_m,
                           frame.half_width_m)


def read_csv(path: Path) -> list[dict]:
    with open(path, encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def crs_of(summary: dict):
    """The survey's CRS from its summary (WKT first, then the label); None without."""
    if summary.get("crs_wkt"):
        return CRS.from_wkt(summary["crs_wkt"])
    if summary.get("crs") and summary["crs"] != "none":
        return CRS.from_user_input(summary["crs"])
    return None


def open_run(folder) -> RunView:
    """The finished run in ``folder``; InputError naming what is missing otherwise."""
    folder = Path(folder)
    need = [n for n in ("summary.json", "path.csv", "sections.csv") if not (folder / n).exists()]
    if need:
        raise InputError(f"{folder}: not a finished `roadmetry run` folder ({', '.join(need)} "
                         "missing); run `roadmetry run CLOUD -o " + str(folder) + "` first")
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    unit = float(summary.get("xy_unit_m", 1.0))
    frame = frame_from_path(np.loadtxt(folder / "path.csv", delimiter=",", skiprows=1,
                                       ndmin=2), unit, float(summary["half_width_m"]))
    cfg = folder / "config.yaml"
    view = RunView(summary, frame, unit, crs_of(summary),
                   cfg.read_text(encoding="utf-8") if cfg.exists() else "", folder)
    for p in sorted(folder.glob("*.csv")) + sorted(folder.glob("compare/*.csv")):
        view.tables[p.relative_to(folder).as_posix()] = lambda p=p: read_csv(p)
    for p in sorted(folder.glob("*.geojson")):
        view.features[p.name] = \
            lambda p=p: json.loads(p.read_text(encoding="utf-8"))["features"]
    for name in ("height.tif", "deviation.tif", "density.tif", "cracking.tif"):
        if (folder / name).exists():
            view.rasters[name] = lambda p=folder / name: read_grid_tiff(p)
    return view
