# SPDX-License-Identifier: BSD-3-Clause
"""The analysis after gridding: lanes, profiles, reference and deviation, deformation
regions and sections, from the grids a run has written; and its output files.

Stages (each timed in the run's log): ``lanes`` (:mod:`roadmetry.surface.lanes`), ``reference``
(:mod:`roadmetry.surface.reference`; deviation = median height - reference, with cells standing
more than ``sections.object_height_m`` above the reference, and 0.2 m around them,
taken out as objects on the road), ``deformation`` (:mod:`roadmetry.surface.deformation`),
``profiles`` (:mod:`roadmetry.measures.profiles`) and ``sections`` (:mod:`roadmetry.condition.sections`).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely
from scipy.interpolate import RegularGridInterpolator

from roadmetry.condition.sections import COLUMNS, RANKED, dh_m, distress_level_pct, rank
from roadmetry.config import RoadmetryConfig
from roadmetry.export.grid import GridTiffWriter, read_grid_tiff
from roadmetry.measures.iri import iri
from roadmetry.measures.mci import mci
from roadmetry.measures.profiles import (
    longitudinal,
    longitudinal_noise,
    point_values,
    quiet,
    relative_rows,
    section_profile,
    smooth,
)
from roadmetry.measures.ride import flatness_sigma_mm
from roadmetry.measures.rutting import five_point_rut, straightedge_rut, wire_rut
from roadmetry.pipeline.survey import pass_ids, write_frame_points
from roadmetry.surface import align
from roadmetry.surface.deformation import deformation_regions, grow
from roadmetry.surface.grid import GridSpec, SurfaceGrid
from roadmetry.surface.lanes import LaneLayout, find_lanes
from roadmetry.surface.reference import (
    quadric_fit,
    quadric_height,
    ransac_plane,
    road_reference,
    sunken_cells,
    tall_cells,
)

#: Objects this tall (m) and narrower than this square (m) are found by a top-hat before
#: the reference is fitted (:func:`roadmetry.surface.reference.tall_cells`): vehicles stand 1 m
#: and more, the noise of a sparse VLP-16 cell a few cm.
TALL_OBJECT_M = 0.3
TALL_OBJECT_SIZE_M = 4.0

#: Lane edges assumed when neither markings nor a paved extent are found: one 3.5 m lane
#: on the path.
ASSUMED_EDGES_M = (-1.75, 1.75)


@dataclass
class Grids:
    """What the analysis reads: the grid, the per-pass grids and the fine profile grid."""

    stats: dict
    stations_m: np.ndarray
    t_m: np.ndarray
    passes: dict = field(default_factory=dict)  # pass id -> stats
    fine_z: np.ndarray | None = None
    fine_stations_m: np.ndarray | None = None
    # pass id -> (count, median, robust mean or None) on the fine grid
    fine_passes: dict = field(default_factory=dict)
    alignment: dict = field(default_factory=dict)  # pass id -> align.PassCorrection
    fine_robust: np.ndarray | None = None  # the fine cells' robust means (None: not kept)
    fine_count: np.ndarray | None = None  # points per fine cell


def centres(spec):
    return (spec.s0_m + (np.arange(spec.n_s) + 0.5) * spec.cell_s_m,
            spec.t0_m + (np.arange(spec.n_t) + 0.5) * spec.cell_t_m)


def spec_of(s, t):
    """The GridSpec whose cell centres are ``s`` x ``t`` (the inverse of ``centres``)."""
    return GridSpec(float(s[0] - (s[1] - s[0]) / 2), float(s[1] - s[0]), len(s),
                    float(t[0] - (t[1] - t[0]) / 2), float(t[1] - t[0]), len(t))


def read_grids(folder: Path, pass_ids=()) -> Grids:
    g = read_grid_tiff(folder / "grid.tif")
    s, t = centres(g.spec)
    out = Grids(g.stats, s, t)
    for p in pass_ids:
        out.passes[p] = read_grid_tiff(folder / f"grid_pass_{p}.tif").stats
    fine = folder / "profile_grid.tif"
    if fine.exists():
        f = read_grid_tiff(fine)
        out.fine_z = f["z_median_m"]
        out.fine_robust = f.stats.get("z_robust_m")
        out.fine_count = f["count"]
        out.fine_stations_m = centres(f.spec)[0]
        for p in pass_ids:
            fp = folder / f"profile_grid_pass_{p}.tif"
            if fp.exists():
                g_p = read_grid_tiff(fp)
                out.fine_passes[p] = (g_p["count"], g_p["z_median_m"],
                                      g_p.stats.get("z_robust_m"))
    return out


def align_grids(grids: Grids, config: RoadmetryConfig) -> Grids:
    """The grids with their passes aligned to one another (:mod:`roadmetry.surface.align`): each
    pass's 1 m and fine grids corrected, the combined heights re-formed from the aligned
    passes. Unchanged with fewer than two passes or ``align.enabled`` false."""
    ac = config.align
    if not ac.enabled or len(grids.passes) < 2:
        return grids
    s, t = grids.stations_m, grids.t_m
    ids = sorted(grids.passes)
    zs = {p: grids.passes[p]["z_median_m"] for p in ids}
    counts = {p: grids.passes[p]["count"] for p in ids}
    corr = align.align_passes(zs, counts, s, t, window_m=ac.window_m,
                              max_shift_m=ac.max_shift_m)
    passes = {}
    for p in ids:
        st = dict(grids.passes[p])
        st["z_median_m"] = align.apply(corr[p], zs[p], s, t)
        if "z_robust_m" in st:
            st["z_robust_m"] = align.apply(corr[p], st["z_robust_m"], s, t)
        st["count"] = align.apply_counts(corr[p], counts[p], s, t)
        if "intensity_mean" in st:
            st["intensity_mean"] = align.apply(corr[p], st["intensity_mean"], s, t,
                                               heights=False)
        passes[p] = st
    stats = dict(grids.stats)
    z_new, kept = align.consensus([passes[p]["z_median_m"] for p in ids],
                                  [passes[p]["count"] for p in ids], outlier_m=ac.outlier_m,
                                  masks=True)
    for p, k in zip(ids, kept):  # what the others do not see (a vehicle) leaves the pass
        for name in ("z_median_m", "z_robust_m"):
            if name in passes[p]:
                passes[p][name] = np.where(k, passes[p][name], np.nan)
    # a cell no aligned pass covers has no height (the combined one would be misaligned)
    stats["z_median_m"] = z_new
    if all("z_robust_m" in passes[p] for p in ids):
        stats["z_robust_m"] = align.consensus([passes[p]["z_robust_m"] for p in ids],
                                              [passes[p]["count"] for p in ids])
    else:
        stats.pop("z_robust_m", None)
    if "intensity_mean" in stats and all("intensity_mean" in passes[p] for p in ids):
        i_new = align.consensus([passes[p]["intensity_mean"] for p in ids],
                                [passes[p]["count"] for p in ids])
        stats["intensity_mean"] = np.where(np.isfinite(i_new), i_new,
                                           stats["intensity_mean"])
    fine_z, fine_passes = grids.fine_z, {}
    fine_robust, fine_count = grids.fine_robust, grids.fine_count
    if grids.fine_z is not None and set(grids.fine_passes) >= set(ids):
        fs = grids.fine_stations_m
        # which pass a fine cell may use is decided on its 1 m cell (a fine cell holds a
        # few points, and their noise would pass for a vehicle)
        ds = float(s[1] - s[0]) if len(s) > 1 else 1.0
        parent = np.clip(np.floor((fs - (s[0] - ds / 2)) / ds).astype(int), 0, len(s) - 1)
        for p, k in zip(ids, kept):
            c_p, z_p, r_p = grids.fine_passes[p]
            fine_passes[p] = (align.apply_counts(corr[p], c_p, fs, t),
                              *(None if z is None else
                                np.where(k[parent], align.apply(corr[p], z, fs, t), np.nan)
                                for z in (z_p, r_p)))
        counts = [fine_passes[p][0] for p in ids]
        fine_z = align.consensus([fine_passes[p][1] for p in ids], counts)
        fine_robust = align.consensus([fine_passes[p][2] for p in ids], counts) \
            if all(fine_passes[p][2] is not None for p in ids) else None
        fine_count = np.sum(counts, axis=0)
    return Grids(stats, s, t, passes, fine_z, grids.fine_stations_m, fine_passes, corr,
                 fine_robust, fine_count)


def _rut(method, t, z, lane, straightedge_m):
    if method == "straightedge":
        return straightedge_rut(t, z, lane, length_m=straightedge_m)
    if method == "r48":
        return five_point_rut(t, z, lane)
    return wire_rut(t, z, lane)  # wire and mlit (the deeper wheel path of the wire)


def _object_mask(dev, height_m, grow_cells):
    m = np.nan_to_num(dev, nan=0.0) > height_m
    return grow(m, grow_cells) if m.any() else m


def regions_of(dev, s, t, config: RoadmetryConfig, *, wheel_paths=None):
    """The deformation regions of deviation grid ``dev`` (stations ``s``, offsets ``t``)
    with the configured clustering."""
    dc = config.deformation
    return deformation_regions(dev, s, t, rut_window_m=dc.rut_window_m,
                               threshold_m=dc.threshold_mm / 1000.0, eps_m=dc.eps_m,
                               min_samples=dc.min_samples, min_area_m2=dc.min_area_m2,
                               wheel_paths=wheel_paths)


def reference_surface(z, s, t, edges, config: RoadmetryConfig, *, exclude=None, fits=None):
    """The configured reference surface over the lanes of grid ``z`` (stations ``s``);
    ``exclude``: cells the road reference leaves out (depressions found in a first
    fit); ``fits``: the road reference's fits kept between calls on the same grid."""
    r = config.reference
    if r.method == "road":
        return road_reference(z, s, t, edges, window_m=r.window_m,
                              switch_m=1.5 * config.deformation.threshold_mm / 1000.0,
                              exclude=exclude, fits=fits)
    ref = np.full(z.shape, np.nan)
    lo, hi = edges[:, :1], edges[:, -1:]
    on_road = (t[None, :] >= lo) & (t[None, :] <= hi)
    step = max(1, int(round(r.window_m / (s[1] - s[0]))))
    for i0 in range(0, len(s), step):
        rows = slice(i0, i0 + step)
        ss, tt = np.meshgrid(s[rows], t, indexing="ij")
        ok = on_road[rows] & np.isfinite(z[rows])
        if ok.sum() < 6:
            continue
        if r.method == "plane":
            plane, _ = ransac_plane(ss[ok], tt[ok], z[rows][ok],
                                    distance_m=r.ransac_distance_m, seed=i0)
            ref[rows] = plane[0] + plane[1] * ss + plane[2] * tt
        else:
            fit, _ = quadric_fit(ss[ok], tt[ok], z[rows][ok])
            ref[rows] = quadric_height(fit, ss, tt)
    return np.where(on_road, ref, np.nan)


def analyse(grids: Grids, config: RoadmetryConfig, *, survey_passes: int = 1,
            timers: dict | None = None) -> dict:
    """Every measure of the survey (see the module docstring), as arrays and tables."""
    timers = {} if timers is None else timers
    tick = time.perf_counter()
    s, t = grids.stations_m, grids.t_m
    lc = config.lanes
    z = grids.stats.get("z_median_m")
    lanes = find_lanes(grids.stats, s, t, fixed_edges=lc.fixed_edges_m,
                       min_contrast=lc.min_contrast, window_m=lc.window_m,
                       max_width_m=lc.max_width_m, curb_step_m=lc.curb_step_m,
                       knot_m=lc.knot_m, min_length_m=lc.min_length_m)
    assumed = lanes.source == "assumed"
    if lanes.n_lanes == 0:
        lanes = LaneLayout(s, np.tile(np.asarray(ASSUMED_EDGES_M), (len(s), 1)),
                           lanes.markings, lanes.curbs_m, source="assumed")
        assumed = True
    timers["lanes"] = time.perf_counter() - tick

    tick = time.perf_counter()
    height = config.sections.object_height_m
    ref, dev, objects, z_clean = _deviation(z, s, t, lanes.edges_m, config, height)
    # the deviation map and the deformation regions on the fine grid (25 cm along the road)
    # where there is one: a settlement 2 m across spans only two 1 m cells
    fine = grids.fine_z is not None
    fs = grids.fine_stations_m if fine else s
    edges_f = np.column_stack([np.interp(fs, s, e) for e in lanes.edges_m.T]) if fine \
        else lanes.edges_m
    ref_f, dev_f, objects_f, fine_clean = \
        _deviation(grids.fine_z, fs, t, edges_f, config, height) if fine \
        else (ref, dev, objects, z_clean)
    if fine:  # an object seen in a fine cell takes out the 1 m cell around it too
        step = max(1, int(round((s[1] - s[0]) / (fs[1] - fs[0])))) if len(s) > 1 else 1
        rows = np.minimum(np.arange(len(fs)) // step, len(s) - 1)
        coarse = np.zeros_like(objects)
        np.logical_or.at(coarse, rows, objects_f)
        objects = objects | coarse
        z_clean = np.where(objects, np.nan, z_clean)
    timers["reference"] = time.perf_counter() - tick

    tick = time.perf_counter()
    wheel = lanes.wheel_paths(lc.wheel_paths)
    wheel_f = np.stack([np.interp(fs, s, w) for w in wheel.reshape(len(s), -1).T], axis=1)
    regions = regions_of(dev_f, fs, t, config, wheel_paths=wheel_f)
    timers["deformation"] = time.perf_counter() - tick

    tick = time.perf_counter()
    # the profiles' cell heights: the robust mean by default, where the grids have it (as
    # efficient as the mean on the sensor's noise; the median's noise is 1.25 times larger)
    key = "z_robust_m" if config.profiles.cell_height == "robust_mean" \
        and "z_robust_m" in grids.stats else "z_median_m"
    z_prof = np.where(np.isfinite(z_clean), grids.stats[key], np.nan)
    rel = [relative_rows(z_prof, t, *lanes.lane(k)) for k in range(lanes.n_lanes)]
    rel_pass = {p: [relative_rows(np.where(objects, np.nan, st.get(key, st["z_median_m"])), t,
                                  *lanes.lane(k)) for k in range(lanes.n_lanes)]
                for p, st in grids.passes.items()}
    longi, noise = {}, {}
    if grids.fine_z is not None:
        fs = grids.fine_stations_m
        band = config.profiles.longitudinal_band_m
        # robust means: each sample the band's cells' robust means weighted by their points
        # (its points' mean, robustly); medians: the band's median of the cells' medians.
        # The deviation map keeps the medians (a pothole's wall stays as steep), and the
        # objects it found are left out of either.
        z_long, counts = fine_clean, None
        if config.profiles.cell_height == "robust_mean" and grids.fine_robust is not None:
            z_long = np.where(np.isfinite(fine_clean), grids.fine_robust, np.nan)
            counts = grids.fine_count
        for k in range(lanes.n_lanes):
            for side, f in (("right", 0), ("left", 1)):
                offsets = np.interp(fs, s, wheel[:, k, f])
                longi[(k, side)] = (offsets, point_values(
                    longitudinal(z_long, t, offsets, band_m=band, counts=counts)))
                noise[(k, side)] = point_values(
                    longitudinal_noise(z_long, t, offsets, band_m=band, counts=counts))
    timers["profiles"] = time.perf_counter() - tick

    tick = time.perf_counter()
    rows = section_rows(grids, config, lanes, rel, rel_pass, longi, (fs, dev_f, edges_f),
                        (objects, objects_f), z_clean, survey_passes=survey_passes,
                        assumed=assumed, noise=noise)
    timers["sections"] = time.perf_counter() - tick
    return {"lanes": lanes, "reference": ref_f, "deviation": dev_f, "objects": objects,
            "deviation_stations_m": fs,
            "regions": regions, "relative": rel, "relative_pass": rel_pass,
            "longitudinal": longi, "sections": rows, "lanes_assumed": assumed}


def _deviation(z, s, t, edges, config, object_height_m):
    """Reference, deviation, object mask and heights without objects on one grid."""
    dt = float(t[1] - t[0])
    grow_cells = int(round(0.2 / dt))
    # objects too large for the fit's weights to ignore (a bus across most of its lane)
    # are taken out before the first fit: the top-hat does not need a reference
    on_road = (t[None, :] >= edges[:, :1]) & (t[None, :] <= edges[:, -1:])
    tall = tall_cells(np.where(on_road, z, np.nan), s, t, height_m=TALL_OBJECT_M,
                      size_m=TALL_OBJECT_SIZE_M)
    tall = grow(tall, grow_cells) if tall.any() else tall
    ref = reference_surface(np.where(tall, np.nan, z), s, t, edges, config)
    objects = _object_mask(z - ref, object_height_m, grow_cells) | tall
    z_clean = np.where(objects, np.nan, z)
    fits: dict = {}  # the fits on z_clean, for the calls below
    if objects.any():  # refit without the objects
        ref = reference_surface(z_clean, s, t, edges, config, fits=fits)
    rc = config.reference
    if rc.method == "road" and rc.exclude_mm > 0 and len(s) > 1:
        # refit without the depressions the first fit sank into (a large settlement)
        for _ in range(2):
            sunk = sunken_cells(z_clean - ref, s, t, depth_m=rc.exclude_mm / 1000.0,
                                core_m=config.deformation.threshold_mm / 1000.0,
                                rut_window_m=config.deformation.rut_window_m)
            if not sunk.any():
                break
            again = reference_surface(z_clean, s, t, edges, config, exclude=sunk, fits=fits)
            ref = np.where(np.isfinite(again), again, ref)
    return ref, np.where(objects, np.nan, z_clean - ref), objects, z_clean


def _less_noise(measured: float, noise: float) -> float:
    """An IRI less the IRI of its noise, in quadrature (the rectified slopes of independent
    random profiles add as their variances); the measured value where the noise's is
    unknown."""
    if not np.isfinite(noise):
        return measured
    return float(np.sqrt(max(measured * measured - noise * noise, 0.0)))


def section_rows(grids, config, lanes, rel, rel_pass, longi, deviation, objects, z, *,
                 survey_passes, assumed, noise=None) -> list[dict]:
    s, t = grids.stations_m, grids.t_m
    ds = float(s[1] - s[0]) if len(s) > 1 else 1.0
    pc, sc = config.profiles, config.sections
    thr = config.deformation.threshold_mm / 1000.0
    dx = pc.longitudinal_dx_m
    end = float(s[-1] + ds / 2)
    count = grids.stats["count"]
    fs, dev_f, _ = deviation
    out = []
    for length in sc.lengths_m:
        iri_tracks, noise_tracks = {}, {}
        start = float(grids.fine_stations_m[0] - dx / 2) if longi else 0.0
        for key, (_, h) in longi.items():
            iri_tracks[key] = iri(h, dx, segment_m=length, start_m=start)
            if noise and key in noise:
                # gaps where the profile has none, so both runs cover the same length
                n = np.where(np.isfinite(h), noise[key], np.nan)
                noise_tracks[key] = iri(n, dx, segment_m=length, start_m=start)
        first = len(out)
        for k in range(lanes.n_lanes):
            lo_all, hi_all = lanes.lane(k)
            for a in np.arange(0.0, end - 1e-9, length):
                b = min(a + length, end)
                rows = (s >= a) & (s < b)
                if not rows.any():
                    continue
                frows = (fs >= a) & (fs < b)  # the same section on the fine grid
                lo, hi = float(np.nanmedian(lo_all[rows])), float(np.nanmedian(hi_all[rows]))
                flags = []
                in_lane = (t >= lo) & (t <= hi)
                # the section's profile: with several passes the mean of the passes' own
                # profiles, each relative to its own lane edges, so that passes whose
                # heights differ by their pose errors are not mixed cell by cell
                by_pass = [(p, section_profile(rp[k][rows])[0]) for p, rp in rel_pass.items()]
                by_pass = [(p, q) for p, q in by_pass if np.isfinite(q).sum() >= 5]
                pass_profiles = [q for _, q in by_pass]
                if len(pass_profiles) >= 2:
                    prof = quiet(np.nanmean, pass_profiles, axis=0)
                else:
                    prof, _ = section_profile(rel[k][rows])
                kept: list = []
                rut = _section_rut(t, prof, lo, hi, pc, keep=kept)
                per_pass = []
                for pp in pass_profiles:
                    r = _section_rut(t, pp, lo, hi, pc)
                    if r is not None:
                        per_pass.append(r.depth_mm)
                unc = float(np.std(per_pass, ddof=1) / np.sqrt(len(per_pass))) \
                    if len(per_pass) >= 2 else float("nan")
                if len(per_pass) >= 2 and np.std(per_pass, ddof=1) > sc.max_pass_spread_mm:
                    flags.append("passes_disagree")
                if rut is None:
                    flags.append("no_profile")
                # IRI of this section from the continuous runs
                iri_r = iri_l = valid = noise_r = noise_l = np.nan
                sigma = np.nan
                if longi:
                    j = int(round(a / length))
                    segs = (iri_tracks[(k, "right")], iri_tracks[(k, "left")])
                    if j < len(segs[0].iri_m_per_km):
                        iri_r, iri_l = (float(x.iri_m_per_km[j]) for x in segs)
                        valid = float(min(x.valid_m[j] for x in segs))
                        if (k, "right") in noise_tracks:
                            noise_r, noise_l = (float(noise_tracks[(k, q)].iri_m_per_km[j])
                                                for q in ("right", "left"))
                            if pc.iri_noise_correction:
                                iri_r, iri_l = (_less_noise(v, m) for v, m in
                                                ((iri_r, noise_r), (iri_l, noise_l)))
                    sig = []
                    for side in ("right", "left"):  # longitudinal profiles are on fs
                        try:
                            sig.append(flatness_sigma_mm(longi[(k, side)][1][frows], dx))
                        except Exception:  # too short or gappy: no sigma
                            pass
                    sigma = max(sig) if sig else np.nan
                cells = rows[:, None] & in_lane[None, :]
                d = dev_f[frows][:, in_lane]
                valid_d = np.isfinite(d)
                area = (b - a) * (hi - lo)
                defo = float(100 * np.mean(np.abs(d[valid_d]) >= thr)) if valid_d.any() \
                    else np.nan
                dh = dh_m(d, thr)
                dv = dh * area if np.isfinite(dh) else np.nan
                slope = _cross_slope(z[rows][:, in_lane], t[in_lane])
                density = float(count[cells].sum() / area) if area > 0 else np.nan
                if density < sc.min_points_per_m2:
                    flags.append("low_density")
                seen = sum(1 for st in grids.passes.values() if st["count"][cells].sum() > 0)
                if survey_passes > 1 and seen < 2:
                    flags.append("few_passes")
                if assumed:
                    flags.append("lanes_assumed")
                if objects[0][cells].any() or objects[1][frows][:, in_lane].any():
                    flags.append("object_on_road")
                rut_r = rut.low.depth_mm if rut is not None else np.nan
                rut_l = rut.high.depth_mm if rut is not None else np.nan
                rut_max = rut.depth_mm if rut is not None else np.nan
                m = mci(0.0, max(rut_max, 0.0) if np.isfinite(rut_max) else 0.0,
                        sigma if np.isfinite(sigma) else None).mci \
                    if np.isfinite(rut_max) else np.nan
                out.append({"section_m": length, "lane": k + 1, "t_right_m": lo, "t_left_m": hi,
                            "s_start_m": float(a), "s_end_m": float(b),
                            "rut_right_mm": rut_r, "rut_left_mm": rut_l, "rut_max_mm": rut_max,
                            "rut_uncertainty_mm": unc, "rut_passes": len(per_pass),
                            "iri_right_m_per_km": iri_r, "iri_left_m_per_km": iri_l,
                            "mri_m_per_km": float(np.mean([iri_r, iri_l])),
                            "iri_valid_m": valid, "iri_noise_right_m_per_km": noise_r,
                            "iri_noise_left_m_per_km": noise_l,
                            "cross_slope_pct": slope,
                            "deformation_area_pct": defo, "dh_mm": 1000 * dh,
                            "dv_m3": dv, "distress_level_pct":
                                distress_level_pct(dv, area) if np.isfinite(dv) else np.nan,
                            "flatness_sigma_mm": sigma, "mci": m, "points_per_m2": density,
                            "passes": seen if grids.passes else 1, "flags": ";".join(flags),
                            "_profile": kept[0] if kept else None,
                            "_pass_profiles": [(p, q[in_lane]) for p, q in by_pass]})
        block = out[first:]
        for name in RANKED:
            ranks = rank([r[name] for r in block], worst="min" if name == "mci" else "max")
            for r, v in zip(block, ranks):
                r[f"rank_{name}"] = int(v)
    return out


def _smoothed(t, prof, lo, hi, pc):
    """The section profile's offsets and heights inside the lane, smoothed; None if too
    few."""
    inside = (t >= lo - 1e-9) & (t <= hi + 1e-9) & np.isfinite(prof)
    if inside.sum() < 5:
        return None
    tt, zz = t[inside], prof[inside]
    if pc.smooth_m > 0:
        raw = zz
        zz = smooth(tt, zz, pc.smooth_m)
        # the lane's edges lie on its markings, which may stand proud of the pavement (a
        # few mm of paint, where the wire rests): the smoother would round that narrow
        # step off, so the cells on the marking's inner half take the mean of their own
        # heights instead (a mean, not each cell: the wire rests on the highest point,
        # and a single noisy cell would lift it)
        for edge in (lo, hi):
            band = (np.abs(tt - edge) <= pc.edge_band_m + 1e-9) & np.isfinite(raw)
            if band.any():
                zz = np.where(band, raw[band].mean(), zz)
        ok = np.isfinite(zz)
        tt, zz = tt[ok], zz[ok]
    return tt, zz


def _section_rut(t, prof, lo, hi, pc, keep=None):
    got = _smoothed(t, prof, lo, hi, pc)
    if got is None:
        return None
    tt, zz = got
    if keep is not None:
        keep.append((tt, zz))
    try:
        return _rut(pc.rut_method, tt, zz, (lo, hi), pc.straightedge_m)
    except Exception:  # InputError: too few heights, or a 5-point sensor over a gap
        return None


def _cross_slope(z_rows, t):
    slopes = []
    for row in z_rows:
        ok = np.isfinite(row)
        if ok.sum() >= 5:
            slopes.append(100.0 * np.polyfit(t[ok], row[ok], 1)[0])
    return float(np.median(slopes)) if slopes else float("nan")


# --------------------------------------------------------------------------- outputs


def alignment_summary(alignment: dict) -> dict:
    """Per pass: the corrections' median and range, and the misfit to the other passes
    before and after (median RMS over the windows, mm)."""
    out = {}
    for p, c in sorted(alignment.items()):
        out[str(p)] = {
            "dt_median_mm": round(1000 * float(np.median(c.dt_m)), 1),
            "dt_range_mm": [round(1000 * float(c.dt_m.min()), 1),
                            round(1000 * float(c.dt_m.max()), 1)],
            "dz_median_mm": round(1000 * float(np.median(c.dz_m)), 1),
            "dz_range_mm": [round(1000 * float(c.dz_m.min()), 1),
                            round(1000 * float(c.dz_m.max()), 1)],
            "roll_median_pct": round(100 * float(np.median(c.roll)), 3),
            "rms_before_mm": round(1000 * float(np.nanmedian(c.rms_before_m)), 2),
            "rms_after_mm": round(1000 * float(np.nanmedian(c.rms_after_m)), 2)}
    return out


def write_alignment(alignment: dict, path: Path) -> None:
    """pass_alignment.csv: every pass's corrections per window centre."""
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("pass,s_m,dt_mm,dz_mm,roll_pct,rms_before_mm,rms_after_mm,sharpness\n")
        for p, c in sorted(alignment.items()):
            for i in range(len(c.s_m)):
                fh.write(f"{p},{c.s_m[i]:.2f},{1000 * c.dt_m[i]:.2f},{1000 * c.dz_m[i]:.2f},"
                         f"{100 * c.roll[i]:.4f},{_fmt(1000 * c.rms_before_m[i])},"
                         f"{_fmt(1000 * c.rms_after_m[i])},{_fmt(c.sharpness[i])}\n")


def write_outputs(result: dict, grids: Grids, folder: Path, *, frame, xy_unit_m: float,
                  crs, config: RoadmetryConfig) -> list[str]:
    """sections.csv, transverse_profiles.csv, longitudinal_profiles.csv and one ERD per
    lane, lanes.csv, markings.geojson, deviation.tif, deformation_regions.geojson/.csv."""
    written = []
    if grids.alignment:
        write_alignment(grids.alignment, folder / "pass_alignment.csv")
        written.append("pass_alignment.csv")
    rows = result["sections"]
    cols = list(COLUMNS) + [f"rank_{n}" for n in RANKED]
    with open(folder / "sections.csv", "w", encoding="utf-8") as fh:
        fh.write(",".join(cols) + "\n")
        for r in rows:
            fh.write(",".join(_fmt(r[c]) for c in cols) + "\n")
    written.append("sections.csv")

    s, t = grids.stations_m, grids.t_m
    lanes = result["lanes"]
    with open(folder / "section_profiles.csv", "w", encoding="utf-8") as fh:
        fh.write("section_m,lane,s_start_m,s_end_m,t_m,height_mm\n")
        for r in rows:
            if r.get("_profile") is None:
                continue
            for tt, zz in zip(*r["_profile"]):
                fh.write(f"{r['section_m']:g},{r['lane']},{r['s_start_m']:.3f},"
                         f"{r['s_end_m']:.3f},{tt:.3f},{1000 * zz:.2f}\n")
    written.append("section_profiles.csv")
    if any(r.get("_pass_profiles") for r in rows):
        with open(folder / "section_profiles_passes.csv", "w", encoding="utf-8") as fh:
            fh.write("section_m,lane,s_start_m,s_end_m,pass,t_m,height_mm\n")
            for r in rows:
                lo, hi = r["t_right_m"], r["t_left_m"]
                tt = t[(t >= lo) & (t <= hi)]
                for p, q in r.get("_pass_profiles") or ():
                    for ti, zi in zip(tt, q):
                        if np.isfinite(zi):
                            fh.write(f"{r['section_m']:g},{r['lane']},{r['s_start_m']:.3f},"
                                     f"{r['s_end_m']:.3f},{p},{ti:.3f},{1000 * zi:.2f}\n")
        written.append("section_profiles_passes.csv")
    with open(folder / "transverse_profiles.csv", "w", encoding="utf-8") as fh:
        fh.write("s_m,lane,t_m,height_mm,pass_mean_mm,pass_std_mm,pass_count\n")
        for k, rel in enumerate(result["relative"]):
            passes = [rp[k] for rp in result["relative_pass"].values()]
            stack = np.array(passes) if passes else None
            for i in range(len(s)):
                ok = np.isfinite(rel[i])
                if not ok.any():
                    continue
                for j in np.flatnonzero(ok):
                    if stack is not None:
                        v = stack[:, i, j]
                        v = v[np.isfinite(v)]
                        mean = _fmt(1000 * v.mean()) if v.size else ""
                        std = _fmt(1000 * v.std(ddof=1)) if v.size > 1 else ""
                        n = str(v.size)
                    else:
                        mean, std, n = _fmt(1000 * rel[i, j]), "", "1"
                    fh.write(f"{s[i]:.3f},{k + 1},{t[j]:.3f},{1000 * rel[i, j]:.2f},{mean},"
                             f"{std},{n}\n")
    written.append("transverse_profiles.csv")

    if result["longitudinal"]:
        from roadmetry.io.profile import Profile, write_erd

        fs = grids.fine_stations_m
        with open(folder / "longitudinal_profiles.csv", "w", encoding="utf-8") as fh:
            fh.write("s_m,lane,right_t_m,right_z_m,left_t_m,left_z_m\n")
            for k in range(lanes.n_lanes):
                (tr, zr), (tl, zl) = result["longitudinal"][(k, "right")], \
                    result["longitudinal"][(k, "left")]
                for i in range(len(fs)):
                    fh.write(f"{fs[i]:.3f},{k + 1},{tr[i]:.3f},{_fmt(zr[i], 5)},{tl[i]:.3f},"
                             f"{_fmt(zl[i], 5)}\n")
                write_erd(folder / f"longitudinal_lane{k + 1}.erd",
                          Profile(fs, (zr, zl), ("right", "left")),
                          title=f"roadmetry lane {k + 1} wheel paths")
                written.append(f"longitudinal_lane{k + 1}.erd")
        written.append("longitudinal_profiles.csv")

    with open(folder / "lanes.csv", "w", encoding="utf-8") as fh:
        fh.write("s_m," + ",".join(f"edge_{e}_t_m" for e in range(lanes.edges_m.shape[1]))
                 + "\n")
        for i in range(len(s)):
            fh.write(f"{s[i]:.3f}," + ",".join(f"{v:.3f}" for v in lanes.edges_m[i]) + "\n")
    written.append("lanes.csv")

    def world(ss, tt):
        # cell outlines reach half a cell past the frame's ends and sides: clamp them in
        ss = np.clip(np.asarray(ss, dtype=float), 0.0, frame.length_m)
        tt = np.clip(np.asarray(tt, dtype=float), -frame.half_width_m, frame.half_width_m)
        x, y = frame.to_world(ss, tt)
        return np.column_stack([x / xy_unit_m, y / xy_unit_m]).tolist()

    crs_name = {"type": "name", "properties": {"name": crs.to_string()}} if crs else None
    features = []
    for m_id, m in enumerate(lanes.markings, start=1):
        ok = np.isfinite(m.t_m)
        features.append({"type": "Feature", "properties": {
            "id": m_id, "kind": m.kind, "coverage": round(m.coverage, 3),
            "s_start_m": m.s_start_m, "s_end_m": m.s_end_m, "mean_t_m": round(m.mean_t_m, 3)},
            "geometry": {"type": "LineString", "coordinates": world(s[ok], m.t_m[ok])}})
    _geojson(folder / "markings.geojson", features, crs_name)
    written.append("markings.geojson")

    features = []
    with open(folder / "deformation_regions.csv", "w", encoding="utf-8") as fh:
        fh.write("id,kind,area_m2,max_depth_mm,mean_depth_mm,volume_m3,s_m,t_m,length_m,"
                 "width_m,s_min_m,s_max_m,t_min_m,t_max_m\n")
        for r in result["regions"]:
            b = r.polygon.bounds
            fh.write(f"{r.id},{r.kind},{r.area_m2:.3f},{r.max_depth_mm:.2f},"
                     f"{r.mean_depth_mm:.2f},{r.volume_m3:.5f},{r.s_m:.2f},{r.t_m:.3f},"
                     f"{r.length_m:.2f},{r.width_m:.2f},{b[0]:.2f},{b[2]:.2f},{b[1]:.3f},"
                     f"{b[3]:.3f}\n")
            features.append({"type": "Feature", "properties": {
                "id": r.id, "kind": r.kind, "area_m2": round(r.area_m2, 3),
                "max_depth_mm": round(r.max_depth_mm, 2), "mean_depth_mm":
                    round(r.mean_depth_mm, 2), "volume_m3": round(r.volume_m3, 5),
                "s_m": round(r.s_m, 2), "t_m": round(r.t_m, 3)},
                "geometry": _world_geometry(r.polygon, world)})
    _geojson(folder / "deformation_regions.geojson", features, crs_name)
    written += ["deformation_regions.csv", "deformation_regions.geojson"]


    spec = spec_of(result["deviation_stations_m"], t)
    with GridTiffWriter(folder / "deviation.tif", spec,
                        ("deviation_m", "reference_m")) as w:
        w.write(SurfaceGrid(spec, {"deviation_m": result["deviation"],
                                   "reference_m": result["reference"]}))
    written.append("deviation.tif")
    # the height and point-density rasters of the road frame (resampled onto the map by
    # roadmetry.export.gpkg.write_map_rasters)
    with GridTiffWriter(folder / "height.tif", spec, ("height_m",)) as w:
        z_f = grids.fine_z if grids.fine_z is not None else grids.stats["z_median_m"]
        w.write(SurfaceGrid(spec, {"height_m": z_f}))
    g_spec = spec_of(s, t)
    with GridTiffWriter(folder / "density.tif", g_spec, ("points_per_m2",)) as w:
        area = g_spec.cell_s_m * g_spec.cell_t_m
        w.write(SurfaceGrid(g_spec, {"points_per_m2": grids.stats["count"] / area}))
    written += ["height.tif", "density.tif"]
    return written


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


def _geojson(path, features, crs_name):
    doc = {"type": "FeatureCollection", "features": features}
    if crs_name:
        doc["crs"] = crs_name
    path.write_text(json.dumps(doc), encoding="utf-8")


def _fmt(v, decimals: int = 3) -> str:
    if isinstance(v, str):
        return v
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return ""
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return f"{float(v):.{decimals}f}"


def reference_at(result: dict, grids: Grids):
    """A function of road-frame points (s, t) giving the reference height there, bilinear
    between the deviation map's cell centres; NaN off the lanes."""
    f = RegularGridInterpolator((result["deviation_stations_m"], grids.t_m),
                                result["reference"], bounds_error=False, fill_value=np.nan)
    return lambda s, t: f(np.column_stack([s, t]))


def write_point_deviation(result: dict, grids: Grids, survey, config, path) -> int:
    """Every point in the frame with station_m, offset_m and deviation_m (z minus the
    reference at its (s, t); NaN off the lanes), in the input's CRS and units. With the
    passes aligned, each point is first moved by its pass's correction."""
    ref = reference_at(result, grids)  # built once, used for every chunk
    corr = grids.alignment

    def add(chunk, s, t):
        z = chunk.z
        if corr:  # a point of an aligned pass: moved as its pass's grids were
            pid = pass_ids(chunk, survey, config.grid.pass_source)
            t = np.array(t, dtype=float)
            z = np.array(z, dtype=float)
            for p, c in corr.items():
                m = pid == p
                if m.any():
                    dt, dz, roll = c.at(s[m])
                    t[m] = t[m] - dt
                    z[m] = z[m] - dz - roll * t[m]
        chunk.attrs["deviation_m"] = z - ref(s, t)

    return write_frame_points(survey, config, path, compress=True, add=add)
