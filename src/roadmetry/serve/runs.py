# SPDX-License-Identifier: BSD-3-Clause
"""What the map reads from a survey's run folder (the folder the database records):
the section's transverse profiles (the section's profile and each pass's), the
longitudinal profiles, the deformation regions and the map rasters (height, deviation,
density in the survey's CRS).

Only the files named here are read, from the folder the database gives for a survey; no
name from a request ever becomes part of a path.
"""

from __future__ import annotations

import csv
import functools
import io
import json
from pathlib import Path

import matplotlib
import matplotlib.image
import numpy as np
import rasterio
import shapely
from rasterio.enums import Resampling
from rasterio.transform import Affine
from rasterio.vrt import WarpedVRT

#: Rasters a run writes that the map can show: name -> (file, what it is, colour map).
RASTERS = {"height": ("height_map.tif", "height of the road surface, m", "viridis"),
           "deviation": ("deviation_map.tif", "deviation from the reference surface, m",
                         "RdBu"),
           "density": ("density_map.tif", "points per m2", "magma"),
           "cracking": ("cracking_map.tif", "share of each 0.5 m cell counted cracked",
                        "Oranges")}


def _csv(path: Path):
    if not path.is_file():
        return []
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _num(v) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if np.isfinite(f) else None


def transverse(folder: Path | None, *, lane: int, section_m: float,
               s_start_m: float) -> dict:
    """The section's transverse profile (section_profiles.csv) and each pass's
    (section_profiles_passes.csv), offsets in m and heights in mm."""
    out = {"t_m": [], "height_mm": [], "passes": {}, "available": False}
    if folder is None:
        return out

    def ours(r):
        return (int(float(r["lane"])) == lane and abs(float(r["section_m"]) - section_m) < 1e-6
                and abs(float(r["s_start_m"]) - s_start_m) < 1e-6)

    for r in _csv(folder / "section_profiles.csv"):
        if ours(r):
            out["t_m"].append(_num(r["t_m"]))
            out["height_mm"].append(_num(r["height_mm"]))
    for r in _csv(folder / "section_profiles_passes.csv"):
        if ours(r):
            p = out["passes"].setdefault(str(r["pass"]), {"t_m": [], "height_mm": []})
            p["t_m"].append(_num(r["t_m"]))
            p["height_mm"].append(_num(r["height_mm"]))
    out["available"] = bool(out["t_m"])
    return out


def longitudinal(folder: Path | None, *, lane: int, max_points: int = 4000) -> dict:
    """Both wheel paths' profiles of a lane (longitudinal_profiles.csv), heights in mm
    about their mean, every k-th sample so that at most ``max_points`` are sent."""
    out = {"s_m": [], "right_mm": [], "left_mm": [], "step": 1, "available": False}
    if folder is None:
        return out
    rows = [r for r in _csv(folder / "longitudinal_profiles.csv")
            if int(float(r["lane"])) == lane]
    if not rows:
        return out
    step = max(1, int(np.ceil(len(rows) / max_points)))
    rows = rows[::step]
    s = np.array([_num(r["s_m"]) for r in rows], dtype=float)
    out.update(s_m=[round(v, 3) for v in s], step=step, available=True)
    for side in ("right", "left"):
        z = np.array([_num(r[f"{side}_z_m"]) if _num(r[f"{side}_z_m"]) is not None
                      else np.nan for r in rows])
        z = 1000 * (z - np.nanmean(z)) if np.isfinite(z).any() else z
        out[f"{side}_mm"] = [round(float(v), 2) if np.isfinite(v) else None for v in z]
    return out


def regions(folder: Path | None) -> list[tuple]:
    """The run's deformation regions: (shapely polygon in the run's CRS, properties)."""
    if folder is None:
        return []
    path = folder / "deformation_regions.geojson"
    if not path.is_file():
        return []
    data = json.loads(path.read_text(encoding="utf-8"))
    out = []
    for f in data.get("features", []):
        g = shapely.geometry.shape(f["geometry"]) if f.get("geometry") else None
        if g is not None and not g.is_empty:
            out.append((g, dict(f.get("properties") or {})))
    return out


def rasters(folder: Path | None) -> list[str]:
    """The map's raster layers present in the run folder."""
    if folder is None:
        return []
    return [name for name, (file, _, _) in RASTERS.items() if (folder / file).is_file()]


@functools.lru_cache(maxsize=256)
def raster_range(folder: Path, name: str) -> tuple[float, float]:
    """The colour scale of a run's raster: its 2nd to 98th percentile (deviations
    symmetric about zero, at most +-30 mm), from a reduced read."""
    with rasterio.open(folder / RASTERS[name][0]) as src:
        k = max(1, int(max(src.width, src.height) // 1024))
        band = src.read(1, out_shape=(max(1, src.height // k), max(1, src.width // k)),
                        masked=True).astype(float).filled(np.nan)
    v = band[np.isfinite(band)]
    if not v.size:
        return 0.0, 1.0
    lo, hi = np.percentile(v, [2, 98])
    if name == "deviation":
        lim = float(min(max(abs(lo), abs(hi), 1e-3), 0.03))
        return -lim, lim
    return float(lo), float(max(hi, lo + 1e-3))


def raster_tile(folder: Path, name: str, bounds_3857, size: int = 256):
    """Raster ``name`` of the run over a tile's bounds (EPSG:3857) as RGBA (size, size,
    4) uint8: the band warped onto the tile (nearest cell) and coloured, no-data
    transparent; None where the raster does not reach the tile."""
    file, _, cmap = RASTERS[name]
    x0, _, x1, y1 = bounds_3857
    tile = Affine((x1 - x0) / size, 0.0, x0, 0.0, -(x1 - x0) / size, y1)
    with rasterio.open(folder / file) as src, \
            WarpedVRT(src, crs="EPSG:3857", transform=tile, width=size, height=size,
                      resampling=Resampling.nearest) as vrt:
        band = vrt.read(1, masked=True).astype(float).filled(np.nan)
    mask = ~np.isfinite(band)
    if mask.all():
        return None
    lo, hi = raster_range(folder, name)
    rgba = matplotlib.colormaps[cmap]((np.clip(band, lo, hi) - lo) / (hi - lo))
    rgba[mask, 3] = 0
    return (255 * rgba).astype(np.uint8)


def over(images) -> bytes:
    """RGBA tiles drawn one over the other (the later on top), as PNG."""
    out = images[0].copy()
    for img in images[1:]:
        top = img[..., 3] > 0
        out[top] = img[top]
    buf = io.BytesIO()
    matplotlib.image.imsave(buf, out, format="png")
    return buf.getvalue()
