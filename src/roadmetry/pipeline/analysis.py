# SPDX-License-Identifier: BSD-3-Clause
"""The analysis after gridding, step by step: lanes, reference and deviation,
deformation regions, profiles and sections, each a function of the grids (and the
steps before it) returning a typed result.

Steps (each timed in the run's log): ``lanes`` (:mod:`roadmetry.surface.lanes`),
``cracks`` (given by the run: :mod:`roadmetry.pipeline.cracking`, on the points),
``reference`` (:mod:`roadmetry.surface.deviation`; deviation = median height - reference,
with what stands on the road taken out), ``deformation`` (:mod:`roadmetry.surface.deformation`),
``profiles`` (:mod:`roadmetry.measures.profiles`) and ``sections``
(:mod:`roadmetry.condition.sections`). The configuration is unpacked here: the stages take
explicit arguments or their own section of it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from roadmetry.condition.sections import SectionInputs, SectionTable, measure_sections
from roadmetry.config import RoadmetryConfig
from roadmetry.measures.profiles import (
    LongitudinalProfiles,
    TransverseProfiles,
    line_profile,
    pass_noise,
    point_values,
    relative_rows,
)
from roadmetry.surface.deformation import Region, deformation_regions, region_mask
from roadmetry.surface.deviation import Deviation, deviation
from roadmetry.surface.lanes import LaneLayout, find_lanes
from roadmetry.surface.survey_grid import SurveyGrids

#: Lane edges assumed when neither markings nor a paved extent are found: one 3.5 m lane
#: on the path.
ASSUMED_EDGES_M = (-1.75, 1.75)


@dataclass
class Analysis:
    """Every measure of a survey.

    ``lanes`` (``lanes_assumed``: no markings found); ``deviation``: the reference,
    deviation and objects on the deviation map's grid, whose stations are
    ``deviation_stations_m`` (the fine grid's where there is one); ``objects``: the 1 m
    cells with an object on the road; ``regions``: the deformation regions;
    ``transverse`` and ``longitudinal`` profiles; ``sections``: the lane sections;
    ``cracks``: what the crack step found (None without one).
    """

    lanes: LaneLayout
    lanes_assumed: bool
    deviation: Deviation
    deviation_stations_m: np.ndarray
    objects: np.ndarray
    regions: list[Region]
    transverse: TransverseProfiles
    longitudinal: LongitudinalProfiles
    sections: SectionTable
    cracks: object = None


def analyse(grids: SurveyGrids, config: RoadmetryConfig, *, survey_passes: int = 1,
            timers: dict | None = None, cracks=None) -> Analysis:
    """Every measure of the survey, step by step (see the module docstring); ``timers``
    (a dict), when given, gets each step's wall seconds. ``cracks``: the crack step, a
    function of the lanes returning the survey's cracks
    (:func:`roadmetry.pipeline.cracking.measure_cracks` on the points), whose cracking
    ratios the sections take; None: none."""
    timers = {} if timers is None else timers
    tick = time.perf_counter()
    lanes, assumed = lanes_of(grids, config)
    timers["lanes"] = time.perf_counter() - tick

    found_cracks = None
    if cracks is not None:
        tick = time.perf_counter()
        found_cracks = cracks(lanes)
        timers["cracks"] = time.perf_counter() - tick

    tick = time.perf_counter()
    coarse, fine, fs = deviation_maps(grids, lanes, config)
    timers["reference"] = time.perf_counter() - tick

    tick = time.perf_counter()
    wheel = lanes.wheel_paths(config.lanes.wheel_paths)
    s = grids.stations_m
    wheel_f = np.stack([np.interp(fs, s, w) for w in wheel.reshape(len(s), -1).T], axis=1)
    regions = regions_of(fine.deviation_m, fs, grids.t_m, config, wheel_paths=wheel_f)
    timers["deformation"] = time.perf_counter() - tick

    tick = time.perf_counter()
    transverse = transverse_profiles(grids, lanes, coarse, config)
    longi = longitudinal_profiles(grids, lanes, fine, wheel, config)
    timers["profiles"] = time.perf_counter() - tick

    tick = time.perf_counter()
    inputs = SectionInputs(
        grids.stations_m, grids.t_m, grids.stats["count"], lanes, transverse.relative,
        coarse.z_clean_m, coarse.objects, fs, fine.deviation_m, fine.objects,
        pass_counts={p: st["count"] for p, st in grids.passes.items()},
        relative_pass=transverse.relative_pass, longitudinal=longi.tracks, noise=longi.noise,
        noise_source=longi.noise_source,
        fine_stations_m=grids.fine_stations_m, survey_passes=survey_passes,
        lanes_assumed=assumed, deformed=region_mask(regions, fine.deviation_m.shape),
        cracks=found_cracks if found_cracks is not None and found_cracks.measured else None)
    sections = measure_sections(inputs, config.profiles, config.sections,
                                threshold_mm=config.deformation.threshold_mm)
    timers["sections"] = time.perf_counter() - tick
    return Analysis(lanes, assumed, fine, fs, coarse.objects, regions, transverse, longi,
                    sections, found_cracks)


def lanes_of(grids: SurveyGrids, config: RoadmetryConfig) -> tuple[LaneLayout, bool]:
    """The lanes from the markings (or the fixed edges); one assumed lane on the path
    (:data:`ASSUMED_EDGES_M`) where none is found. Also whether the lanes are assumed."""
    s, t = grids.stations_m, grids.t_m
    lc = config.lanes
    lanes = find_lanes(grids.stats, s, t, fixed_edges=lc.fixed_edges_m,
                       min_contrast=lc.min_contrast, window_m=lc.window_m,
                       max_width_m=lc.max_width_m, curb_step_m=lc.curb_step_m,
                       knot_m=lc.knot_m, min_length_m=lc.min_length_m)
    assumed = lanes.source == "assumed"
    if lanes.n_lanes == 0:
        lanes = LaneLayout(s, np.tile(np.asarray(ASSUMED_EDGES_M), (len(s), 1)),
                           lanes.markings, lanes.curbs_m, source="assumed")
        assumed = True
    return lanes, assumed


def deviation_of(z, s, t, edges, config: RoadmetryConfig) -> Deviation:
    """The configured reference and deviation of grid ``z`` (stations ``s``, offsets
    ``t``) over lane edges ``edges``."""
    return deviation(z, s, t, edges, config.reference,
                     threshold_mm=config.deformation.threshold_mm,
                     rut_window_m=config.deformation.rut_window_m,
                     object_height_m=config.sections.object_height_m)


def deviation_maps(grids: SurveyGrids, lanes: LaneLayout, config: RoadmetryConfig):
    """The deviation of the 1 m grid and of the fine grid (25 cm along the road) where
    there is one (a settlement 2 m across spans only two 1 m cells): (1 m, fine, the fine
    stations). An object seen in a fine cell takes out the 1 m cell around it too."""
    s, t = grids.stations_m, grids.t_m
    coarse = deviation_of(grids.stats.get("z_median_m"), s, t, lanes.edges_m, config)
    if grids.fine_z is None:
        return coarse, coarse, s
    fs = grids.fine_stations_m
    edges_f = np.column_stack([np.interp(fs, s, e) for e in lanes.edges_m.T])
    fine = deviation_of(grids.fine_z, fs, t, edges_f, config)
    step = max(1, int(round((s[1] - s[0]) / (fs[1] - fs[0])))) if len(s) > 1 else 1
    rows = np.minimum(np.arange(len(fs)) // step, len(s) - 1)
    seen = np.zeros_like(coarse.objects)
    np.logical_or.at(seen, rows, fine.objects)
    objects = coarse.objects | seen
    coarse = Deviation(coarse.reference_m, coarse.deviation_m, objects,
                       np.where(objects, np.nan, coarse.z_clean_m))
    return coarse, fine, fs


def regions_of(dev, s, t, config: RoadmetryConfig, *, wheel_paths=None) -> list[Region]:
    """The deformation regions of deviation grid ``dev`` (stations ``s``, offsets ``t``)
    with the configured clustering."""
    dc = config.deformation
    return deformation_regions(dev, s, t, rut_window_m=dc.rut_window_m,
                               threshold_m=dc.threshold_mm / 1000.0, eps_m=dc.eps_m,
                               min_samples=dc.min_samples, min_area_m2=dc.min_area_m2,
                               wheel_paths=wheel_paths, depth_window_m=dc.depth_window_m)


def _profile_key(grids: SurveyGrids, config: RoadmetryConfig) -> str:
    """The cells' height the profiles take: the robust mean by default, where the grids
    have it (as efficient as the mean on the sensor's noise; the median's noise is 1.25
    times larger)."""
    return "z_robust_m" if config.profiles.cell_height == "robust_mean" \
        and "z_robust_m" in grids.stats else "z_median_m"


def transverse_profiles(grids: SurveyGrids, lanes: LaneLayout, coarse: Deviation,
                        config: RoadmetryConfig) -> TransverseProfiles:
    """Each lane's transverse profile rows relative to its edges (the cross slope
    cancelled at the markings), of the combined grid and of each pass, objects left out."""
    t = grids.t_m
    key = _profile_key(grids, config)
    z_prof = np.where(np.isfinite(coarse.z_clean_m), grids.stats[key], np.nan)
    rel = [relative_rows(z_prof, t, *lanes.lane(k)) for k in range(lanes.n_lanes)]
    rel_pass = {p: [relative_rows(np.where(coarse.objects, np.nan,
                                           st.get(key, st["z_median_m"])), t, *lanes.lane(k))
                    for k in range(lanes.n_lanes)]
                for p, st in grids.passes.items()}
    return TransverseProfiles(rel, rel_pass)


def longitudinal_profiles(grids: SurveyGrids, lanes: LaneLayout, fine: Deviation, wheel,
                          config: RoadmetryConfig) -> LongitudinalProfiles:
    """Each lane's right and left wheel-path profiles on the fine grid, and their noise;
    none without a fine grid.

    Robust means: each sample the band's cells' robust means weighted by their points
    (its points' mean, robustly); medians: the band's median of the cells' medians. The
    deviation map keeps the medians (a pothole's wall stays as steep), and the objects it
    found are left out of either."""
    out = LongitudinalProfiles(grids.fine_stations_m)
    if grids.fine_z is None:
        return out
    s, t, fs = grids.stations_m, grids.t_m, grids.fine_stations_m
    pc = config.profiles
    z_long, counts = fine.z_clean_m, None
    if config.profiles.cell_height == "robust_mean" and grids.fine_robust is not None:
        z_long = np.where(np.isfinite(fine.z_clean_m), grids.fine_robust, np.nan)
        counts = np.ascontiguousarray(grids.fine_count, dtype=np.float64)  # once, not a path
    passes = pass_profile_grids(grids, fine, config)
    for k in range(lanes.n_lanes):
        for side, f in (("right", 0), ("left", 1)):
            offsets = np.interp(fs, s, wheel[:, k, f])
            h, noise = line_profile(z_long, t, offsets, footprint_m=pc.footprint_m,
                                    noise_band_m=pc.noise_band_m, counts=counts)
            out.tracks[(k, side)] = (offsets, point_values(h))
            if passes:
                rows = pass_noise(*passes, t, offsets, footprint_m=pc.footprint_m)
                out.noise[(k, side)] = np.array([point_values(r) for r in rows])
                out.noise_source = "passes"
            else:
                out.noise[(k, side)] = point_values(noise)[None, :]
    return out


def pass_profile_grids(grids: SurveyGrids, fine: Deviation, config: RoadmetryConfig):
    """The aligned passes' fine cells the longitudinal noise is measured from
    (``profiles.noise_estimate``): (heights per pass, counts per pass), objects left out,
    or None where the estimate is beside the line (one pass, or so set)."""
    est = config.profiles.noise_estimate
    ids = sorted(grids.fine_passes)
    if est == "beside" or len(ids) < 2 or grids.fine_z is None:
        return None
    robust = config.profiles.cell_height == "robust_mean"
    keep = np.isfinite(fine.z_clean_m)
    zs, cs = [], []
    for p in ids:
        c_p, z_p, r_p = grids.fine_passes[p]
        z = r_p if robust and r_p is not None else z_p
        zs.append(np.where(keep, z, np.nan))
        cs.append(np.asarray(c_p, dtype=np.float64))
    return zs, cs
