# SPDX-License-Identifier: BSD-3-Clause
"""Comparison with a reference survey (the car-roof study's section IV).

Transverse profiles: the reference's heights (CSV ``station_m, offset_m, height_mm``, one
profile per station, from a survey vehicle or a rod-and-level survey) have their cross
slope cancelled the way ours are (the line through the heights at the lane's edges, from
the run's ``lanes.csv``, subtracted per lane), are moved along the road by the station
offset that best matches ours (a search of Pearson's r over ``max_shift_m`` in 0.05 m
steps, refined by a parabola: the two surveys' station origins seldom agree), and are
paired with our heights at the same offsets (those of the 1 m cell the reference profile
lies in, interpolated between 5 cm cells; the search itself interpolates between
stations, for a smooth score). Heights beyond +-200 mm are removed, as the study did.
Reported: Pearson r, RMSE, bias (ours minus reference) and the slope r of the fitted
y = r x, over all pairs and per reference station.

Longitudinal profiles: both profiles are band-limited to the IRI's waveband by the IRI
filter itself (the quarter car's suspension slope, signed, after the 250 mm moving
average), then cross-correlated over lags within ``max_lag_m``; the rating at the best
lag is the correlation coefficient times the ratio of the smaller to the larger standard
deviation (so that profiles of the same shape but different amplitude do not agree), the
form of the cross-correlation agreement of Karamihas and Gillespie (UMTRI, 2002) on which
AASHTO R 56 profiler certification rests; the plain correlation and the ratio are
reported beside it.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from roadmetry.errors import InputError
from roadmetry.measures.iri import (
    INIT_LENGTH_M,
    base_samples,
    quarter_car_matrices,
    resample_profile,
)

#: Heights beyond this are removed from the comparison (the car-roof study), mm.
CLIP_MM = 200.0


def read_reference_profiles(path) -> dict[float, tuple[np.ndarray, np.ndarray]]:
    """station_m -> (offsets m, heights mm) from a CSV with ``station_m, offset_m,
    height_mm``."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such reference file; give a CSV of station_m, "
                         "offset_m, height_mm")
    with open(path, encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    need = {"station_m", "offset_m", "height_mm"}
    if not rows or not need <= set(rows[0]):
        raise InputError(f"{path}: the reference needs the columns station_m, offset_m, "
                         "height_mm (one row per height)")
    out: dict[float, list] = {}
    try:
        for r in rows:
            out.setdefault(float(r["station_m"]), []).append((float(r["offset_m"]),
                                                              float(r["height_mm"])))
    except ValueError as exc:
        raise InputError(f"{path}: a value is not a number ({exc})") from None
    return {s: (np.array([p[0] for p in v]), np.array([p[1] for p in v]))
            for s, v in sorted(out.items())}


@dataclass
class OurProfiles:
    """The run's relative transverse heights: per lane an (n_s, n_t) grid, and the lane
    edges per station."""

    stations_m: np.ndarray
    t_m: np.ndarray
    heights_mm: dict  # lane -> (n_s, n_t)
    edges_m: np.ndarray  # (n_s, n_lanes + 1)


def read_our_profiles(folder) -> OurProfiles:
    folder = Path(folder)
    for name in ("transverse_profiles.csv", "lanes.csv"):
        if not (folder / name).exists():
            raise InputError(f"{folder}: no {name}; compare a finished `roadmetry run` folder")
    tp = np.genfromtxt(folder / "transverse_profiles.csv", delimiter=",", names=True)
    lanes = np.loadtxt(folder / "lanes.csv", delimiter=",", skiprows=1, ndmin=2)
    s = lanes[:, 0]
    t = np.unique(np.round(tp["t_m"], 4))
    grids = {}
    for lane in np.unique(tp["lane"]).astype(int):
        g = np.full((len(s), len(t)), np.nan)
        sel = tp["lane"] == lane
        i = np.clip(np.searchsorted(s, tp["s_m"][sel] - 1e-6), 0, len(s) - 1)
        j = np.searchsorted(t, np.round(tp["t_m"][sel], 4))
        g[i, j] = tp["height_mm"][sel]
        grids[int(lane)] = g
    return OurProfiles(s, t, grids, lanes[:, 1:])


def _ours_at(ours: OurProfiles, lane, s, t, *, cell: bool = False):
    """Our relative height (mm) at station s, offsets t: linear in station between our
    rows (``cell``: the row whose cell holds s) and in offset between our cells; NaN
    where either side is missing."""
    st = ours.stations_m
    g = ours.heights_mm[lane]
    if s < st[0] or s > st[-1]:
        return np.full(len(t), np.nan)
    if cell:
        k = int(np.argmin(np.abs(st - s)))
        return np.interp(t, ours.t_m, g[k], left=np.nan, right=np.nan)
    i = int(np.clip(np.searchsorted(st, s) - 1, 0, len(st) - 2))
    f = (s - st[i]) / (st[i + 1] - st[i])
    rows = [np.interp(t, ours.t_m, g[k], left=np.nan, right=np.nan) for k in (i, i + 1)]
    both = (1 - f) * rows[0] + f * rows[1]
    return np.where(np.isfinite(rows[0]) & np.isfinite(rows[1]), both,
                    rows[0] if f < 0.5 else rows[1])


def _cancel(t, h, lo, hi, reach_m: float = 0.1):
    """Heights less the line through the heights at the lane edges lo and hi (each the
    median of the heights within ``reach_m`` of the edge: one wild height there must not
    tilt the whole profile); None where the profile does not reach an edge."""
    order = np.argsort(t, kind="stable")
    t, h = t[order], h[order]
    ends = []
    for e in (lo, hi):
        near = np.abs(t - e) <= reach_m
        if not near.any():
            return None
        ends.append(float(np.median(h[near])))
    inside = (t >= lo) & (t <= hi)
    line = ends[0] + (ends[1] - ends[0]) * (t[inside] - lo) / (hi - lo)
    return t[inside], h[inside] - line


def _pairs(ours: OurProfiles, ref_rel, ds, *, cell: bool = False):
    out = []
    for (s, lane), (t, h) in ref_rel.items():
        y = _ours_at(ours, lane, s + ds, t, cell=cell)
        ok = np.isfinite(y)
        out += [(s, lane, ti, hi, yi) for ti, hi, yi in zip(t[ok], h[ok], y[ok])]
    return out


def _r(pairs):
    a = np.array([p[3] for p in pairs])
    b = np.array([p[4] for p in pairs])
    keep = (np.abs(a) <= CLIP_MM) & (np.abs(b) <= CLIP_MM)  # as in the statistics
    a, b = a[keep], b[keep]
    if len(a) < 3 or np.std(a) == 0 or np.std(b) == 0:
        return -np.inf
    return float(np.corrcoef(a, b)[0, 1])


def stats(ref_mm, ours_mm) -> dict:
    """n, Pearson r, RMSE, bias (ours - reference) and the slope of y = r x, in mm."""
    x, y = np.asarray(ref_mm, float), np.asarray(ours_mm, float)
    keep = (np.abs(x) <= CLIP_MM) & (np.abs(y) <= CLIP_MM)
    x, y = x[keep], y[keep]
    if len(x) < 3:
        return {"n": int(len(x)), "pearson_r": np.nan, "rmse_mm": np.nan, "bias_mm": np.nan,
                "slope": np.nan, "removed": int((~keep).sum())}
    return {"n": int(len(x)), "pearson_r": float(np.corrcoef(x, y)[0, 1]),
            "rmse_mm": float(np.sqrt(np.mean((y - x) ** 2))), "bias_mm": float(np.mean(y - x)),
            "slope": float(np.sum(x * y) / np.sum(x * x)) if np.sum(x * x) > 0 else np.nan,
            "removed": int((~keep).sum())}


def compare_transverse(ours: OurProfiles, reference: dict, *, max_shift_m: float = 5.0):
    """(station offset found, pairs (station, lane, t, reference mm, ours mm), overall
    statistics, per-station statistics); see the module docstring."""
    ref_rel = {}
    for s, (t, h) in reference.items():
        i = int(np.argmin(np.abs(ours.stations_m - s)))
        edges = ours.edges_m[i]
        for lane in range(1, len(edges)):
            if lane not in ours.heights_mm:
                continue
            got = _cancel(t, h, edges[lane - 1], edges[lane])
            if got is not None and len(got[0]) >= 3:
                ref_rel[(s, lane)] = got
    if not ref_rel:
        raise InputError("the reference profiles reach no lane of the run from edge to edge "
                         "(within 0.1 m of both edges); check their stations and offsets")
    shifts = np.arange(-max_shift_m, max_shift_m + 1e-9, 0.05)
    score = np.array([_r(_pairs(ours, ref_rel, d)) for d in shifts])
    k = int(np.argmax(score))
    ds = float(shifts[k])
    if 0 < k < len(shifts) - 1 and np.isfinite(score[k - 1:k + 2]).all():
        a, b, c = score[k - 1], score[k], score[k + 1]
        if a - 2 * b + c < 0:
            ds += 0.05 * 0.5 * (a - c) / (a - 2 * b + c)
    # the search interpolates between our stations (a smooth score to find the peak
    # of); the heights compared are those of the 1 m cell each reference profile lies in
    pairs = _pairs(ours, ref_rel, ds, cell=True)
    overall = stats([p[3] for p in pairs], [p[4] for p in pairs])
    per = []
    for s in sorted({p[0] for p in pairs}):
        sel = [p for p in pairs if p[0] == s]
        per.append({"station_m": s} | stats([p[3] for p in sel], [p[4] for p in sel]))
    return ds, pairs, overall, per


def iri_filtered(heights, dx_m: float) -> np.ndarray:
    """The IRI filter's output: the Golden Car's signed suspension slope (m/m) of a
    profile without gaps, after the 250 mm moving average, started from the slope over
    the first 11 m (as :func:`roadmetry.measures.iri.iri`)."""
    h = np.asarray(heights, float)
    if not np.isfinite(h).all():
        raise InputError("the profile has gaps; compare gap-free stretches")
    k = base_samples(dx_m)
    slope = (h[k:] - h[:-k]) / (k * dx_m)
    st, pr = quarter_car_matrices(dx_m)
    i11 = min(len(h) - 1, int(round(INIT_LENGTH_M / dx_m)))
    x = np.zeros(4)
    x[0] = x[2] = (h[i11] - h[0]) / (i11 * dx_m)
    out = np.empty(len(slope))
    # the state-space recursion (4 states, one input): plain steps, then the output
    for n, u in enumerate(slope):
        x = st @ x + pr * u
        out[n] = x[0] - x[2]
    return out


def profile_agreement(a, b, dx_m: float, *, max_lag_m: float = 3.0) -> dict:
    """Cross-correlation agreement of two profiles sampled at ``dx_m`` (see the module
    docstring): rating, correlation, ratio of standard deviations, and the lag (m): how
    much later along the profile ``b`` shows what ``a`` shows."""
    fa, fb = iri_filtered(a, dx_m), iri_filtered(b, dx_m)
    lags = range(-int(round(max_lag_m / dx_m)), int(round(max_lag_m / dx_m)) + 1)
    best = (-np.inf, 0, np.nan, np.nan)
    for lag in lags:
        x = fa[max(0, -lag):len(fa) - max(0, lag)]
        y = fb[max(0, lag):len(fb) - max(0, -lag)]
        n = min(len(x), len(y))
        if n < 10:
            continue
        x, y = x[:n], y[:n]
        sx, sy = np.std(x), np.std(y)
        if sx == 0 or sy == 0:
            continue
        r = float(np.corrcoef(x, y)[0, 1])
        ratio = float(min(sx, sy) / max(sx, sy))
        if r * ratio > best[0]:
            best = (r * ratio, lag, r, ratio)
    return {"rating": best[0], "lag_m": best[1] * dx_m, "correlation": best[2],
            "std_ratio": best[3]}


def write_comparison(out_dir, ds, pairs, overall, per, *, longitudinal=None) -> list[str]:
    """heights.csv, locations.csv, summary.json and scatter.png into ``out_dir`` (a
    temporary folder the caller renames into place: :func:`roadmetry.export.atomic_dir`)."""
    matplotlib.use("Agg")
    out_dir = Path(out_dir)
    written = []

    def put(name, text):
        (out_dir / name).write_text(text, encoding="utf-8")
        written.append(name)

    put("heights.csv", "station_m,lane,t_m,reference_mm,ours_mm\n" + "".join(
        f"{s:.3f},{lane},{t:.3f},{x:.2f},{y:.2f}\n" for s, lane, t, x, y in pairs))
    cols = ["station_m", "n", "pearson_r", "rmse_mm", "bias_mm", "slope", "removed"]
    put("locations.csv", ",".join(cols) + "\n" + "".join(
        ",".join(f"{r[c]:.4f}" if isinstance(r[c], float) else str(r[c]) for c in cols) + "\n"
        for r in per))
    summary = {"station_offset_m": round(ds, 3), "transverse": overall,
               "clip_mm": CLIP_MM}
    if longitudinal is not None:
        summary["longitudinal"] = longitudinal
    put("summary.json", json.dumps(summary, indent=2))
    x = np.array([p[3] for p in pairs])
    y = np.array([p[4] for p in pairs])
    keep = (np.abs(x) <= CLIP_MM) & (np.abs(y) <= CLIP_MM)
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    ax.scatter(x[keep], y[keep], s=3, alpha=0.4, label="heights")
    lim = float(np.max(np.abs(np.concatenate([x[keep], y[keep]])))) if keep.any() else 1.0
    ax.plot([-lim, lim], [-lim, lim], color="k", lw=0.8, label="y = x")
    if np.isfinite(overall["slope"]):
        ax.plot([-lim, lim], [-lim * overall["slope"], lim * overall["slope"]], color="r",
                lw=0.8, label=f"y = {overall['slope']:.3f} x")
    ax.set_xlabel("reference, mm")
    ax.set_ylabel("ours, mm")
    ax.set_title(f"r = {overall['pearson_r']:.3f}, RMSE {overall['rmse_mm']:.2f} mm, "
                 f"bias {overall['bias_mm']:+.2f} mm", fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    fig.savefig(out_dir / "scatter.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append("scatter.png")
    return written


def longitudinal_pair(ours_profile, reference, dx_m: float):
    """The longest stretch where both profiles (``Profile``-like: distance_m and one
    track each) have heights, both resampled every ``dx_m`` over it: (a, b, start_m)."""
    (da, ha), (db, hb) = ours_profile, reference
    lo, hi = max(np.nanmin(da), np.nanmin(db)), min(np.nanmax(da), np.nanmax(db))
    if hi - lo < 20 * dx_m:
        raise InputError("the two longitudinal profiles overlap by too little to compare "
                         f"({max(hi - lo, 0):.1f} m)")
    grid = np.arange(lo, hi, dx_m)

    def onto(d, h):  # regular first (gaps stay gaps), then linearly onto the common grid
        start, reg = resample_profile(d, h, dx_m=dx_m)
        x = start + np.arange(len(reg)) * dx_m
        bad = np.interp(grid, x, (~np.isfinite(reg)).astype(float), left=1.0, right=1.0)
        return np.where(bad > 0, np.nan, np.interp(grid, x, np.nan_to_num(reg)))

    ra, rb = onto(da, ha), onto(db, hb)
    ok = np.isfinite(ra) & np.isfinite(rb)
    # the longest run of samples where both are valid
    best, start = (0, 0), None
    for i, v in enumerate(np.append(ok, False)):
        if v and start is None:
            start = i
        elif not v and start is not None:
            if i - start > best[1] - best[0]:
                best = (start, i)
            start = None
    a, b = ra[best[0]:best[1]], rb[best[0]:best[1]]
    if len(a) < 20:
        raise InputError("the longitudinal profiles share no gap-free stretch to compare")
    return a, b, float(grid[best[0]])
