# SPDX-License-Identifier: BSD-3-Clause
"""Scores of a run against the ground truth of the simulated survey it measured.

* rut depth per 10 m lane section against the truth by the same method (the mean of
  the truth's per-metre depths in the section): mean absolute error and bias, both
  wheel paths;
* IRI per 100 m wheel path against the truth's: the mean relative error (bias), the
  mean, median and largest absolute relative error over the full 100 m segments;
* transverse heights against the truth's (both relative to the lane's edges; the truth
  of a 1 m cell the median of ten true heights along it): Pearson r, per 1 m station
  and for the 10 m section profiles the rut depths are measured on;
* deformation, as a road manager asks of each settlement and pothole 10 mm deep or
  more whose area deeper than the threshold is 1 m2 or more: was it found (a region
  covers its deepest point; of several, such as a rut's and its own for a settlement
  in a wheel path, the one with the largest intersection over union stands for it),
  how deep (the region's maximum depth against the
  depression's), how large (the region's area against the truth's area deeper than the
  threshold) and how well outlined (intersection over union; the share with 0.5 or
  more). Found-or-not is scored by the deepest point, not by the outline alone: even
  the exact design surface outlines only 89 % of them with an IoU of 0.5 against the
  area truly deeper than 10 mm (bench/RESULTS.md, issue 5), since a bowl's rim is as
  shallow as the threshold, while every one is found. Smaller potholes are scored for
  being found apart. And, per 100 m of lane, the false regions: those that touch no
  place where the surface truly deforms (ruts, settlements, potholes, patches; not its
  roughness) by half the threshold or more.

:func:`photo_cloud` scores a cloud reconstructed from rendered drone images against the
noise-free surface (height error, completeness, points left on vehicles);
:func:`photo_ortho` an orthophoto from them against the pavement's true colour.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import laspy
import numpy as np
import rasterio
import shapely

from roadmetry.road.frame import RoadFrame
from roadmetry.simulate.imagery import (
    gcp_targets,
    grained,
    moving_world,
    plan_cameras,
    world_to_frame,
)
from roadmetry.simulate.objects import footprint_mask, place
from roadmetry.simulate.sensors import RGB
from roadmetry.simulate.surface import MARKING


def _rows(path):
    with open(path, encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _f(v):
    return float(v) if v not in ("", None) else np.nan


def _truth_lane(scenario, row) -> int:
    """The truth's lane (0-based) holding the middle of a run's lane; -1: none."""
    mid = 0.5 * (_f(row["t_right_m"]) + _f(row["t_left_m"]))
    for k, (lo, hi) in enumerate(scenario.surface.lanes):
        if lo <= mid < hi:
            return k
    return -1


def score(scenario, sim: Path, run: Path, *, threshold_m: float = 0.010) -> dict:
    """The scores of the module docstring of run folder ``run`` against simulation
    ``sim`` of ``scenario``."""
    sim, run = Path(sim), Path(run)
    rows = _rows(run / "sections.csv")
    for r in rows:  # lanes matched by offset: a run may find fewer lanes than there are
        r["truth_lane"] = _truth_lane(scenario, r)
    out: dict = {"lanes_found": len({r["lane"] for r in rows}),
                 "lanes": len(scenario.surface.lanes)}
    out |= _rut_scores(sim, rows)
    out |= _iri_scores(sim, rows)
    lane_of = {int(r["lane"]): r["truth_lane"] for r in rows}
    out["transverse_r"] = _transverse_r(scenario, run, lane_of)
    out["section_profile_r"] = _section_profile_r(scenario, run, lane_of)
    out |= _deformation(scenario, run, threshold_m)
    return out


def _rut_scores(sim: Path, rows) -> dict:
    truth = np.genfromtxt(sim / "truth" / "rut.csv", delimiter=",", names=True)
    errs = []
    for r in rows:
        if _f(r["section_m"]) != 10 or _f(r["s_end_m"]) - _f(r["s_start_m"]) < 10:
            continue
        sel = (truth["lane"] == r["truth_lane"]) & (truth["s_m"] >= _f(r["s_start_m"])) \
            & (truth["s_m"] < _f(r["s_end_m"]))
        if not sel.any():
            continue
        for ours, col in (("rut_right_mm", "wire_low_mm"), ("rut_left_mm", "wire_high_mm")):
            errs.append(_f(r[ours]) - truth[col][sel].mean())
    e = np.array(errs)
    return {"rut_sections": int(np.isfinite(e).sum()),
            "rut_mae_mm": float(np.nanmean(np.abs(e))) if e.size else np.nan,
            "rut_bias_mm": float(np.nanmean(e)) if e.size else np.nan,
            "rut_worst_mm": float(np.nanmax(np.abs(e))) if e.size else np.nan}


def _iri_scores(sim: Path, rows) -> dict:
    iri_t = np.genfromtxt(sim / "truth" / "iri.csv", delimiter=",", names=True)
    rel = []
    for r in rows:
        if _f(r["section_m"]) != 100 or _f(r["s_end_m"]) - _f(r["s_start_m"]) < 100:
            continue
        t = iri_t[(iri_t["segment_m"] == 100) & (iri_t["lane"] == r["truth_lane"])
                  & (np.abs(iri_t["start_m"] - _f(r["s_start_m"])) < 1e-6)]
        if len(t) != 2:
            continue
        right, left = t["iri_m_per_km"][np.argsort(t["offset_m"])]
        for ours, true in ((_f(r["iri_right_m_per_km"]), right),
                           (_f(r["iri_left_m_per_km"]), left)):
            rel.append(ours / true - 1)
    signed = np.array(rel)
    rel = np.abs(signed)
    have = rel.size > 0
    return {"iri_segments": int(np.isfinite(rel).sum()),
            "iri_bias_pct": float(100 * np.nanmean(signed)) if have else np.nan,
            "iri_mae_pct": float(100 * np.nanmean(rel)) if have else np.nan,
            "iri_median_error_pct": float(100 * np.nanmedian(rel)) if have else np.nan,
            "iri_max_error_pct": float(100 * np.nanmax(rel)) if have else np.nan}


def _transverse_r(scenario, run: Path, lane_of) -> float:
    """Pearson r of the run's transverse heights against the truth's (the truth of a 1 m
    cell: the median of ten true heights along it), both relative to the lane's edges."""
    tp = np.genfromtxt(run / "transverse_profiles.csv", delimiter=",", names=True)
    surf = scenario.surface
    ours_all, true_all = [], []
    offsets = np.linspace(-0.45, 0.45, 10)
    for ours, k in lane_of.items():
        if k < 0:
            continue
        lo, hi = surf.lanes[k]
        keep = tp["lane"] == ours
        s, t, h = tp["s_m"][keep], tp["t_m"][keep], tp["height_mm"][keep]
        rel = []
        for d in offsets:
            z = surf.height(s + d, t)
            a = surf.height(s + d, np.full_like(s, lo))
            b = surf.height(s + d, np.full_like(s, hi))
            rel.append(z - (a + (b - a) * (t - lo) / (hi - lo)))
        ours_all.append(h)
        true_all.append(1000 * np.median(rel, axis=0))
    if not ours_all:
        return np.nan
    h, tr = np.concatenate(ours_all), np.concatenate(true_all)
    ok = np.isfinite(h) & np.isfinite(tr)
    return float(np.corrcoef(h[ok], tr[ok])[0, 1]) if ok.sum() > 2 else np.nan


def _section_profile_r(scenario, run, lane_of):
    """Pearson r of the 10 m section profiles (the profiles the rut method measures)
    against the truth's: the median over the section's metres of the true heights
    relative to the lane's edges."""
    path = run / "section_profiles.csv"
    if not path.exists():
        return np.nan
    sp = np.genfromtxt(path, delimiter=",", names=True)
    sp = sp[sp["section_m"] == 10]
    surf = scenario.surface
    ours, true = [], []
    for (lane, a, b) in {(int(x["lane"]), x["s_start_m"], x["s_end_m"]) for x in sp}:
        k = lane_of.get(lane, -1)
        if k < 0:
            continue
        lo, hi = surf.lanes[k]
        sel = (sp["lane"] == lane) & (sp["s_start_m"] == a)
        t = sp["t_m"][sel]
        rel = []
        for s in np.arange(a + 0.5, b, 1.0):
            ss = np.full_like(t, s)
            za, zb = surf.height(ss, np.full_like(t, lo)), surf.height(ss, np.full_like(t, hi))
            rel.append(surf.height(ss, t) - (za + (zb - za) * (t - lo) / (hi - lo)))
        ours.append(sp["height_mm"][sel])
        true.append(1000 * np.median(rel, axis=0))
    if not ours:
        return np.nan
    h, tr = np.concatenate(ours), np.concatenate(true)
    return float(np.corrcoef(h, tr)[0, 1])


def true_deformations(surface, threshold_m, *, to_world=None):
    """[(depression, outline, counts)] of every settlement and pothole of ``surface``
    deep enough to have an outline: the union of 2 cm squares where it alone lies
    ``threshold_m`` or more deep (in the road frame, or mapped by ``to_world(s, t) ->
    (x, y)``), and whether it counts (its area so deep 1 m2 or more)."""
    truth = []
    for dep in surface.depressions:
        reach = 2 * dep.radius_m
        ss, tt = np.meshgrid(np.arange(dep.station_m - reach, dep.station_m + reach, 0.02),
                             np.arange(dep.offset_m - reach, dep.offset_m + reach, 0.02),
                             indexing="ij")
        deep = -dep.height(ss, tt) >= threshold_m
        if not deep.any():
            continue
        area = deep.sum() * 0.02 ** 2
        x, y = (to_world(ss[deep], tt[deep]) if to_world is not None
                else (ss[deep], tt[deep]))
        poly = shapely.union_all([shapely.box(a - 0.0101, b - 0.0101, a + 0.0101, b + 0.0101)
                                  for a, b in zip(x, y)])
        truth.append((dep, poly, area >= 1.0))
    return truth


def best_iou(found, outline):
    """The intersection over union of ``outline`` with the region of ``found`` that
    covers most of it (0 without one)."""
    best = max(found, key=lambda g: g.intersection(outline).area, default=None)
    return best.intersection(outline).area / best.union(outline).area \
        if best is not None else 0.0


def _deformation(scenario, run, threshold_m):
    regions = json.loads((run / "deformation_regions.geojson").read_text())["features"]
    found = [shapely.make_valid(shapely.geometry.shape(f["geometry"])) for f in regions]
    depth = [f["properties"].get("max_depth_mm", np.nan) for f in regions]
    al, surf = scenario.alignment, scenario.surface
    truth = true_deformations(surf, threshold_m, to_world=al.to_world)
    scored, small = [], []
    for dep, poly, counts in truth:
        x, y = al.to_world(np.array([dep.station_m]), np.array([dep.offset_m]))
        deepest = shapely.Point(float(x[0]), float(y[0]))
        # a settlement in a rutted wheel path lies in the rut's region too (the deformation
        # along the road, hundreds of m2): of the regions over its deepest point, the one
        # most like it (the largest intersection over union) stands for it
        over = [i for i, g in enumerate(found) if g.buffer(0.01).covers(deepest)]
        hit = max(over, key=lambda i: found[i].intersection(poly).area /
                  found[i].union(poly).area, default=None)
        if not counts:
            small.append(hit is not None)
            continue
        if hit is None:
            scored.append((False, np.nan, np.nan, 0.0))
            continue
        g = found[hit]
        scored.append((True, depth[hit] - dep.depth_mm, g.area / poly.area - 1,
                       g.intersection(poly).area / g.union(poly).area))
    false = _false_regions(scenario, found, truth, threshold_m)
    lane_km = len(surf.lanes) * scenario.length_m / 100.0
    hit = np.array([f for f, *_ in scored], dtype=bool)
    dz = np.array([d for _, d, _, _ in scored], dtype=float)
    da = np.array([a for _, _, a, _ in scored], dtype=float)
    iou = np.array([i for *_, i in scored], dtype=float)
    have = len(scored) > 0
    return {"settlements": len(scored),
            "settlements_found_pct": float(100 * hit.mean()) if have else np.nan,
            "settlement_depth_mae_mm": float(np.nanmean(np.abs(dz))) if hit.any() else np.nan,
            "settlement_area_mae_pct": float(100 * np.nanmean(np.abs(da))) if hit.any()
            else np.nan,
            "settlement_iou50_pct": float(100 * np.mean(iou >= 0.5)) if have else np.nan,
            "small_potholes": len(small),
            "small_potholes_found_pct": float(100 * np.mean(small)) if small else np.nan,
            "false_regions_per_100m_lane": float(false / lane_km), "regions": len(found)}


def _false_regions(scenario, found, truth, threshold_m) -> int:
    """Regions that touch no true depression and no place where the surface truly deforms
    (ruts, settlements, potholes, patches) by half the threshold or more."""
    al, surf = scenario.alignment, scenario.surface
    st = np.arange(0.125, scenario.length_m, 0.25)
    tt = np.arange(surf.lane_edges_m[0] + 0.05, surf.lane_edges_m[-1], 0.1)
    ss, tg = np.meshgrid(st, tt, indexing="ij")
    true_dev = surf.ruts_m(ss, tg) + surf.depressions_m(ss, tg) + surf.patches_m(ss, tg)
    deformed = np.abs(true_dev) >= 0.5 * threshold_m
    x, y = al.to_world(ss[deformed], tg[deformed])
    zone = shapely.union_all([shapely.box(a - 0.2, b - 0.2, a + 0.2, b + 0.2)
                              for a, b in zip(x, y)]) if deformed.any() else None
    false = 0
    for g in found:
        if any(g.intersects(p) for _, p, _ in truth) or (zone is not None and g.intersects(zone)):
            continue
        false += 1
    return false


def trajectory_error(sim: Path, tum, pass_id: int) -> tuple[float, float]:
    """A mapped pass's trajectory (TUM) against the pass's truth: the largest position error
    and the distance travelled (m), over the truth's time span (its last pose starts the
    last revolution)."""
    est = np.loadtxt(tum)
    true = np.loadtxt(Path(sim) / "trajectories" / f"pass{pass_id}_true.txt")
    inside = est[:, 0] <= true[-1, 0]
    ti = np.column_stack([np.interp(est[inside, 0], true[:, 0], true[:, j]) for j in (1, 2, 3)])
    err = np.linalg.norm(est[inside, 1:4] - ti, axis=1)
    return float(err.max()), float(np.linalg.norm(np.diff(ti, axis=0), axis=1).sum())


def ground_heights(scenario, sim: Path, cloud, *, cell_m: float = 0.5, min_points: int = 5):
    """A mapped ground cloud's heights on the carriageway (0.3 m inside its edges, 2 m
    from the road's ends) less the true surface: every point's, and the means of
    ``cell_m`` cells holding ``min_points`` or more."""

    xy = np.loadtxt(Path(sim) / "centreline.csv", delimiter=",", skiprows=1)
    frame = RoadFrame.from_path(xy, half_width_m=15)
    las = laspy.read(cloud)
    s, t, ok = frame.to_road(np.asarray(las.x), np.asarray(las.y))
    lo, hi = scenario.surface.carriageway_m
    road = ok & (t > lo + 0.3) & (t < hi - 0.3) & (s > 2) & (s < scenario.length_m - 2)
    dz = np.asarray(las.z)[road] - scenario.surface.height(s[road], t[road])
    key = np.floor(s[road] / cell_m).astype(int) * 1000 \
        + np.floor((t[road] - lo) / cell_m).astype(int)
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    cells = np.bincount(inv, dz) / cnt
    return dz, cells[cnt >= min_points]


def photo_cloud(scenario, cloud, *, cell_m: float = 0.05) -> dict:
    """A reconstructed drone cloud against the noise-free surface: height error (mean,
    RMSE, 99th percentile of |error|, mm) of its points on the lanes within the flown
    stations and 0.3 m or more from a parked vehicle's outline; completeness (share of
    ``cell_m`` road cells there holding a point); points standing 5 cm or more above the
    surface there (what a vehicle would leave); and the completeness of the cells a moving
    vehicle covered in at least one exposure (the drone study's Fig. 4: filled from the
    views where it was elsewhere) and of those under a parked one (seen by no view but
    at a slant)."""

    las = laspy.read(cloud)
    x, y, z = np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)
    s, t = world_to_frame(scenario.alignment, scenario.length_m, x, y)
    fl = scenario.flight
    s0, s1 = fl.start_m, fl.end_m if fl.end_m is not None else scenario.length_m
    lo, hi = scenario.surface.lane_edges_m[0], scenario.surface.lane_edges_m[-1]
    parked = [ob for ob in scenario.obstacles if ob.pass_id == 0]
    world = place(parked, scenario.surface, scenario.alignment)
    free = ~footprint_mask(world, x, y, margin_m=0.3)
    on = (s >= s0) & (s <= s1) & (t >= lo) & (t <= hi) & free
    err = z[on] - scenario.surface.height(s[on], t[on])
    # completeness over the road cells that are not under a parked vehicle
    ss = np.arange(s0 + cell_m / 2, s1, cell_m)
    tt = np.arange(lo + cell_m / 2, hi, cell_m)
    S, T = np.meshgrid(ss, tt, indexing="ij")
    cx, cy = scenario.alignment.to_world(S.ravel(), T.ravel())
    open_cells = ~footprint_mask(world, cx, cy, margin_m=0.3)
    idx = (np.floor((s[on] - s0) / cell_m).astype(int) * len(tt)
           + np.floor((t[on] - lo) / cell_m).astype(int))
    hit = np.zeros(S.size, bool)
    hit[idx[(idx >= 0) & (idx < S.size)]] = True
    # points anywhere on the lanes for the cells under vehicles (the parked margin too)
    lanes = (s >= s0) & (s <= s1) & (t >= lo) & (t <= hi)
    idx_all = (np.floor((s[lanes] - s0) / cell_m).astype(int) * len(tt)
               + np.floor((t[lanes] - lo) / cell_m).astype(int))
    seen = np.zeros(S.size, bool)
    seen[idx_all[(idx_all >= 0) & (idx_all < S.size)]] = True
    under = under_moving(scenario, cx, cy) & open_cells
    under_parked = footprint_mask(world, cx, cy)

    def share(cells):
        return round(100 * float(seen[cells].mean()), 2) if cells.any() else None

    return {"road_points": int(on.sum()),
            "completeness_under_moving_pct": share(under),
            "completeness_under_parked_pct": share(under_parked),
            "height_mean_mm": round(1000 * float(err.mean()), 3),
            "height_rmse_mm": round(1000 * float(np.sqrt(np.mean(err ** 2))), 3),
            "height_p99_mm": round(1000 * float(np.percentile(np.abs(err), 99)), 3),
            "completeness_pct": round(100 * float(hit[open_cells].mean()), 2),
            "raised_points": int((err > 0.05).sum()),
            "raised_pct": round(100 * float(np.mean(err > 0.05)), 4)}


def under_moving(scenario, x, y) -> np.ndarray:
    """Whether each point (x, y) lies under a moving vehicle in at least one of the
    flight's exposures."""
    moving = [k for k, ob in enumerate(scenario.obstacles) if ob.pass_id > 0]
    out = np.zeros(np.shape(x), bool)
    if moving:
        fl = scenario.flight
        _, _, times = plan_cameras(scenario, fl)
        for when in times:
            w = moving_world(scenario, scenario.obstacles, when, fl.traffic_m_s)[moving]
            out |= footprint_mask(w, x, y)
    return out


def photo_ortho(scenario, ortho, *, seed: int = 0, margin_m: float = 0.3) -> dict:
    """An orthophoto from rendered drone images (flight ``seed``) against the pavement's
    true colour (its material's, times the renderer's grain: no shadow, vignetting, blur
    or noise), in grey levels, over the lanes within the flown stations and ``margin_m``
    or more from a parked vehicle's outline and from the painted targets: the Pearson r
    and the median absolute difference (grey levels, after a least-squares gain and
    offset: the images' exposure is not the truth's), the share of those pixels seen,
    and the same r over the pixels that a moving vehicle covered in at least one exposure
    (removed where the others saw the road)."""
    with rasterio.open(ortho) as src:
        bands = src.read().astype(float)
        tr = src.transform
    h, w = bands.shape[1:]
    cols, rows = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    x, y = tr.c + cols.ravel() * tr.a, tr.f + rows.ravel() * tr.e
    s, t = world_to_frame(scenario.alignment, scenario.length_m, x, y)
    fl, surf = scenario.flight, scenario.surface
    s0, s1 = fl.start_m, fl.end_m if fl.end_m is not None else scenario.length_m
    lo, hi = surf.lane_edges_m[0], surf.lane_edges_m[-1]
    parked = place([ob for ob in scenario.obstacles if ob.pass_id == 0], surf,
                   scenario.alignment)
    on = (s >= s0) & (s <= s1) & (t >= lo) & (t <= hi) & \
        ~footprint_mask(parked, x, y, margin_m=margin_m)
    half = fl.gcp_size_m / 2 + margin_m
    for _, gs, gt in gcp_targets(scenario, fl):
        on &= ~((np.abs(s - gs) <= half) & (np.abs(t - gt) <= half))
    mat = surf.material(s[on], t[on])
    rgb = np.array([RGB[int(m)] for m in mat], dtype=float)
    truth = grained(rgb, mat == MARKING, s[on], t[on], fl.gsd_mm / 1000.0, seed).mean(axis=1)
    grey = bands[:3].reshape(3, -1)[:, on].mean(axis=0)
    seen = bands[3].reshape(-1)[on] > 0
    gain, offset = np.polyfit(truth[seen], grey[seen], 1)
    under = under_moving(scenario, x[on], y[on]) & seen

    def r(m):
        return round(float(np.corrcoef(truth[m], grey[m])[0, 1]), 4) if m.sum() > 10 else None

    return {"pixels": int(on.sum()), "seen_pct": round(100 * float(seen.mean()), 2),
            "grey_r": r(seen),
            "grey_mad": round(float(np.median(np.abs(grey[seen] - (gain * truth[seen]
                                                                   + offset)))), 2),
            "under_moving_pixels": int(under.sum()), "under_moving_grey_r": r(under)}
