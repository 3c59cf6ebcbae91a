# SPDX-License-Identifier: BSD-3-Clause
"""Measures per lane section, their ranks and quality flags.

Per lane and section (default 10 m and 100 m):

* rut depth of the right and left wheel paths and the lane's maximum, by the chosen
  method: the mean of the section's stations' depths, each on that station's transverse
  profile relative to its lane edges (:mod:`roadmetry.measures.profiles`), smoothed; and
  its uncertainty: the standard deviation of the per-pass depths (each the mean of the
  pass's stations') over the square root of the number of passes (NaN with one pass);
* IRI of both wheel paths (m/km) and MRI, with the valid length (:mod:`roadmetry.measures.iri`);
* cross slope (%) by least squares over the lane's absolute heights;
* deformation: the share of the lane's cells that are deformed: those in a deformation
  region where the regions are given (beyond the deviation threshold as the regions
  judge it, on noisy cells by the median around them:
  :func:`roadmetry.surface.deformation.detection_map`; a cell of noise is not a
  deformation), else every cell beyond the threshold; the SfM
  study's eqs. 3-5: dH = the sum of the individual deformations (the absolute
  deviations of the deformed cells) over the number of cells of the surface,
  dv = dH x area, and the level of distress = dv / (area x 0.1 m) x 100 %, which is
  dH / 0.1 m (the reading of eq. 5 that reproduces the study's Table 5);
* MCI from the rut depth, the flatness sigma of the wheel paths' profiles and a crack
  ratio of 0 (unless given);
* point density and passes seen; flags; and, per measure, the section's rank (1: the
  worst) among the sections of the same length.

Flags (``;``-separated): ``low_density`` (fewer points per m2 than the setting),
``few_passes`` (one pass only where the survey had several), ``lanes_assumed`` (no
markings found; fixed or default lane edges), ``object_on_road`` (cells standing more
than ``object_height_m`` above the reference: a vehicle or an object the ground filter
left; the car-roof study's failure case), ``passes_disagree`` (per-pass rut depths
spread more than the setting), ``no_profile`` (too few heights for a rut depth),
``gaps`` (more than ``max_gap_pct`` of the section's fine stations, between its first
and last with a height, have none across the lane: the cloud comes in strips there, as a
mobile-mapping scanner's lines through a tight turn, and strips recorded apart need not
agree in height; on the real Amsterdam corner they step by 30-70 mm).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from roadmetry.config import ProfilesConfig, SectionsConfig
from roadmetry.measures.iri import iri, less_noise
from roadmetry.measures.mci import mci
from roadmetry.measures.profiles import quiet, section_profile, smooth, smoothing_gain
from roadmetry.measures.ride import flatness_sigma_mm
from roadmetry.measures.rutting import (
    LaneRut,
    WheelPathRut,
    five_point_rut,
    straightedge_rut,
    wire_rut,
)
from roadmetry.surface.lanes import LaneLayout

#: Depth that a 100 % level of distress stands for (SfM study, Table 5), m.
DISTRESS_DEPTH_M = 0.1

COLUMNS = ("section_m", "lane", "t_right_m", "t_left_m", "s_start_m", "s_end_m",
           "rut_right_mm", "rut_left_mm", "rut_max_mm", "rut_uncertainty_mm", "rut_passes",
           "iri_right_m_per_km", "iri_left_m_per_km", "mri_m_per_km", "iri_valid_m",
           "iri_noise_right_m_per_km", "iri_noise_left_m_per_km",
           "iri_profile_right_m_per_km", "iri_profile_left_m_per_km", "cross_slope_pct", "deformation_area_pct", "dh_mm", "dv_m3", "distress_level_pct",
           "flatness_sigma_mm", "crack_ratio_pct", "crack_length_m", "mci", "points_per_m2",
           "passes", "flags")
#: Measures ranked (1: the worst: the largest, or for the MCI the smallest).
RANKED = ("rut_max_mm", "mri_m_per_km", "deformation_area_pct", "distress_level_pct", "mci")


def distress_level_pct(dv_m3: float, area_m2: float) -> float:
    """SfM study eq. 5 as its Table 5 reads: dv / (area x 0.1 m) x 100 %."""
    return float(100.0 * dv_m3 / (area_m2 * DISTRESS_DEPTH_M))


def dh_m(dev, threshold_m: float, deformed=None) -> float:
    """SfM study eq. 3: the deformed cells' absolute deviations summed, over all cells;
    the deformed cells those beyond ``threshold_m``, or the cells ``deformed`` (a mask
    of ``dev``'s shape) where given."""
    ok = np.isfinite(dev)
    d = np.abs(dev[ok])
    if d.size == 0:
        return float("nan")
    hit = d >= threshold_m if deformed is None else np.asarray(deformed)[ok]
    return float(d[hit].sum() / d.size)


def rank(values, *, worst: str = "max") -> np.ndarray:
    """Rank 1 for the worst value (``max``: largest; ``min``: smallest); NaN last."""
    v = np.asarray(values, dtype=float)
    key = np.where(np.isfinite(v), -v if worst == "max" else v, np.inf)
    order = np.argsort(key, kind="stable")
    out = np.empty(len(v), dtype=np.int64)
    out[order] = np.arange(1, len(v) + 1)
    return out


@dataclass
class SectionInputs:
    """What the sections are measured from, in the road frame.

    The 1 m grid: ``stations_m`` x ``t_m``, ``count`` (points per cell), ``pass_counts``
    (pass id -> points per cell), ``z_m`` (heights without objects: the cross slope),
    ``objects`` (cells with an object on the road); ``relative``: per lane its transverse
    profile rows relative to its edges (:func:`roadmetry.measures.profiles.relative_rows`),
    ``relative_pass``: pass id -> the same per pass; ``longitudinal``: (lane index, side)
    -> (offsets, heights) at ``fine_stations_m``, ``noise`` the same key -> series with
    their noise's statistics, (rows, stations) (the noise's IRI: the RMS of the rows'),
    measured from the passes' differences or beside the line (``noise_source``,
    :class:`roadmetry.measures.profiles.LongitudinalProfiles`); the deviation map ``deviation_m`` at ``deviation_stations_m`` x ``t_m`` with its object
    cells ``objects_fine`` and its cells in a deformation region, ``deformed`` (None:
    every cell beyond the threshold counts); ``cracks``: the survey's cracks on their mesh
    (:class:`roadmetry.pipeline.cracking.CrackSurvey`: its ``section(s0, s1, t0, t1)``
    gives an area's cracking ratio and crack length), None where not measured.
    """

    stations_m: np.ndarray
    t_m: np.ndarray
    count: np.ndarray
    lanes: LaneLayout
    relative: list
    z_m: np.ndarray
    objects: np.ndarray
    deviation_stations_m: np.ndarray
    deviation_m: np.ndarray
    objects_fine: np.ndarray
    pass_counts: dict = field(default_factory=dict)
    relative_pass: dict = field(default_factory=dict)
    longitudinal: dict = field(default_factory=dict)
    noise: dict = field(default_factory=dict)
    noise_source: str = "beside"
    fine_stations_m: np.ndarray | None = None
    survey_passes: int = 1
    lanes_assumed: bool = False
    cracks: object = None
    deformed: np.ndarray | None = None


@dataclass
class SectionTable:
    """Every lane section: ``rows`` (the :data:`COLUMNS` and a ``rank_<measure>`` per
    :data:`RANKED`), and per row its smoothed transverse profile inside the lane ((t, z),
    None without one) and its passes' profiles ((pass id, heights at the lane's offsets))."""

    rows: list[dict] = field(default_factory=list)
    profiles: list = field(default_factory=list)
    pass_profiles: list = field(default_factory=list)


def measure_sections(m: SectionInputs, pc: ProfilesConfig, sc: SectionsConfig, *,
                     threshold_mm: float) -> SectionTable:
    """Every lane section of every length in ``sc.lengths_m`` (see the module docstring),
    ranked among the sections of its length."""
    s = m.stations_m
    ds = float(s[1] - s[0]) if len(s) > 1 else 1.0
    thr = threshold_mm / 1000.0
    end = float(s[-1] + ds / 2)
    table = SectionTable()
    station_ruts: dict = {}  # (lane, station index, pass or None) -> (LaneRut or None, noise)
    # one rule a lane for the whole survey, so that its sections (and the next survey's)
    # are measured alike
    quiet_lanes = {k: _per_station([_station_rut(m, k, i, None, pc, station_ruts)
                                    for i in range(len(s))], pc)
                   for k in range(m.lanes.n_lanes)}
    for length in sc.lengths_m:
        tracks = _iri_tracks(m, pc.longitudinal_dx_m, length)
        first = len(table.rows)
        for k in range(m.lanes.n_lanes):
            for a in np.arange(0.0, end - 1e-9, length):
                b = min(a + length, end)
                got = _section(m, k, a, b, length, tracks, pc, sc, thr,
                               (station_ruts, quiet_lanes[k]))
                if got is not None:
                    table.rows.append(got[0])
                    table.profiles.append(got[1])
                    table.pass_profiles.append(got[2])
        block = table.rows[first:]
        for name in RANKED:
            ranks = rank([r[name] for r in block], worst="min" if name == "mci" else "max")
            for r, v in zip(block, ranks):
                r[f"rank_{name}"] = int(v)
    return table


def _iri_tracks(m: SectionInputs, dx: float, length: float):
    """The IRI per ``length`` of every longitudinal profile, and of its noise (the noise
    with gaps where the profile has none, so both runs cover the same length)."""
    iri_tracks, noise_tracks = {}, {}
    # the samples at their stations (the fine cells' centres), the segments from station 0
    start = float(m.fine_stations_m[0]) if m.longitudinal else 0.0
    for key, (_, h) in m.longitudinal.items():
        iri_tracks[key] = iri(h, dx, segment_m=length, start_m=start, origin_m=0.0)
        if m.noise and key in m.noise and len(m.noise[key]):
            rows = np.atleast_2d(m.noise[key])
            sq = [iri(np.where(np.isfinite(h), r, np.nan), dx, segment_m=length,
                      start_m=start, origin_m=0.0).iri_m_per_km ** 2 for r in rows]
            noise_tracks[key] = np.sqrt(np.mean(sq, axis=0))
    return iri_tracks, noise_tracks


def _section(m: SectionInputs, k: int, a, b, length, tracks, pc: ProfilesConfig,
             sc: SectionsConfig, thr: float, ruts: tuple):
    """Lane ``k``'s section [a, b): (row, profile, pass profiles), None without cells."""
    s, t = m.stations_m, m.t_m
    rows = (s >= a) & (s < b)
    if not rows.any():
        return None
    fs = m.deviation_stations_m
    frows = (fs >= a) & (fs < b)  # the same section on the fine grid
    lo_all, hi_all = m.lanes.lane(k)
    lo, hi = float(np.nanmedian(lo_all[rows])), float(np.nanmedian(hi_all[rows]))
    flags = []
    in_lane = (t >= lo) & (t <= hi)
    prof, by_pass = _lane_profile(m, k, rows)
    kept: list = []
    _rut_profile_into(t, prof, lo, hi, pc, kept)
    station_ruts, per_station = ruts
    if per_station:
        rut = _mean_rut([_station_rut(m, k, i, None, pc, station_ruts)[0]
                         for i in np.flatnonzero(rows)])
    else:  # too noisy for a wire on each station: on the section's (median) profile
        rut = _section_rut(t, prof, lo, hi, pc)
    per_pass = []
    for p, pp in by_pass:
        r = _mean_rut([_station_rut(m, k, i, p, pc, station_ruts)[0]
                       for i in np.flatnonzero(rows)]) if per_station \
            else _section_rut(t, pp, lo, hi, pc)
        if r is not None:
            per_pass.append(r.depth_mm)
    unc = float(np.std(per_pass, ddof=1) / np.sqrt(len(per_pass))) \
        if len(per_pass) >= 2 else float("nan")
    if len(per_pass) >= 2 and np.std(per_pass, ddof=1) > sc.max_pass_spread_mm:
        flags.append("passes_disagree")
    if rut is None:
        flags.append("no_profile")
    iri_r, iri_l, valid, noise_r, noise_l, raw_r, raw_l = _section_iri(
        m, k, int(round(a / length)), tracks, pc)
    sigma = _section_sigma(m, k, frows, pc.longitudinal_dx_m)
    cells = rows[:, None] & in_lane[None, :]
    area = (b - a) * (hi - lo)
    defo, dh, dv = _section_deformation(
        m.deviation_m[frows][:, in_lane], area, thr,
        None if m.deformed is None else m.deformed[frows][:, in_lane])
    density = float(m.count[cells].sum() / area) if area > 0 else np.nan
    seen = sum(1 for c in m.pass_counts.values() if c[cells].sum() > 0)
    flags += _flags(m, cells, frows, in_lane, density=density, seen=seen, sc=sc)
    rut_r = rut.low.depth_mm if rut is not None else np.nan
    rut_l = rut.high.depth_mm if rut is not None else np.nan
    rut_max = rut.depth_mm if rut is not None else np.nan
    crack_pct, crack_m = m.cracks.section(a, b, lo, hi) if m.cracks is not None \
        else (np.nan, np.nan)
    row = {"section_m": length, "lane": k + 1, "t_right_m": lo, "t_left_m": hi,
           "s_start_m": float(a), "s_end_m": float(b),
           "rut_right_mm": rut_r, "rut_left_mm": rut_l, "rut_max_mm": rut_max,
           "rut_uncertainty_mm": unc, "rut_passes": len(per_pass),
           "iri_right_m_per_km": iri_r, "iri_left_m_per_km": iri_l,
           "mri_m_per_km": float(np.mean([iri_r, iri_l])),
           "iri_valid_m": valid, "iri_noise_right_m_per_km": noise_r,
           "iri_noise_left_m_per_km": noise_l, "iri_profile_right_m_per_km": raw_r,
           "iri_profile_left_m_per_km": raw_l,
           "cross_slope_pct": _cross_slope(m.z_m[rows][:, in_lane], t[in_lane]),
           "deformation_area_pct": defo, "dh_mm": 1000 * dh, "dv_m3": dv,
           "distress_level_pct": distress_level_pct(dv, area) if np.isfinite(dv) else np.nan,
           "flatness_sigma_mm": sigma, "crack_ratio_pct": crack_pct,
           "crack_length_m": crack_m, "mci": _section_mci(rut_max, sigma, crack_pct),
           "points_per_m2": density, "passes": seen if m.pass_counts else 1,
           "flags": ";".join(flags)}
    return row, kept[0] if kept else None, [(p, q[in_lane]) for p, q in by_pass]


def _lane_profile(m: SectionInputs, k: int, rows):
    """The section's transverse profile of lane ``k``, and its passes' ((id, heights) with
    five heights or more). With several passes the profile is the mean of the passes' own
    profiles, each relative to its own lane edges, so that passes whose heights differ by
    their pose errors are not mixed cell by cell."""
    by_pass = [(p, section_profile(rp[k][rows])[0]) for p, rp in m.relative_pass.items()]
    by_pass = [(p, q) for p, q in by_pass if np.isfinite(q).sum() >= 5]
    pass_profiles = [q for _, q in by_pass]
    if len(pass_profiles) >= 2:
        prof = quiet(np.nanmean, pass_profiles, axis=0)
    else:
        prof, _ = section_profile(m.relative[k][rows])
    return prof, by_pass


def _section_iri(m: SectionInputs, k: int, j: int, tracks, pc: ProfilesConfig):
    """Segment ``j``'s IRI of lane ``k``'s right and left wheel paths from the continuous
    runs, their valid length, the IRI of their noise (NaN where none) and the profiles' own
    IRI; the noise taken off in quadrature where ``pc.iri_noise_correction`` says so (see
    :func:`corrected_iri`)."""
    iri_r = iri_l = valid = noise_r = noise_l = np.nan
    if not m.longitudinal:
        return iri_r, iri_l, valid, noise_r, noise_l, np.nan, np.nan
    iri_tracks, noise_tracks = tracks
    segs = (iri_tracks[(k, "right")], iri_tracks[(k, "left")])
    if j < len(segs[0].iri_m_per_km):
        iri_r, iri_l = (float(x.iri_m_per_km[j]) for x in segs)
        raw = (iri_r, iri_l)
        valid = float(min(x.valid_m[j] for x in segs))
        if (k, "right") in noise_tracks:
            noise_r, noise_l = (float(noise_tracks[(k, q)][j])
                                for q in ("right", "left"))
            iri_r, iri_l = (corrected_iri(v, n, pc, source=m.noise_source) for v, n in
                            ((iri_r, noise_r), (iri_l, noise_l)))
        return iri_r, iri_l, valid, noise_r, noise_l, *raw
    return iri_r, iri_l, valid, noise_r, noise_l, np.nan, np.nan


#: A noise's IRI this share of the profile's or more leaves no IRI to tell (NaN).
NOISE_ONLY = 0.9


def corrected_iri(measured: float, noise: float, pc: ProfilesConfig, *,
                  source: str = "beside") -> float:
    """A profile's IRI less its noise's in quadrature: always (``on``), never (``off``), or
    (``auto``) wherever the noise was measured from the passes' differences (``source``
    ``"passes"``: it sees all that differs between the passes) and, measured beside the
    line, where it is ``iri_noise_share`` of the profile's or more; NaN where the noise's
    is :data:`NOISE_ONLY` of it or more."""
    mode = pc.iri_noise_correction
    auto = mode == "auto" and np.isfinite(noise) and measured > 0 \
        and (source == "passes" or noise >= pc.iri_noise_share * measured)
    if mode == "on" or auto:
        if noise >= NOISE_ONLY * measured:  # the profile is its noise: no IRI to tell
            return float("nan")
        return less_noise(measured, noise)
    return measured


def _section_sigma(m: SectionInputs, k: int, frows, dx: float) -> float:
    """The larger flatness sigma of lane ``k``'s wheel paths over the section (NaN where
    both are too short or gappy)."""
    if not m.longitudinal:
        return np.nan
    sig = []
    for side in ("right", "left"):  # longitudinal profiles are on the fine stations
        try:
            sig.append(flatness_sigma_mm(m.longitudinal[(k, side)][1][frows], dx))
        except Exception:  # too short or gappy: no sigma
            pass
    return max(sig) if sig else np.nan


def _section_deformation(d, area: float, thr: float, deformed=None):
    """(deformed share %, dH m, dv m3) of the section's deviations ``d``; the deformed
    cells those beyond ``thr``, or ``deformed`` where given."""
    valid_d = np.isfinite(d)
    hit = np.abs(d) >= thr if deformed is None else deformed
    defo = float(100 * np.mean(hit[valid_d])) if valid_d.any() else np.nan
    dh = dh_m(d, thr, hit)
    dv = dh * area if np.isfinite(dh) else np.nan
    return defo, dh, dv


def _flags(m: SectionInputs, cells, frows, in_lane, *, density: float, seen: int,
           sc: SectionsConfig) -> list[str]:
    flags = []
    if density < sc.min_points_per_m2:
        flags.append("low_density")
    if m.survey_passes > 1 and seen < 2:
        flags.append("few_passes")
    if m.lanes_assumed:
        flags.append("lanes_assumed")
    if m.objects[cells].any() or m.objects_fine[frows][:, in_lane].any():
        flags.append("object_on_road")
    if gap_share(m.deviation_m[frows][:, in_lane]) > sc.max_gap_pct / 100.0:
        flags.append("gaps")
    return flags


def gap_share(d) -> float:
    """The share of the rows of ``d`` (a section's fine stations across its lane) without
    a height, between its first and last row with one (0 with fewer than two)."""
    has = np.isfinite(d).any(axis=1)
    idx = np.flatnonzero(has)
    if idx.size < 2:
        return 0.0
    return float(np.mean(~has[idx[0]:idx[-1] + 1]))


def _section_mci(rut_max_mm: float, sigma_mm: float, crack_pct: float = np.nan) -> float:
    """The MCI from the cracking ratio, rut depth and flatness sigma; where the cracks were
    not measured, with C = 0 (the summary and the report say so); NaN without a rut
    depth."""
    if not np.isfinite(rut_max_mm):
        return np.nan
    c = float(np.clip(crack_pct, 0.0, 100.0)) if np.isfinite(crack_pct) else 0.0
    return mci(c, max(rut_max_mm, 0.0), sigma_mm if np.isfinite(sigma_mm) else None).mci


def _rut(method, t, z, lane, straightedge_m):
    if method == "straightedge":
        return straightedge_rut(t, z, lane, length_m=straightedge_m)
    if method == "r48":
        return five_point_rut(t, z, lane)
    return wire_rut(t, z, lane)  # wire and mlit (the deeper wheel path of the wire)


def rut_profile(t, prof, lo, hi, pc: ProfilesConfig):
    """The transverse profile ``prof`` (heights at offsets ``t``) as the rut method takes it
    in lane [lo, hi]: the offsets and heights inside the lane, smoothed where noisy (its
    noise, what the smoothing takes out over :func:`smoothing_gain`, at least
    ``pc.smooth_noise_mm``), the edge cells at their mean, and the robust scale of what the
    smoothing takes out (NaN where ``pc.smooth_m`` is 0); None with fewer than 5 heights."""
    inside = (t >= lo - 1e-9) & (t <= hi + 1e-9) & np.isfinite(prof)
    if inside.sum() < 5:
        return None
    tt, zz = t[inside], prof[inside]
    sigma = np.nan
    if pc.smooth_m > 0:
        raw = zz
        zz = smooth(tt, zz, pc.smooth_m)
        sigma = 1.4826 * float(quiet(np.nanmedian, np.abs(raw - zz)))
        gain = smoothing_gain(pc.smooth_m, float(np.median(np.diff(tt))))
        if gain > 1e-6 and 1000 * sigma / gain < pc.smooth_noise_mm:
            zz = raw  # quiet: the wire keeps the crests the smoothing would round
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
    return tt, zz, sigma


def _rut_profile_into(t, prof, lo, hi, pc, keep: list) -> None:
    got = rut_profile(t, prof, lo, hi, pc)
    if got is not None:
        keep.append(got[:2])


def _section_rut(t, prof, lo, hi, pc, noise: list | None = None):
    """The rut of profile ``prof`` in lane [lo, hi] after smoothing (None if too few
    heights); ``noise`` gets the scale of what the smoothing took out."""
    got = rut_profile(t, prof, lo, hi, pc)
    if got is None:
        return None
    tt, zz, sigma = got
    if noise is not None:
        noise.append(sigma)
    try:
        return _rut(pc.rut_method, tt, zz, (lo, hi), pc.straightedge_m)
    except Exception:  # InputError: too few heights, or a 5-point sensor over a gap
        return None


def _station_row(m: SectionInputs, k: int, i: int, pass_id):
    """Lane ``k``'s transverse profile at station ``i`` relative to its edges: of pass
    ``pass_id``, or (None) the mean of the passes' own (each relative to its own edges)
    where two or more see it, else the combined grid's."""
    if pass_id is not None:
        return m.relative_pass[pass_id][k][i]
    rows = [rp[k][i] for rp in m.relative_pass.values() if np.isfinite(rp[k][i]).sum() >= 5]
    if len(rows) >= 2:
        return quiet(np.nanmean, rows, axis=0)
    return m.relative[k][i]


def _station_rut(m: SectionInputs, k: int, i: int, pass_id, pc: ProfilesConfig, cache: dict):
    """The rut of lane ``k`` at station ``i`` (of one pass, or of all), between that
    station's own lane edges; None where its profile is too short."""
    key = (k, int(i), pass_id)
    if key not in cache:
        lo, hi = (float(e[i]) for e in m.lanes.lane(k))
        noise: list = []
        rut = _section_rut(m.t_m, _station_row(m, k, i, pass_id), lo, hi, pc, noise) \
            if np.isfinite(lo) and np.isfinite(hi) else None
        cache[key] = (rut, noise[0] if noise else np.nan)
    return cache[key]


def _per_station(stations, pc: ProfilesConfig) -> bool:
    """Whether a lane's stations' profiles are quiet enough for a rut on each (the median
    of what their smoothing took out at most ``pc.station_noise_mm``)."""
    noise = [n for r, n in stations if r is not None and np.isfinite(n)]
    if pc.smooth_m <= 0:
        return True
    return bool(noise) and 1000 * float(np.median(noise)) <= pc.station_noise_mm


def _mean_rut(ruts, *, min_share: float = 0.3) -> LaneRut | None:
    """The stations' ruts averaged, wheel path by wheel path (depth, offset, width, area,
    heave); None where fewer than ``min_share`` of the stations have one."""
    got = [r for r in ruts if r is not None]
    if not got or len(got) < min_share * len(ruts):
        return None
    paths = []
    for side in ("low", "high"):
        values = np.array([[getattr(getattr(r, side), f.name) for f in fields(WheelPathRut)]
                           for r in got], dtype=float)
        paths.append(WheelPathRut(*(float(v) for v in quiet(np.nanmean, values, axis=0))))
    return LaneRut(*paths)


def _cross_slope(z_rows, t):
    slopes = []
    for row in z_rows:
        ok = np.isfinite(row)
        if ok.sum() >= 5:
            slopes.append(100.0 * np.polyfit(t[ok], row[ok], 1)[0])
    return float(np.median(slopes)) if slopes else float("nan")
