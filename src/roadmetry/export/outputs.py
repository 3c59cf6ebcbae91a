# SPDX-License-Identifier: BSD-3-Clause
"""The run's measures as files: sections.csv, the section, transverse and longitudinal
profiles (CSV, and an ERD per lane for ProVAL), lanes.csv, markings.geojson, the
deformation regions (CSV and GeoJSON), pass_alignment.csv, and the deviation, height and
density rasters of the road frame.

Numbers are written with 3 decimals (heights of the longitudinal profiles with 5, profile
heights in mm with 2); an empty field is a value that could not be measured.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import shapely

from roadmetry.condition.sections import COLUMNS, RANKED, SectionTable
from roadmetry.export.grid import GridTiffWriter
from roadmetry.io.profile import Profile, write_erd
from roadmetry.measures.profiles import LongitudinalProfiles, TransverseProfiles
from roadmetry.road.frame import RoadFrame
from roadmetry.surface.grid import GridSpec, SurfaceGrid
from roadmetry.surface.lanes import LaneLayout
from roadmetry.surface.survey_grid import SurveyGrids, spec_of


def format_value(v, decimals: int = 3) -> str:
    """A table value as the CSV files write it: empty for None and NaN, integers as they
    are, numbers with ``decimals`` decimals.

    >>> format_value(1.23456), format_value(float("nan")), format_value(7), format_value("a")
    ('1.235', '', '7', 'a')
    """
    if isinstance(v, str):
        return v
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return ""
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return f"{float(v):.{decimals}f}"


def write_table(path: Path, table) -> None:
    """A (header, rows) table as CSV (every field already formatted)."""
    header, rows = table
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(",".join(header) + "\n")
        for row in rows:
            fh.write(",".join(row) + "\n")


def as_dicts(table) -> list[dict]:
    """A (header, rows) table as the rows a CSV reader gives: one dict of strings a row."""
    header, rows = table
    return [dict(zip(header, row)) for row in rows]


def alignment_table(alignment: dict):
    """pass_alignment.csv: every pass's corrections per window centre."""
    f = format_value
    header = ["pass", "s_m", "dt_mm", "dz_mm", "roll_pct", "rms_before_mm", "rms_after_mm",
              "sharpness"]
    rows = ([str(p), f"{c.s_m[i]:.2f}", f"{1000 * c.dt_m[i]:.2f}", f"{1000 * c.dz_m[i]:.2f}",
             f"{100 * c.roll[i]:.4f}", f(1000 * c.rms_before_m[i]), f(1000 * c.rms_after_m[i]),
             f(c.sharpness[i])]
            for p, c in sorted(alignment.items()) for i in range(len(c.s_m)))
    return header, rows


def sections_table(table: SectionTable):
    """sections.csv: a row per lane section, the :data:`~roadmetry.condition.sections.COLUMNS`
    and the ranks."""
    cols = list(COLUMNS) + [f"rank_{n}" for n in RANKED]
    return cols, ([format_value(r[c]) for c in cols] for r in table.rows)


def _section_fields(r) -> list[str]:
    return [f"{r['section_m']:g}", str(r["lane"]), f"{r['s_start_m']:.3f}", f"{r['s_end_m']:.3f}"]


def section_profiles_table(table: SectionTable):
    """section_profiles.csv: each section's smoothed profile (mm) inside its lane."""
    header = ["section_m", "lane", "s_start_m", "s_end_m", "t_m", "height_mm"]
    rows = (_section_fields(r) + [f"{tt:.3f}", f"{1000 * zz:.2f}"]
            for r, prof in zip(table.rows, table.profiles) if prof is not None
            for tt, zz in zip(*prof))
    return header, rows


def section_passes_table(table: SectionTable, t_m):
    """section_profiles_passes.csv: each pass's profile of each section; None without
    passes."""
    if not any(table.pass_profiles):
        return None
    header = ["section_m", "lane", "s_start_m", "s_end_m", "pass", "t_m", "height_mm"]

    def rows():
        for r, by_pass in zip(table.rows, table.pass_profiles):
            lo, hi = r["t_right_m"], r["t_left_m"]
            tt = t_m[(t_m >= lo) & (t_m <= hi)]
            for p, q in by_pass:
                for ti, zi in zip(tt, q):
                    if np.isfinite(zi):
                        yield _section_fields(r) + [str(p), f"{ti:.3f}", f"{1000 * zi:.2f}"]
    return header, rows()


def transverse_table(profiles: TransverseProfiles, s_m, t_m):
    """transverse_profiles.csv: every lane's profile at every station, with the passes'
    mean, standard deviation and count."""
    header = ["s_m", "lane", "t_m", "height_mm", "pass_mean_mm", "pass_std_mm", "pass_count"]
    f = format_value

    def rows():
        for k, rel in enumerate(profiles.relative):
            passes = [rp[k] for rp in profiles.relative_pass.values()]
            stack = np.array(passes) if passes else None
            for i in range(len(s_m)):
                ok = np.isfinite(rel[i])
                if not ok.any():
                    continue
                for j in np.flatnonzero(ok):
                    if stack is not None:
                        v = stack[:, i, j]
                        v = v[np.isfinite(v)]
                        mean = f(1000 * v.mean()) if v.size else ""
                        std = f(1000 * v.std(ddof=1)) if v.size > 1 else ""
                        n = str(v.size)
                    else:
                        mean, std, n = f(1000 * rel[i, j]), "", "1"
                    yield [f"{s_m[i]:.3f}", str(k + 1), f"{t_m[j]:.3f}",
                           f"{1000 * rel[i, j]:.2f}", mean, std, n]
    return header, rows()


def longitudinal_table(profiles: LongitudinalProfiles, n_lanes: int):
    """longitudinal_profiles.csv: both wheel paths' offsets and heights of every lane at
    every station; None without profiles."""
    if not profiles.tracks:
        return None
    fs = profiles.stations_m
    header = ["s_m", "lane", "right_t_m", "right_z_m", "left_t_m", "left_z_m"]

    def rows():
        for k in range(n_lanes):
            (tr, zr), (tl, zl) = profiles.tracks[(k, "right")], profiles.tracks[(k, "left")]
            for i in range(len(fs)):
                yield [f"{fs[i]:.3f}", str(k + 1), f"{tr[i]:.3f}", format_value(zr[i], 5),
                       f"{tl[i]:.3f}", format_value(zl[i], 5)]
    return header, rows()


def write_erds(profiles: LongitudinalProfiles, n_lanes: int, folder: Path) -> list[str]:
    """longitudinal_lane<k>.erd: each lane's wheel paths for ProVAL, left first (ProVAL's
    order; the header's SHORTNAM names them)."""
    written = []
    for k in range(n_lanes):
        (_, zr), (_, zl) = profiles.tracks[(k, "right")], profiles.tracks[(k, "left")]
        write_erd(folder / f"longitudinal_lane{k + 1}.erd",
                  Profile(profiles.stations_m, (zl, zr), ("left", "right")),
                  title=f"roadmetry lane {k + 1} wheel paths")
        written.append(f"longitudinal_lane{k + 1}.erd")
    return written


def lanes_table(lanes: LaneLayout, s_m):
    """lanes.csv: every lane edge's offset at every station."""
    header = ["s_m"] + [f"edge_{e}_t_m" for e in range(lanes.edges_m.shape[1])]
    return header, ([f"{s_m[i]:.3f}"] + [f"{v:.3f}" for v in lanes.edges_m[i]]
                    for i in range(len(s_m)))


def regions_table(regions):
    """deformation_regions.csv: each region's measures and extent in the road frame."""
    header = ["id", "kind", "area_m2", "max_depth_mm", "mean_depth_mm", "volume_m3", "s_m",
              "t_m", "length_m", "width_m", "s_min_m", "s_max_m", "t_min_m", "t_max_m"]

    def row(r):
        b = r.polygon.bounds
        return [str(r.id), str(r.kind), f"{r.area_m2:.3f}", f"{r.max_depth_mm:.2f}",
                f"{r.mean_depth_mm:.2f}", f"{r.volume_m3:.5f}", f"{r.s_m:.2f}", f"{r.t_m:.3f}",
                f"{r.length_m:.2f}", f"{r.width_m:.2f}", f"{b[0]:.2f}", f"{b[2]:.2f}",
                f"{b[1]:.3f}", f"{b[3]:.3f}"]
    return header, (row(r) for r in regions)


def crack_table(cracks):
    """cracks.csv: each crack's centre line found (between junctions and ends) in the road
    frame, its length and mean width."""
    header = ["id", "s_start_m", "t_start_m", "s_end_m", "t_end_m", "length_m", "width_mm"]
    rows = ([str(i), f"{p[0, 0]:.3f}", f"{p[0, 1]:.3f}", f"{p[-1, 0]:.3f}", f"{p[-1, 1]:.3f}",
             f"{length:.3f}", f"{width:.1f}"]
            for i, (p, length, width) in enumerate(zip(cracks.lines, cracks.line_length_m,
                                                       cracks.line_width_mm), start=1))
    return header, rows


def crack_features(cracks, world) -> list[dict]:
    """cracks.geojson: each crack's centre line on the map with its length and width."""
    return [{"type": "Feature", "properties": {"id": i, "length_m": round(length, 3),
                                               "width_mm": round(width, 1)},
             "geometry": {"type": "LineString", "coordinates": world(p[:, 0], p[:, 1])}}
            for i, (p, length, width) in enumerate(zip(cracks.lines, cracks.line_length_m,
                                                       cracks.line_width_mm), start=1)]


def cracking_raster(cracks) -> SurfaceGrid:
    """cracking.tif: the mesh's cells in the road frame, each with the share of it the mesh
    rule counts cracked and the crack length in it (NaN where not imaged)."""
    n_s, n_t = cracks.branches.shape
    spec = GridSpec(0.0, cracks.cell_m, n_s, cracks.t0_m, cracks.cell_m, n_t)
    seen = cracks.area_m2 > 0
    return SurfaceGrid(spec, {"cracked_share": np.where(seen, cracks.counted_share(), np.nan),
                              "crack_length_m": np.where(seen, cracks.length_m, np.nan)})


def world_coordinates(frame: RoadFrame, xy_unit_m: float):
    """A function of road-frame (s, t) giving [x, y] pairs on the map in the survey CRS's
    units; cell outlines reaching half a cell past the frame's ends and sides are clamped
    in."""
    def world(ss, tt):
        ss = np.clip(np.asarray(ss, dtype=float), 0.0, frame.length_m)
        tt = np.clip(np.asarray(tt, dtype=float), -frame.half_width_m, frame.half_width_m)
        x, y = frame.to_world(ss, tt)
        return np.column_stack([x / xy_unit_m, y / xy_unit_m]).tolist()
    return world


def marking_features(lanes: LaneLayout, s_m, world) -> list[dict]:
    """markings.geojson: each marking found, as a line on the map."""
    features = []
    for m_id, m in enumerate(lanes.markings, start=1):
        ok = np.isfinite(m.t_m)
        features.append({"type": "Feature", "properties": {
            "id": m_id, "kind": m.kind, "coverage": round(m.coverage, 3),
            "s_start_m": m.s_start_m, "s_end_m": m.s_end_m, "mean_t_m": round(m.mean_t_m, 3)},
            "geometry": {"type": "LineString", "coordinates": world(s_m[ok], m.t_m[ok])}})
    return features


def region_features(regions, world) -> list[dict]:
    """deformation_regions.geojson: each region's outline on the map with its measures."""
    return [{"type": "Feature", "properties": {
        "id": r.id, "kind": r.kind, "area_m2": round(r.area_m2, 3),
        "max_depth_mm": round(r.max_depth_mm, 2), "mean_depth_mm": round(r.mean_depth_mm, 2),
        "volume_m3": round(r.volume_m3, 5), "s_m": round(r.s_m, 2), "t_m": round(r.t_m, 3)},
        "geometry": _world_geometry(r.polygon, world)} for r in regions]


def write_features(path: Path, features: list[dict], crs) -> None:
    """A GeoJSON FeatureCollection, naming ``crs`` (a pyproj CRS) where there is one."""
    doc = {"type": "FeatureCollection", "features": features}
    if crs:
        doc["crs"] = {"type": "name", "properties": {"name": crs.to_string()}}
    path.write_text(json.dumps(doc), encoding="utf-8")


def frame_rasters(grids: SurveyGrids, deviation_stations_m, reference_m,
                  deviation_m) -> dict[str, SurfaceGrid]:
    """deviation.tif (deviation and reference), height.tif (the fine grid's heights, or
    the 1 m grid's) and density.tif (points per m2 of the 1 m grid), in the road frame
    (put on the map by :func:`roadmetry.export.gpkg.write_map_rasters`)."""
    t = grids.t_m
    spec = spec_of(deviation_stations_m, t)
    z_f = grids.fine_z if grids.fine_z is not None else grids.stats["z_median_m"]
    g_spec = spec_of(grids.stations_m, t)
    area = g_spec.cell_s_m * g_spec.cell_t_m
    return {"deviation.tif": SurfaceGrid(spec, {"deviation_m": deviation_m,
                                                "reference_m": reference_m}),
            "height.tif": SurfaceGrid(spec, {"height_m": z_f}),
            "density.tif": SurfaceGrid(g_spec, {"points_per_m2": grids.stats["count"] / area})}


def write_raster(path: Path, grid: SurfaceGrid) -> None:
    """A road-frame raster as a GeoTIFF (:class:`~roadmetry.export.grid.GridTiffWriter`)."""
    with GridTiffWriter(path, grid.spec, grid.names) as w:
        w.write(grid)


def _world_geometry(poly, world):
    """A region's outline from (s, t) onto the map, as valid GeoJSON geometry."""
    polys = list(poly.geoms) if hasattr(poly, "geoms") else [poly]
    mapped = []
    for p in polys:
        rings = [world(*np.asarray(p.exterior.coords).T)] + \
            [world(*np.asarray(r.coords).T) for r in p.interiors]
        mapped.append(shapely.make_valid(shapely.Polygon(rings[0], rings[1:])))
    geom = shapely.make_valid(shapely.union_all(mapped))
    if geom.geom_type not in ("Polygon", "MultiPolygon"):  # drop slivers of lower dimension
        parts = [g for g in getattr(geom, "geoms", [geom]) if g.geom_type == "Polygon"]
        for g in getattr(geom, "geoms", []):
            parts += [q for q in getattr(g, "geoms", []) if q.geom_type == "Polygon"]
        geom = shapely.MultiPolygon(parts) if len(parts) != 1 else parts[0]
    return shapely.geometry.mapping(geom)
