# SPDX-License-Identifier: BSD-3-Clause
"""Lane markings, curbs and lanes in the road frame, from the surface grid.

Markings are found in the grid's brightness (intensity for LiDAR; the mean of red,
green and blue for coloured clouds) by their contrast with the pavement next to
them, never by one global value: each cell is compared with the median of its row
within ``window_m`` across the road. A run of bright cells across the road no wider
than ``max_width_m``, each within 5 cm of the median height beside it (paint lies on the
pavement; a wall's face or a car's body does not), is one observation of a marking at
its brightness-weighted offset. Curbs are height steps of ``curb_step_m`` (8 cm) or
more over 0.3 m across the road; bright cells on a curb's face and stone (0.1 m on its
low side to 0.3 m on its high side) are never markings (a curb's stone is as bright as
paint to a LiDAR).

Observations are tracked along the road (each joins the track whose last offset lies
within ``track_gap_m`` across and 30 m along; else it starts a track), a statistical
outlier filter removes those more than 3 scaled MADs off a running median of their
track, and each track becomes a smooth offset t(s) by robust least squares: a
piecewise-linear curve with knots every ``knot_m`` and a light penalty on the
second differences of its knots (so a dashed line's gaps are bridged straight),
refitted with Tukey biweights, so it follows curves of the path and lane changes.
A marking painted over more than 60 % of its span is ``solid``, otherwise
``dashed``; tracks shorter than ``min_length_m`` or painted over less than 20 % of their
span (bright bits of cars and debris in a row) are dropped.

Lanes lie between neighbouring markings 2.4-5.5 m apart; they are numbered from the
rightmost in the direction of rising station (t positive to the left). Fixed lane
edges replace the markings where a road has none. Where neither is there,
:func:`paved_lanes` assumes lanes over the carriageway: the offsets with heights at 40 %
of the stations around each station (20 m) that hold the path, bounded by curbs (followed
along the road) and by parking strips (where cars stand at 5 % of the stations or more),
split into round(width / 3.5 m) lanes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import median_filter, uniform_filter1d

from roadmetry.measures.profiles import quiet
from roadmetry.surface.reference import tall_cells

#: Lane widths accepted between neighbouring markings, m.
LANE_WIDTH_M = (2.4, 5.5)
#: A track painted over less of its span than this is not a marking (a dashed line,
#: 3 m in 9 m, has a third).
MIN_COVERAGE = 0.2


@dataclass
class Marking:
    """One marking: its fitted offset at the grid's stations (NaN outside its span)."""

    t_m: np.ndarray
    kind: str
    coverage: float
    s_start_m: float
    s_end_m: float
    observations: int

    @property
    def mean_t_m(self) -> float:
        return float(np.nanmean(self.t_m))


@dataclass
class LaneLayout:
    """Lane edges per station: ``edges_m[i, k]`` the k-th edge (right to left) at station
    ``stations_m[i]``; lane k lies between edges k and k + 1."""

    stations_m: np.ndarray
    edges_m: np.ndarray
    markings: list[Marking] = field(default_factory=list)
    curbs_m: list[np.ndarray] = field(default_factory=list)  # per station: curb offsets
    source: str = "markings"  # or "fixed"

    @property
    def n_lanes(self) -> int:
        return max(0, self.edges_m.shape[1] - 1)

    def lane(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        return self.edges_m[:, k], self.edges_m[:, k + 1]

    def wheel_paths(self, fractions=(0.25, 0.75)) -> np.ndarray:
        """(n_stations, n_lanes, len(fractions)) offsets of the wheel paths."""
        lo, hi = self.edges_m[:, :-1], self.edges_m[:, 1:]
        return np.stack([lo + f * (hi - lo) for f in fractions], axis=-1)


def brightness(stats: dict) -> np.ndarray | None:
    """The grid's brightness: intensity, else the mean colour; None without either."""
    if "intensity_mean" in stats:
        return stats["intensity_mean"]
    if "red_mean" in stats:
        return (stats["red_mean"] + stats["green_mean"] + stats["blue_mean"]) / 3.0
    return None


def contrast(bright: np.ndarray, cell_t_m: float, *, window_m: float = 2.0) -> np.ndarray:
    """Brightness over the median of its row within ``window_m`` across, minus 1."""
    local = _local_median(bright, cell_t_m, window_m)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.isfinite(bright) & (local > 0), bright / local - 1.0, np.nan)


def _local_median(values, cell_t_m, window_m):
    """Median of each row within ``window_m`` across (NaN cells filled with the row's)."""
    k = max(3, int(round(window_m / cell_t_m)) | 1)
    row_median = quiet(np.nanmedian, values, axis=1, keepdims=True)
    filled = np.where(np.isfinite(values), values, np.nan_to_num(row_median))
    return median_filter(filled, size=(1, k), mode="nearest")


def curb_mask(z: np.ndarray, cell_t_m: float, *, step_m: float = 0.08,
              across_m: float = 0.3) -> np.ndarray:
    """Cells at a height step of ``step_m`` or more within ``across_m`` across the road."""
    k = max(1, int(round(across_m / cell_t_m / 2)))
    up = np.full(z.shape, np.nan)
    up[:, k:-k] = np.abs(z[:, 2 * k:] - z[:, :-2 * k])
    return np.nan_to_num(up, nan=0.0) >= step_m


def curbs(z: np.ndarray, t_centres: np.ndarray, *, step_m: float = 0.08,
          across_m: float = 0.3):
    """Per row, the curbs: (offset of the step, +1 if the high side is to the left else -1),
    the step placed at the steepest cell of each run of :func:`curb_mask` cells."""
    dt = float(t_centres[1] - t_centres[0])
    mask = curb_mask(z, dt, step_m=step_m, across_m=across_m)
    grad = np.full(z.shape, 0.0)
    grad[:, 1:-1] = np.nan_to_num(z[:, 2:] - z[:, :-2], nan=0.0)
    pad = np.zeros((z.shape[0], 1), dtype=bool)
    edges = np.diff(np.hstack([pad, mask, pad]).astype(np.int8), axis=1)
    out = []
    for i in range(z.shape[0]):
        row = []
        for a, b in zip(np.flatnonzero(edges[i] == 1), np.flatnonzero(edges[i] == -1)):
            j = a + int(np.argmax(np.abs(grad[i, a:b])))
            row.append((float(t_centres[j]), 1.0 if grad[i, j] > 0 else -1.0))
        out.append(row)
    return out


def observations(candidate: np.ndarray, weight: np.ndarray, t_centres: np.ndarray, *,
                 max_width_m: float = 0.4) -> tuple[np.ndarray, np.ndarray]:
    """(row, t) of every run of candidate cells across the road no wider than allowed."""
    dt = float(t_centres[1] - t_centres[0])
    rows, ts = [], []
    pad = np.zeros((candidate.shape[0], 1), dtype=bool)
    edges = np.diff(np.hstack([pad, candidate, pad]).astype(np.int8), axis=1)
    for i in range(candidate.shape[0]):
        starts = np.flatnonzero(edges[i] == 1)
        ends = np.flatnonzero(edges[i] == -1)
        for a, b in zip(starts, ends):
            if (b - a) * dt > max_width_m + 1e-9:
                continue
            w = np.clip(weight[i, a:b], 1e-6, None)
            rows.append(i)
            ts.append(float(np.sum(w * t_centres[a:b]) / np.sum(w)))
    return np.asarray(rows, dtype=np.int64), np.asarray(ts)


def track(rows, ts, stations, *, gap_m: float = 0.3, max_skip_m: float = 30.0):
    """Group observations into tracks along the road; returns a track id per one."""
    order = np.lexsort((ts, rows))
    ids = np.full(len(rows), -1, dtype=np.int64)
    last_s: list[float] = []
    last_t: list[float] = []
    for j in order:
        s, t = stations[rows[j]], ts[j]
        best, dist = -1, gap_m
        for k in range(len(last_t)):
            if s - last_s[k] <= max_skip_m and abs(t - last_t[k]) <= dist:
                best, dist = k, abs(t - last_t[k])
        if best < 0:
            best = len(last_t)
            last_s.append(s)
            last_t.append(t)
        last_s[best], last_t[best] = s, t
        ids[j] = best
    return ids


def fit_offset(s_obs, t_obs, stations, *, knot_m: float = 20.0, iterations: int = 5):
    """Robust piecewise-linear t(s) (knots every ``knot_m``, Tukey biweights) evaluated at
    ``stations`` within the observations' span (NaN outside)."""
    s_obs = np.asarray(s_obs, dtype=float)
    t_obs = np.asarray(t_obs, dtype=float)
    a, b = s_obs.min(), s_obs.max()
    n_knots = max(2, int(np.ceil((b - a) / knot_m)) + 1)

    def basis(s):
        u = np.clip((s - a) / max(b - a, 1e-9) * (n_knots - 1), 0, n_knots - 1 - 1e-12)
        i = np.floor(u).astype(int)
        f = u - i
        m = np.zeros((len(s), n_knots))
        m[np.arange(len(s)), i] = 1 - f
        m[np.arange(len(s)), np.minimum(i + 1, n_knots - 1)] += f
        return m

    design = basis(s_obs)
    w = np.ones(len(s_obs))
    # a light second-difference penalty (a P-spline) keeps knots with few observations
    # (a dashed line's gaps) on the line through their neighbours
    d2 = np.diff(np.eye(n_knots), n=2, axis=0)
    penalty = 0.005 * len(s_obs) / n_knots * (d2.T @ d2) + 1e-9 * np.eye(n_knots)
    for _ in range(iterations):
        aw = design * w[:, None]
        coef = np.linalg.solve(design.T @ aw + penalty, aw.T @ t_obs)
        r = t_obs - design @ coef
        # a marking's observed offset scatters by a cell or so: never trust a scale below 1 cm
        scale = max(1.4826 * np.median(np.abs(r)), 0.01)
        u = r / (4.685 * scale)
        w = np.where(np.abs(u) < 1, (1 - u ** 2) ** 2, 0.0)
    out = np.full(len(stations), np.nan)
    inside = (stations >= a - 1e-9) & (stations <= b + 1e-9)
    out[inside] = basis(stations[inside]) @ coef
    return out


def find_markings(bright, z, stations, t_centres, *, min_contrast: float = 0.8,
                  window_m: float = 2.0, max_width_m: float = 0.4, curb_step_m: float = 0.08,
                  track_gap_m: float = 0.3, knot_m: float = 20.0, min_length_m: float = 15.0):
    """Markings and curb offsets from a brightness and a height grid (n_s, n_t)."""
    dt = float(t_centres[1] - t_centres[0])
    ds = float(stations[1] - stations[0]) if len(stations) > 1 else 1.0
    con = contrast(bright, dt, window_m=window_m)
    steps = curbs(z, t_centres, step_m=curb_step_m)
    candidate = np.nan_to_num(con, nan=0.0) >= min_contrast
    # paint lies on the pavement: a bright cell standing off the pavement beside it (a
    # wall's face, a car's body, a sign) is not a marking
    candidate &= np.nan_to_num(np.abs(z - _local_median(z, dt, window_m)), nan=1.0) <= 0.05
    for i, row in enumerate(steps):  # the curb's stone and its face are never paint
        for t_step, high in row:
            u = (t_centres - t_step) * high  # positive on the high side
            candidate[i, (u > -0.1) & (u < 0.3)] = False
    rows, ts = observations(candidate, np.nan_to_num(con, nan=0.0), t_centres,
                            max_width_m=max_width_m)
    curb_offsets = [np.array([c[0] for c in row]) for row in steps]
    if len(rows) == 0:
        return [], curb_offsets
    ids = track(rows, ts, stations, gap_m=track_gap_m)
    markings = []
    for k in np.unique(ids):
        sel = ids == k
        s_obs, t_obs = stations[rows[sel]], ts[sel]
        if len(s_obs) < 3 or s_obs.max() - s_obs.min() < min_length_m:
            continue
        # statistical outlier filter: off a running median by more than 3 scaled MADs
        order = np.argsort(s_obs)
        s_obs, t_obs = s_obs[order], t_obs[order]
        run = median_filter(t_obs, size=min(len(t_obs), 9) | 1, mode="nearest")
        dev = np.abs(t_obs - run)
        keep = dev <= 3 * 1.4826 * np.median(dev) + 0.02
        s_obs, t_obs = s_obs[keep], t_obs[keep]
        fitted = fit_offset(s_obs, t_obs, stations, knot_m=knot_m)
        span = s_obs.max() - s_obs.min() + ds
        coverage = float(min(1.0, len(np.unique(s_obs)) * ds / span))
        if coverage < MIN_COVERAGE:  # scattered bright spots (cars, debris), not paint
            continue
        markings.append(Marking(fitted, "solid" if coverage > 0.6 else "dashed", coverage,
                                float(s_obs.min()), float(s_obs.max()), int(len(s_obs))))
    markings.sort(key=lambda m: m.mean_t_m)
    return markings, curb_offsets


def lanes_from_markings(markings, stations, *, widths=LANE_WIDTH_M) -> np.ndarray:
    """Lane edges (n_s, n_lanes + 1) between neighbouring markings whose separation lies
    in ``widths``: a chain of markings from right to left. Where a marking does not reach
    a station, its offset there is carried from its nearest fitted station."""
    if len(markings) < 2:
        return np.zeros((len(stations), 0))
    ts = []
    for m in markings:
        t = m.t_m.copy()
        ok = np.isfinite(t)
        t[~ok] = np.interp(stations[~ok], stations[ok], t[ok])  # held flat outside its span
        ts.append(t)
    ts = np.array(ts)
    order = np.argsort(np.nanmedian(ts, axis=1))
    ts = ts[order]
    # the longest chain of neighbours a lane width apart (markings sorted right to left)
    gap = np.nanmedian(np.diff(ts, axis=0), axis=1)
    chains, current = [], [0]
    for k, g in enumerate(gap):
        if widths[0] <= g <= widths[1]:
            current.append(k + 1)
        elif g < widths[0]:  # a second line beside one (a double centre line): keep the first
            continue
        else:
            chains.append(current)
            current = [k + 1]
    chains.append(current)
    best = max(chains, key=len)
    if len(best) < 2:
        return np.zeros((len(stations), 0))
    return ts[best].T


def paved_lanes(count, z, stations, t_centres, curb_offsets, *, lane_m: float = 3.5,
                min_share: float = 0.4, path_t_m: float = 0.0, objects=None,
                parked_share: float = 0.05, window_m: float = 20.0) -> np.ndarray:
    """Assumed lane edges (n_s, k + 1) over the carriageway; (n_s, 0) if none.

    The carriageway at each station, over ``window_m`` of road around it: the offsets with
    heights at ``min_share`` of those stations or more, uninterrupted by a curb (a step at
    that offset, give or take 10 cm, on a fifth of the stations within a quarter of
    ``window_m``) or by a parking
    strip (``objects``, cells where something stands on the road, at ``parked_share`` of
    all the stations or more: parked cars, two or three along 100 m; never within 1 m of
    the path, where the traffic ahead of the vehicle stands); of those the run that holds
    the path (``path_t_m``: the vehicle drove on it; a station where none does takes its
    neighbours' edges; where none does anywhere, the path runs beside the road and each
    station's widest run is taken). Its edges follow the
    curbs along the road (a running median over ``window_m``), as the path need not run
    parallel to them. The rule: ``round(width / lane_m)`` lanes (at least one, the median
    width) of equal width."""
    count = np.asarray(count)
    n_s, n_t = count.shape
    ds = float(stations[1] - stations[0]) if n_s > 1 else 1.0
    rows = max(1, int(round(window_m / ds))) | 1

    def local(mask, size=rows):  # share of the stations within window_m
        return uniform_filter1d(mask.astype(float), size=size, axis=0, mode="nearest")

    kerb = np.zeros((n_s, n_t), dtype=bool)
    for i, row in enumerate(curb_offsets):
        for c in row:
            kerb[i, np.abs(t_centres - c) <= 0.1] = True
    # a kerb over a quarter of the window: it may run at an angle to the path
    run = (local(count > 0) >= min_share) & ~(local(kerb, max(1, rows // 4) | 1) >= 0.2)
    if objects is not None:
        run &= ~((objects.mean(axis=0) >= parked_share)
                 & (np.abs(t_centres - path_t_m) > 1.0))[None, :]
    dt = float(t_centres[1] - t_centres[0])
    lo, hi = np.full(n_s, np.nan), np.full(n_s, np.nan)
    pad = np.zeros((n_s, 1), dtype=bool)
    steps = np.diff(np.hstack([pad, run, pad]).astype(np.int8), axis=1)
    widest = [None] * n_s
    for i in range(n_s):
        starts, ends = np.flatnonzero(steps[i] == 1), np.flatnonzero(steps[i] == -1)
        if not len(starts):
            continue
        holding = [(a, b) for a, b in zip(starts, ends)
                   if t_centres[a] - dt / 2 <= path_t_m <= t_centres[b - 1] + dt / 2]
        widest[i] = max(zip(starts, ends), key=lambda ab: ab[1] - ab[0])
        if holding:
            a, b = holding[0]
            lo[i], hi[i] = t_centres[a] - dt / 2, t_centres[b - 1] + dt / 2
    if not np.isfinite(lo).any():  # the path runs beside the road: its widest run
        for i, ab in enumerate(widest):
            if ab is not None:
                lo[i], hi[i] = t_centres[ab[0]] - dt / 2, t_centres[ab[1] - 1] + dt / 2
    # a station whose run does not hold the path (the data thins out at the frame's
    # ends) takes its neighbours' edges, never a sidewalk's
    ok = np.isfinite(lo)
    if not ok.any():
        return np.zeros((n_s, 0))
    idx = np.arange(n_s)
    lo, hi = (median_filter(np.interp(idx, idx[ok], v[ok]), size=rows, mode="reflect")
              for v in (lo, hi))
    n = max(1, int(round(float(np.median(hi - lo)) / lane_m)))
    return lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, n + 1)[None, :]


def find_lanes(stats: dict, stations, t_centres, *, fixed_edges=None, **kw) -> LaneLayout:
    """Lanes from the grid's statistics (``intensity_mean`` or colour, ``z_median_m``), or
    from ``fixed_edges`` (offsets right to left) when given; lanes over the paved extent
    (``source="assumed"``) when no marking pair is found."""
    bright = brightness(stats)
    z = stats.get("z_median_m", stats.get("z_mean_m"))
    if bright is None:  # no brightness: no markings, but the curbs are in the heights
        markings = []
        steps = curbs(z, t_centres, step_m=kw.get("curb_step_m", 0.08))
        curb_offsets = [np.array([c[0] for c in row]) for row in steps]
    else:
        markings, curb_offsets = find_markings(bright, z, stations, t_centres, **kw)
    if fixed_edges is not None:
        edges = np.tile(np.asarray(fixed_edges, dtype=float), (len(stations), 1))
        return LaneLayout(stations, edges, markings, curb_offsets, source="fixed")
    edges = lanes_from_markings(markings, stations)
    if edges.shape[1] >= 2:
        return LaneLayout(stations, edges, markings, curb_offsets, source="markings")
    if "count" in stats:
        objects = tall_cells(z, stations, t_centres) if len(stations) > 1 else None
        edges = paved_lanes(stats["count"], z, stations, t_centres, curb_offsets,
                            objects=objects)
    return LaneLayout(stations, edges, markings, curb_offsets, source="assumed")
