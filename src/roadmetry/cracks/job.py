# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry cracks``: crack maps of pavement images.

:func:`find_cracks` takes a grey image and its pixel size: the crack probability (the
U-Net, :mod:`roadmetry.cracks.unet`, or the classical detector,
:mod:`roadmetry.cracks.ridge`), the mask, the crack centre lines with their length and
width, and the cracking by the mesh rule (:mod:`roadmetry.cracks.mesh`).
:func:`run_cracks` does it for image files: GeoTIFFs (orthophotos, georeferenced: the
rasters and centre lines come out in their CRS) and PNG/JPEG/TIFF images (a pixel size
given), and writes, per image, ``<name>_crack_probability`` and ``<name>_crack_mask``
(GeoTIFF where georeferenced, else PNG), ``<name>_cracks.gpkg`` (centre lines: length_m,
width_mm) and ``cracking.csv`` (per image: area, crack length, cracked area, ratio).
"""

from __future__ import annotations

import csv
import io
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rasterio
import shapely
from scipy import ndimage

from roadmetry.config import CracksConfig
from roadmetry.cracks import ridge
from roadmetry.cracks.mesh import MeshCells, MeshRatio, mesh_cells, skeleton
from roadmetry.errors import InputError
from roadmetry.export.files import atomic_file, check_output


@dataclass
class CrackMap:
    """A crack map: probability and mask (the image's pixels), the centre lines (pixel
    coordinates: column, row; lengths in m, widths in mm), the mesh's cells (from the
    image's row 0 and column 0) and their ratio."""

    probability: np.ndarray
    mask: np.ndarray
    lines: list
    length_m: np.ndarray
    width_mm: np.ndarray
    cells: MeshCells
    cracking: MeshRatio


def centre_lines(mask: np.ndarray, *, gsd_m: float, min_length_m: float = 0.03):
    """The mask's centre lines as polylines between junctions and ends, in pixel
    coordinates (column, row of the pixel centres), with each one's length (m) and mean
    width (mm, twice the distance to the mask's edge)."""
    sk = skeleton(mask)
    nb = ndimage.convolve(sk.astype(np.int32), np.ones((3, 3), np.int32), mode="constant")
    nb = (nb - 1) * sk
    junction = sk & (nb >= 3)
    branches = sk & ~junction
    labels, n = ndimage.label(branches, structure=np.ones((3, 3)))
    dist = ndimage.distance_transform_edt(mask)
    lines, lengths, widths = [], [], []
    for i, sl in enumerate(ndimage.find_objects(labels), start=1):
        if sl is None:
            continue
        rr, cc = np.nonzero(labels[sl] == i)
        rr, cc = rr + sl[0].start, cc + sl[1].start
        order = _walk(rr, cc)
        pts = np.column_stack([cc[order] + 0.5, rr[order] + 0.5])
        length = float(np.sum(np.hypot(*np.diff(pts, axis=0).T)) + 1.0) * gsd_m
        if length < min_length_m:
            continue
        lines.append(pts)
        lengths.append(length)
        widths.append(float(max(1.0, 2 * dist[rr, cc].mean() - 1.0) * gsd_m * 1000))
    return lines, np.array(lengths), np.array(widths)


def joint_lines(lines, lengths, *, gsd_m: float, length_m: float = 1.0,
                straightness_m: float = 0.003, min_piece_m: float = 0.03) -> list[int]:
    """Which centre lines are sawn joints: straight pieces (at least ``min_piece_m`` long,
    straying at most ``straightness_m`` from their own line) that lie on one straight line
    (every point of each within ``straightness_m`` of the line fitted through them all,
    each piece's direction within 10 degrees of it), reach over ``length_m`` or more along
    it and cover 60 % of that reach or more. Crossing cracks break a joint's centre line
    into pieces; a crack wanders and its pieces do not line up."""
    if straightness_m <= 0:
        return []
    cand, pts, dirs = [], {}, {}
    for k, (p, n) in enumerate(zip(lines, lengths)):
        if n < min_piece_m or len(p) < 3:
            continue
        xy = p * gsd_m
        c = xy - xy.mean(axis=0)
        _, _, vt = np.linalg.svd(c, full_matrices=False)
        if np.percentile(np.abs(c @ vt[1]), 95) > straightness_m:
            continue
        cand.append(k)
        pts[k], dirs[k] = xy, vt[0]
    cand.sort(key=lambda k: -lengths[k])
    out: set = set()
    cos_tol = np.cos(np.deg2rad(10.0))
    for k in cand:
        if k in out:
            continue
        group = [k]
        for _ in range(3):  # grow the group on its line, fit the line again
            xy = np.vstack([pts[j] for j in group])
            centre = xy.mean(axis=0)
            _, _, vt = np.linalg.svd(xy - centre, full_matrices=False)
            normal = vt[1]
            grown = [j for j in cand if j not in out and abs(dirs[j] @ vt[0]) >= cos_tol
                     and np.abs((pts[j] - centre) @ normal).max() <= straightness_m]
            if k not in grown:
                grown.append(k)
            if set(grown) == set(group):
                break
            group = grown
        # a joint: its pieces reach over length_m along the line and cover most of it (a
        # joint is cut only where cracks cross it)
        along = np.concatenate([(pts[j] - centre) @ vt[0] for j in group])
        extent = float(along.max() - along.min())
        covered = sum(lengths[j] for j in group)
        if extent >= length_m and covered >= 0.6 * extent:
            out.update(group)
    return sorted(out)


def _line_pixels(shape, lines, widths_mm, gsd_m: float, extend_m: float = 0.015) -> np.ndarray:
    """The pixels within a straight line's half width (and one pixel more) of its centre
    line, carried on ``extend_m`` past either end (over the junctions that cut it)."""
    out = np.zeros(shape, bool)
    for p, w in zip(lines, widths_mm):
        one = np.zeros(shape, bool)
        d = (p[-1] - p[0]) / max(float(np.hypot(*(p[-1] - p[0]))), 1e-9)
        k = np.arange(1, int(np.ceil(extend_m / gsd_m)) + 1)[:, None]
        p = np.vstack([p[0] - k[::-1] * d, p, p[-1] + k * d])
        c = np.clip(np.floor(p[:, 0]).astype(int), 0, shape[1] - 1)
        r = np.clip(np.floor(p[:, 1]).astype(int), 0, shape[0] - 1)
        one[r, c] = True
        reach = int(np.ceil(w / 2000.0 / gsd_m)) + 1
        out |= ndimage.binary_dilation(one, iterations=reach)
    return out


def _walk(rr, cc) -> np.ndarray:
    """The pixels of one branch in order along it (from an end, or any pixel of a loop)."""
    pos = {(r, c): k for k, (r, c) in enumerate(zip(rr.tolist(), cc.tolist()))}
    nbrs = []
    for r, c in zip(rr.tolist(), cc.tolist()):
        nbrs.append([pos[(r + a, c + b)] for a in (-1, 0, 1) for b in (-1, 0, 1)
                     if (a or b) and (r + a, c + b) in pos])
    start = next((k for k, v in enumerate(nbrs) if len(v) <= 1), 0)
    order, seen = [start], {start}
    while True:
        nxt = [k for k in nbrs[order[-1]] if k not in seen]
        if not nxt:
            break
        # prefer 4-neighbours (a staircase's corner pixels both touch the next one)
        r0, c0 = rr[order[-1]], cc[order[-1]]
        nxt.sort(key=lambda k: abs(rr[k] - r0) + abs(cc[k] - c0))
        order.append(nxt[0])
        seen.add(nxt[0])
    return np.array(order)


def check_gsd(gsd_m: float, cfg: CracksConfig, name: str = "") -> None:
    """Refuse a pixel size the cracks cannot be measured at."""
    where = f"{name}: " if name else ""
    if not gsd_m > 0:
        raise InputError(f"{where}pixel size {gsd_m!r} m: give the image's ground sampling "
                         "distance, m per pixel (--gsd)")
    if gsd_m > cfg.max_gsd_m:
        raise InputError(f"{where}pixel size {1000 * gsd_m:.1f} mm: cracks narrower than "
                         f"about {1000 * gsd_m:.0f} mm do not show at this resolution; give "
                         f"imagery of {1000 * cfg.max_gsd_m:.0f} mm or finer "
                         "(cracks.max_gsd_m)")


def find_cracks(image: np.ndarray, *, gsd_m: float, cfg: CracksConfig | None = None,
                valid: np.ndarray | None = None, net=None, device: str = "cpu") -> CrackMap:
    """The crack map of a grey ``image`` of ``gsd_m`` per pixel (see the module's text);
    ``valid``: the pixels that are pavement (default: the finite ones)."""
    cfg = cfg or CracksConfig()
    check_gsd(gsd_m, cfg)
    img = np.asarray(image, dtype=np.float32)
    valid = np.isfinite(img) if valid is None else np.asarray(valid, bool)
    if cfg.method == "unet":
        from roadmetry.cracks import unet

        prob = unet.probability(img, gsd_m=gsd_m, net=net if net is not None else
                                unet.load(cfg.weights), device=device)
        mask = prob >= cfg.threshold
        labels, n = ndimage.label(mask, structure=np.ones((3, 3)))
        if n:
            sizes = ndimage.sum(np.ones_like(prob), labels, np.arange(1, n + 1))
            extent = np.array([max(s[0].stop - s[0].start, s[1].stop - s[1].start)
                               for s in ndimage.find_objects(labels)])
            keep = np.r_[False, (extent * gsd_m >= cfg.min_length_m) & (sizes > 2)]
            mask = keep[labels]
    else:
        prob = ridge.crack_probability(img, gsd_m=gsd_m)
        mask = ridge.crack_mask(prob, gsd_m=gsd_m, min_length_m=cfg.min_length_m)
    mask &= valid
    lines, lengths, widths = centre_lines(mask, gsd_m=gsd_m, min_length_m=cfg.min_length_m)
    joints = joint_lines(lines, lengths, gsd_m=gsd_m, length_m=cfg.joint_length_m,
                         straightness_m=cfg.joint_straightness_m)
    if joints:  # sawn joints, not cracks: their pixels out, the lines again
        mask &= ~_line_pixels(mask.shape, [lines[k] for k in joints],
                              [widths[k] for k in joints], gsd_m)
        lines, lengths, widths = centre_lines(mask, gsd_m=gsd_m,
                                              min_length_m=cfg.min_length_m)
    cells = mesh_cells(mask, gsd_m=gsd_m, valid=valid, cell_m=cfg.cell_m,
                       min_branch_m=cfg.min_branch_m)
    return CrackMap(prob, mask, lines, lengths, widths, cells,
                    cells.ratio(cfg.one_crack_share, cfg.more_cracks_share))


# -- files -------------------------------------------------------------------------------

def read_grey(path: Path, gsd_m: float | None):
    """A grey image (float32, NaN outside the data), its pixel size (m) and its raster
    profile (CRS and transform where georeferenced, else None)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such image")
    try:
        with rasterio.open(path) as src:
            data = src.read(masked=True).astype(np.float32)
            geo = src.crs is not None and not src.transform.is_identity
            profile = {"crs": src.crs, "transform": src.transform} if geo else None
            res = abs(src.transform.a) if geo else None
    except rasterio.errors.RasterioIOError:
        raise InputError(f"{path}: not an image rasterio reads (GeoTIFF, PNG, JPEG, "
                         "TIFF)") from None
    if profile is not None and profile["crs"].is_geographic:
        raise InputError(f"{path}: in degrees ({profile['crs']}); give the orthophoto in a "
                         "projected CRS (metres)")
    grey = data[:3].mean(axis=0) if data.shape[0] >= 3 else data[0]
    grey = np.ma.filled(grey, np.nan)
    if res is not None:
        unit = profile["crs"].linear_units_factor[1] if profile["crs"] else 1.0
        gsd = res * unit
    elif gsd_m is None:
        raise InputError(f"{path}: not georeferenced; give its pixel size on the road with "
                         "--gsd (m per pixel)")
    else:
        gsd = gsd_m
    finite = grey[np.isfinite(grey)]
    if finite.size and finite.max() > 1.5:
        grey = grey / (255.0 if finite.max() <= 255 else float(finite.max()))
    return grey, float(gsd), profile


def _write_raster(path: Path, band: np.ndarray, profile, *, overwrite: bool, dtype):
    if profile is None:
        import matplotlib.image

        with atomic_file(path, overwrite=overwrite) as tmp:
            buf = io.BytesIO()
            matplotlib.image.imsave(buf, band, cmap="gray", vmin=0, vmax=1, format="png")
            tmp.write_bytes(buf.getvalue())
        return
    with atomic_file(path, overwrite=overwrite) as tmp:
        with rasterio.open(tmp, "w", driver="GTiff", width=band.shape[1],
                           height=band.shape[0], count=1, dtype=dtype, crs=profile["crs"],
                           transform=profile["transform"], compress="deflate") as dst:
            dst.write(band.astype(dtype), 1)


def _write_lines(path: Path, cm: CrackMap, profile, *, overwrite: bool):
    import pyogrio

    if profile is not None:
        t = profile["transform"]

        def place(p):
            x, y = t * (p[:, 0], p[:, 1])
            return np.column_stack([x, y])
        crs = profile["crs"].to_wkt()
    else:
        def place(p):
            return p
        crs = None
    geoms = np.array([shapely.to_wkb(shapely.LineString(place(p))) for p in cm.lines],
                     dtype=object)
    with atomic_file(path, overwrite=overwrite) as tmp, warnings.catch_warnings():
        # an image without georeferencing: pixel coordinates, no CRS (said in the docs)
        warnings.filterwarnings("ignore", message="'crs' was not provided")
        pyogrio.raw.write(tmp, geoms, [cm.length_m.astype(float), cm.width_mm.astype(float)],
                          ["length_m", "width_mm"], layer="cracks", driver="GPKG",
                          geometry_type="LineString", crs=crs)


def run_cracks(images, out_dir, *, gsd_m: float | None = None, cfg: CracksConfig | None = None,
               overwrite: bool = False, device: str = "cpu") -> list[dict]:
    """:func:`find_cracks` on image files into ``out_dir`` (see the module's text);
    returns cracking.csv's rows."""
    cfg = cfg or CracksConfig()
    images = [Path(p) for p in images]
    out_dir = Path(out_dir)
    check_output(out_dir, overwrite=overwrite, inputs=images)
    loaded = [(p, *read_grey(p, gsd_m)) for p in images]  # all checked before any work
    for path, _, gsd, _ in loaded:
        check_gsd(gsd, cfg, str(path))
    out_dir.mkdir(parents=True, exist_ok=True)
    net = None
    if cfg.method == "unet":
        from roadmetry.cracks import unet

        net = unet.load(cfg.weights)
    rows = []
    for path, grey, gsd, profile in loaded:
        cm = find_cracks(grey, gsd_m=gsd, cfg=cfg, net=net, device=device)
        ext = ".tif" if profile is not None else ".png"
        _write_raster(out_dir / f"{path.stem}_crack_probability{ext}", cm.probability,
                      profile, overwrite=overwrite, dtype="float32")
        _write_raster(out_dir / f"{path.stem}_crack_mask{ext}", cm.mask.astype(np.float32),
                      profile, overwrite=overwrite, dtype="uint8")
        _write_lines(out_dir / f"{path.stem}_cracks.gpkg", cm, profile, overwrite=overwrite)
        r = cm.cracking
        rows.append({"image": path.name, "gsd_mm": round(gsd * 1000, 3),
                     "area_m2": round(r.area_m2, 4), "crack_length_m": round(r.length_m, 3),
                     "cracked_area_m2": round(r.cracked_m2, 4),
                     "crack_ratio_pct": round(r.ratio_pct, 2), "cracks": len(cm.lines),
                     "method": cfg.method})
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    with atomic_file(out_dir / "cracking.csv", overwrite=overwrite) as tmp:
        tmp.write_text(buf.getvalue(), encoding="utf-8")
    return rows
