# SPDX-License-Identifier: BSD-3-Clause
"""A run on the map: one GeoPackage per survey, and rasters in the survey's CRS.

Everything here takes a :class:`~roadmetry.export.view.RunView`: the run just computed,
seen from memory, or a finished run folder read back (``roadmetry report OUTDIR``): its
summary, the tables of sections.csv and the profiles, the GeoJSON features and the
road-frame rasters. Geometry comes back to the map through the inverse of the
road frame (its nodes and normals in ``path.csv``) and is written in the survey's CRS
(:data:`LAYERS` lists what the GeoPackage holds); a survey without a CRS is written in a
local engineering CRS, with a warning.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pyogrio.raw
import rasterio
import shapely
from rasterio.transform import Affine

from roadmetry.condition.classes import CONDITIONS, condition
from roadmetry.export.files import atomic_file
from roadmetry.export.view import RunView

#: The GeoPackage's layers: name, geometry, what it holds.
LAYERS = (
    ("survey", None, "one row: software, cloud, path, points, passes, lanes, CRS, config"),
    ("path", "LineString", "the road frame's reference line (station 0 to the end)"),
    ("sections", "MultiPolygon", "every lane section with every measure and flag of sections.csv"
     " and its condition class"),
    ("deformation_regions", "MultiPolygon", "outlines with area, depths, volume, class"),
    ("markings", "LineString", "lane markings found, solid or dashed, with coverage"),
    ("cracks", "LineString", "crack centre lines with length and width (where measured)"),
    ("transverse_profiles", None, "transverse_profiles.csv: station, lane, offset, heights"),
    ("longitudinal_profiles", None, "longitudinal_profiles.csv: wheel-path heights"),
    ("layer_styles", None, "the QGIS style of `sections`: coloured by condition"),
)

def section_polygon(run: RunView, s0, s1, t0, t1, step_m: float = 1.0):
    """The map outline of the road-frame rectangle [s0, s1] x [t0, t1]: its long sides
    sampled every ``step_m`` so that it follows the road's curves."""
    n = max(2, int(np.ceil((s1 - s0) / step_m)) + 1)
    ss = np.linspace(s0, s1, n)
    s_ring = np.concatenate([ss, ss[::-1], ss[:1]])
    t_ring = np.concatenate([np.full(n, t0), np.full(n, t1), [t0]])
    x, y = run.world(s_ring, t_ring)
    shape = shapely.make_valid(shapely.Polygon(np.column_stack([x, y])))
    # a sharp curve can fold the inner side over itself: the areas are kept, the folds'
    # lines dropped, so that the layer holds polygons only
    parts = [p for p in shapely.get_parts(shape) if p.geom_type in ("Polygon",
                                                                    "MultiPolygon")]
    return shapely.multipolygons(shapely.get_parts(parts)) if parts else \
        shapely.MultiPolygon()


def _column(rows, name):
    """A CSV column as a float array when every value reads as a number (blank: NaN),
    an int array for whole-number columns, else as strings."""
    values = [r[name] for r in rows]
    try:
        arr = np.array([float(v) if v != "" else np.nan for v in values])
    except ValueError:
        return np.array(values, dtype=object)
    if name in ("lane", "passes", "rut_passes", "pass_count", "pass") or name.startswith("rank_"):
        if np.isfinite(arr).all():
            return arr.astype(np.int64)
    return arr


def _qml() -> str:
    cats, syms = [], []
    for k, (name, label, rgb) in enumerate(CONDITIONS):
        cats.append(f'<category symbol="{k}" value="{name}" label="{name} ({label})" '
                    'render="true"/>')
        syms.append(
            f'<symbol type="fill" name="{k}" alpha="0.85" clip_to_extent="1" force_rhr="0">'
            '<layer class="SimpleFill" enabled="1" pass="0" locked="0"><Option type="Map">'
            f'<Option name="color" type="QString" value="{rgb},255"/>'
            '<Option name="outline_color" type="QString" value="60,60,60,255"/>'
            '<Option name="outline_width" type="QString" value="0.1"/>'
            '<Option name="outline_width_unit" type="QString" value="MM"/>'
            '<Option name="style" type="QString" value="solid"/></Option></layer></symbol>')
    return ("<!DOCTYPE qgis PUBLIC 'http://mrcc.com/qgis.dtd' 'SYSTEM'>"
            '<qgis version="3.28.0" styleCategories="Symbology">'
            '<renderer-v2 type="categorizedSymbol" attr="condition" symbollevels="0" '
            'forceraster="0" enableorderby="0"><categories>' + "".join(cats) +
            "</categories><symbols>" + "".join(syms) + "</symbols></renderer-v2></qgis>")


def write_geopackage(run: RunView, path) -> list[str]:
    """Write the GeoPackage of :data:`LAYERS` to ``path`` (a new file: written under a
    temporary name, then renamed). Returns the layers written."""
    if run.crs is None:
        warnings.warn(f"{run.summary.get('cloud', run.source)}: the survey has no CRS; the "
                      "GeoPackage and map rasters are in a local engineering CRS (metres). "
                      "Give the cloud's CRS with --set read.crs=EPSG:... to place them on the "
                      "map", stacklevel=2)
    with atomic_file(path, overwrite=True, fresh=True) as tmp:
        return _fill_geopackage(run, tmp)


def _fill_geopackage(run: RunView, tmp: Path) -> list[str]:
    crs = run.crs_wkt()
    written = []

    def table(layer, rows, names=None, geometry=None, geometry_type=None, extra=(),
              text=False):
        names = list(names if names is not None else (rows[0].keys() if rows else []))
        data = [np.array([r[n] for r in rows], dtype=object) if text else _column(rows, n)
                for n in names]
        for name, values in extra:
            names.append(name)
            data.append(values)
        if not names:
            names, data = ["empty"], [np.zeros(len(geometry) if geometry is not None else 0)]
        pyogrio.raw.write(str(tmp), geometry, data, names, layer=layer, driver="GPKG",
                          geometry_type=geometry_type, crs=crs if geometry is not None else None,
                          append=tmp.exists(), promote_to_multi=geometry_type == "MultiPolygon")
        written.append(layer)

    s = run.summary
    cfg = run.config_text
    meta = {"software": s.get("software", ""), "cloud": str(s.get("cloud", "")),
            "path": str(s.get("path", "")), "format": s.get("format", ""),
            "points": str(s.get("points", "")), "passes": str(len(s.get("pass_ids", [])) or
                                                              s.get("passes", 1)),
            "lanes": str(s.get("lanes", "")), "lanes_source": s.get("lanes_source", ""),
            "crs": s.get("crs") if s.get("crs") not in (None, "none") else
                "local (none given)", "frame_length_m":
                str(s.get("frame_length_m", "")), "config": cfg}
    table("survey", [meta], text=True)

    f = run.frame
    x, y = run.world(f.station_m, np.zeros_like(f.station_m))
    line = shapely.LineString(np.column_stack([x, y]))
    table("path", [{"length_m": f"{f.length_m:.3f}"}], geometry=shapely.to_wkb([line]),
          geometry_type="LineString")

    rows = run.table("sections.csv") or []
    polys = [section_polygon(run, float(r["s_start_m"]), float(r["s_end_m"]),
                             float(r["t_right_m"]), float(r["t_left_m"])) for r in rows]
    table("sections", rows, geometry=shapely.to_wkb(polys) if rows else None,
          geometry_type="MultiPolygon",
          extra=[("condition", np.array([condition(r.get("mci")) for r in rows],
                                        dtype=object))])

    for layer, fname, gtype in (("deformation_regions", "deformation_regions.geojson",
                                 "MultiPolygon"), ("markings", "markings.geojson",
                                                   "LineString"),
                                ("cracks", "cracks.geojson", "LineString")):
        feats = run.feature_list(fname)
        if not feats:
            continue
        props = [{k: ("" if v is None else str(v)) for k, v in ft["properties"].items()}
                 for ft in feats]
        geoms = [shapely.geometry.shape(ft["geometry"]) for ft in feats]
        table(layer, props, geometry=shapely.to_wkb(geoms), geometry_type=gtype)

    for layer, fname in (("transverse_profiles", "transverse_profiles.csv"),
                         ("longitudinal_profiles", "longitudinal_profiles.csv")):
        rows = run.table(fname)
        if rows is not None:
            table(layer, rows)

    style = {"f_table_catalog": "", "f_table_schema": "", "f_table_name": "sections",
             "f_geometry_column": "geom", "styleName": "condition",
             "styleQML": _qml(), "styleSLD": "", "description":
                 "sections coloured by condition (MCI rating)", "owner": "", "ui": "",
             "update_time": ""}
    table("layer_styles", [style], extra=[("useAsDefault", np.array([True]))], text=True)
    return written


def write_map_rasters(run: RunView, folder, *, cell_m: float = 0.25) -> list[str]:
    """height_map.tif, deviation_map.tif, density_map.tif (and where the cracks were
    measured cracking_map.tif) in ``folder``: the road-frame rasters (``height.tif``,
    ``deviation.tif``, ``density.tif``, ``cracking.tif``) resampled into the survey's CRS
    on a ``cell_m`` grid (in the CRS's units x ``xy_unit_m``); each map cell takes the
    road-frame cell its centre falls in (nearest: the values stay measured ones)."""

    folder = Path(folder)
    written = []
    f = run.frame
    # the map extent: the frame's outline
    ss = np.linspace(0, f.length_m, max(2, int(f.length_m) + 1))
    bx, by = [], []
    for side in (-f.half_width_m, f.half_width_m):
        x, y = run.world(ss, np.full_like(ss, side))
        bx.append(x)
        by.append(y)
    bx, by = np.concatenate(bx), np.concatenate(by)
    cell = cell_m / run.xy_unit_m
    x0, y1 = np.floor(bx.min() / cell) * cell, np.ceil(by.max() / cell) * cell
    nx = int(np.ceil((bx.max() - x0) / cell)) + 1
    ny = int(np.ceil((y1 - by.min()) / cell)) + 1
    transform = Affine(cell, 0.0, x0, 0.0, -cell, y1)
    # road-frame coordinates of every map cell centre, row by row of the map
    s_map = np.full((ny, nx), np.nan)
    t_map = np.full((ny, nx), np.nan)
    xc = x0 + (np.arange(nx) + 0.5) * cell
    for r0 in range(0, ny, 256):
        rows = np.arange(r0, min(ny, r0 + 256))
        yc = y1 - (rows + 0.5) * cell
        gx, gy = np.meshgrid(xc, yc)
        s_, t_, ok = f.to_road(gx.ravel() * run.xy_unit_m, gy.ravel() * run.xy_unit_m)
        s_map[rows] = np.where(ok, s_, np.nan).reshape(gx.shape)
        t_map[rows] = np.where(ok, t_, np.nan).reshape(gx.shape)
    crs = run.crs_wkt()
    for name in ("height", "deviation", "density", "cracking"):
        g = run.raster(f"{name}.tif")
        if g is None:
            continue
        band = next(iter(g.stats))
        values = g.stats[band]
        sp = g.spec
        i = np.floor((s_map - sp.s0_m) / sp.cell_s_m)
        j = np.floor((t_map - sp.t0_m) / sp.cell_t_m)
        ok = np.isfinite(i) & np.isfinite(j) & (i >= 0) & (i < sp.n_s) & (j >= 0) & \
            (j < sp.n_t)
        out = np.full((ny, nx), np.nan, dtype=np.float32)
        out[ok] = values[i[ok].astype(int), j[ok].astype(int)]
        dst = folder / f"{name}_map.tif"
        with atomic_file(dst, overwrite=True, fresh=True) as tmp, \
                rasterio.open(tmp, "w", driver="GTiff", width=nx, height=ny, count=1,
                              dtype="float32", nodata=np.nan, crs=crs, transform=transform,
                              compress="deflate", predictor=3) as ds:
            ds.write(out, 1)
            ds.set_band_description(1, band)
        written.append(dst.name)
    return written
