# SPDX-License-Identifier: BSD-3-Clause
"""The road surface in the road frame: height z(s, t) in metres, noise free.

z = vertical alignment (grades joined by parabolic crest and sag curves)
  + cross section (crown or one-way slope, blended into superelevation in curves; a
    crown straight on each side or, with ``crown_shape = "parabolic"``, a parabola
    through the crown whose chord to the farther carriageway edge falls at
    ``cross_slope_pct``, twice that steep at that edge, as older and urban streets are
    built and as traffic and re-surfacing leave lanes curved across)
  + ruts (cosine-bell grooves per wheel path, depth varying along s, optional heave)
  + depressions (settlements with irregular outlines, flat-bottomed potholes)
  + roughness (ISO 8608 displacement PSD Gd(n0) (n/n0)^-2, n0 = 0.1 cycle/m), either
    road-wide (``roughness_gd0``: long waves common to the whole width, short ones
    differing across it: a fraction exp(-coherence_m n) of each frequency's power is
    shared by the whole road, the rest comes from independent tracks every
    ``coherence_m`` across it) or per wheel path (``wheel_path_gd0``, one Gd(n0) a wheel
    path, at ``wheel_path_fractions`` of each lane: each wheel path's profile has its own
    class, a share ``wheel_path_shared`` of its power common with the other wheel path of
    its lane, the rest its own; between neighbouring wheel paths, of a lane or of two
    lanes, the surface blends linearly, beyond the outer ones it keeps theirs), as
    traffic wears the wheel paths apart. Profiles are sampled every 5 cm and taken
    linearly between samples
  + patches (rectangles standing proud of or sunk into the pavement, with step edges)
  + cracks (narrow grooves along polylines)
  + markings (0.15 m wide at the lane edges, solid outside, dashed 3 m in 9 m between
    lanes; raised by ``marking_mm``, 0 for flush paint).

Beyond the carriageway (the outer lane edges plus ``shoulder_m`` of paved shoulder) the
cross section gives way to the roadside: with ``curb_mm`` > 0 a curb (a step of that
height, a 0.15 m wide stone) then a sidewalk ``sidewalk_m`` wide sloping 2 % to the road,
then a verge; without a curb the verge starts at the shoulder's edge, falling 4 % away
from the road. Without curb, sidewalk and verge (``roadside=False``) the cross section
simply continues. :meth:`RoadSurface.material` tells what covers each spot (asphalt,
marking, patch, curb, sidewalk, verge), for the sensors' intensity, colour and class.

Every random part is drawn from ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from roadmetry.errors import ConfigError

#: ISO 8608 classes by their geometric-mean Gd(n0), m^3.
ISO8608_GD0 = {"A": 16e-6, "B": 64e-6, "C": 256e-6, "D": 1024e-6, "E": 4096e-6}
#: Marking width (m) and the dash pattern of inner markings (m painted, m period).
MARKING_M = 0.15
DASH_M = (3.0, 9.0)
#: Width of a curb stone's top (m); a sidewalk's cross slope toward the road; a verge's
#: slope away from it.
CURB_TOP_M = 0.15
SIDEWALK_SLOPE = 0.02
VERGE_SLOPE = 0.04
#: Material codes of :meth:`RoadSurface.material`.
ASPHALT, MARKING, PATCH, CURB, SIDEWALK, VERGE = range(6)
MATERIALS = ("asphalt", "marking", "patch", "curb", "sidewalk", "verge")


def iso8608_gd0(value) -> float:
    """Gd(n0) in m^3 of an ISO 8608 class letter (A to E), or a number taken as Gd(n0)
    (YAML reads 64e-6 as text: it is taken as the number it spells)."""
    if isinstance(value, str) and value in ISO8608_GD0:
        return ISO8608_GD0[value]
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"ISO 8608 class {value!r}: use A to E, or Gd(n0) in m^3") from None


def wheel_path_classes(classes: str) -> tuple[float, ...]:
    """Gd(n0) per wheel path from ISO 8608 class letters, lane by lane from the right, each
    lane's right wheel path first: ``"BCBB"``."""
    return tuple(iso8608_gd0(c) for c in classes)


def marking_mask(s, t, lane_edges_m) -> np.ndarray:
    """True on the painted markings: solid at the outer edges, dashed between lanes."""
    s = np.asarray(s)
    t = np.asarray(t)
    on = np.zeros(np.broadcast(s, t).shape, dtype=bool)
    for i, edge in enumerate(lane_edges_m):
        near = np.abs(t - edge) <= MARKING_M / 2
        if 0 < i < len(lane_edges_m) - 1:
            near &= np.mod(s, DASH_M[1]) < DASH_M[0]
        on |= near
    return on


@dataclass(frozen=True)
class Patch:
    """A patch from ``s0_m`` to ``s1_m`` and ``t0_m`` to ``t1_m``, its surface
    ``step_mm`` above (positive) or below the pavement around it, with step edges."""

    s0_m: float
    s1_m: float
    t0_m: float
    t1_m: float
    step_mm: float = 6.0

    def height(self, s, t):
        return np.where(self.contains(s, t), self.step_mm / 1000.0, 0.0)

    def contains(self, s, t):
        return (s >= self.s0_m) & (s <= self.s1_m) & (t >= self.t0_m) & (t <= self.t1_m)


@dataclass(frozen=True)
class Crack:
    """A groove ``width_mm`` wide and ``depth_mm`` deep along the polyline ``points``
    ((s, t) pairs, m), V-shaped across."""

    points: tuple[tuple[float, float], ...]
    width_mm: float = 6.0
    depth_mm: float = 8.0

    def distance(self, s, t):
        """Distance (m) from (s, t) to the crack's polyline."""
        p = np.asarray(self.points, dtype=float)
        s = np.asarray(s, dtype=float)
        t = np.asarray(t, dtype=float)
        best = np.full(np.broadcast(s, t).shape, np.inf)
        for (s0, t0), (s1, t1) in zip(p[:-1], p[1:]):
            ds, dt = s1 - s0, t1 - t0
            u = np.clip(((s - s0) * ds + (t - t0) * dt) / (ds * ds + dt * dt), 0.0, 1.0)
            best = np.minimum(best, np.hypot(s - s0 - u * ds, t - t0 - u * dt))
        return best

    def height(self, s, t):
        half = self.width_mm / 2000.0
        d = self.distance(s, t)
        return np.where(d < half, -self.depth_mm / 1000.0 * (1 - d / half), 0.0)

    @property
    def length_m(self) -> float:
        p = np.asarray(self.points, dtype=float)
        return float(np.hypot(*np.diff(p, axis=0).T).sum())


@dataclass(frozen=True)
class VerticalCurve:
    """A point of vertical intersection: station, elevation and curve length (0: none)."""

    station_m: float
    elevation_m: float
    length_m: float = 0.0


@dataclass(frozen=True)
class Rut:
    """A groove centred at ``offset_m`` whose depth goes through ``depth_mm`` at
    ``stations_m`` (linearly), ``width_m`` wide, with ``heave_mm`` beside it."""

    offset_m: float
    stations_m: tuple[float, ...]
    depth_mm: tuple[float, ...]
    width_m: float = 0.8
    heave_mm: float = 0.0


@dataclass(frozen=True)
class Depression:
    """A settlement (smooth bowl) or a pothole (flat bottom, steep walls)."""

    station_m: float
    offset_m: float
    radius_m: float
    depth_mm: float
    kind: str = "settlement"
    irregularity: float = 0.25  # relative amplitude of the outline's wobble
    seed: int = 0

    @functools.cached_property
    def _wobble(self):
        # drawn once: the outline is evaluated for every height the sensors ask for
        rng = np.random.default_rng(self.seed)
        return rng.uniform(-1, 1, 4) * self.irregularity / 2, rng.uniform(0, 2 * np.pi, 4)

    def outline(self, angle):
        """Radius of the outline (m) at polar angle ``angle``."""
        a, p = self._wobble
        k = np.arange(2, 6)
        wobble = (a[None, :] * np.cos(k[None, :] * np.asarray(angle)[..., None] + p)).sum(-1)
        return self.radius_m * (1.0 + wobble)

    def height(self, s, t):
        ds, dt = s - self.station_m, t - self.offset_m
        r = np.hypot(ds, dt)
        rho = r / self.outline(np.arctan2(dt, ds))  # 0 at the centre, 1 on the outline
        d = self.depth_mm / 1000.0
        if self.kind == "pothole":
            return np.where(rho <= 1.0, -d, 0.0)
        return np.where(rho < 1.0, -d * 0.5 * (1 + np.cos(np.pi * rho)), 0.0)


@dataclass
class RoadSurface:
    """Height of the road surface, the sum of the parts in the module docstring.

    ``curvature`` is a function of station (the alignment's) for superelevation.
    """

    lane_edges_m: tuple[float, ...] = (-3.5, 0.0, 3.5)
    vertical: tuple[VerticalCurve, ...] = (VerticalCurve(0.0, 10.0),)
    grade_pct: float = 0.0  # when only one vertical point is given
    crown_offset_m: float | None = 0.0  # None: one-way slope
    crown_shape: str = "straight"  # or "parabolic"
    cross_slope_pct: float = 2.0
    superelevation_pct: float = 6.0
    design_radius_m: float = 250.0  # full superelevation at or below this radius
    curvature: object = None
    ruts: tuple[Rut, ...] = ()
    depressions: tuple[Depression, ...] = ()
    roughness_gd0: float = 0.0  # m^3 at n0 = 0.1 cycle/m; 0 for none
    coherence_m: float = 2.0
    wheel_path_gd0: tuple[float, ...] = ()  # per lane right to left, its (right, left)
    wheel_path_shared: float = 0.6
    wheel_path_fractions: tuple[float, float] = (0.25, 0.75)
    length_m: float = 100.0
    seed: int = 0
    patches: tuple[Patch, ...] = ()
    cracks: tuple[Crack, ...] = ()
    marking_mm: float = 0.0  # raised markings (thermoplastic: 2-3 mm); 0: flush paint
    markings: bool = True  # False: an unmarked street (no paint at all)
    roadside: bool = False  # curb, sidewalk and verge beyond the carriageway
    shoulder_m: float = 0.3
    curb_mm: float = 0.0
    sidewalk_m: float = 0.0
    _tracks: tuple = field(default=None, init=False, repr=False)
    _wheel_tracks: tuple = field(default=None, init=False, repr=False)

    def __post_init__(self):
        if sorted(self.lane_edges_m) != list(self.lane_edges_m) or len(self.lane_edges_m) < 2:
            raise ConfigError("lane_edges_m must rise from the right edge to the left edge")
        if self.crown_shape not in ("straight", "parabolic"):
            raise ConfigError(f"crown_shape {self.crown_shape!r}: use straight or parabolic")
        if self.roughness_gd0 > 0:
            rng = np.random.default_rng(self.seed)
            # independent tracks every coherence_m across the road and 5 m beyond its edges
            lo, hi = self.lane_edges_m[0] - 5.0, self.lane_edges_m[-1] + 5.0
            count = int(np.ceil((hi - lo) / self.coherence_m)) + 1
            shared = lambda n: np.exp(-self.coherence_m * n)  # noqa: E731
            x, common = _iso_track(self.roughness_gd0, self.length_m + 20.0, rng, shared)
            tracks = [_iso_track(self.roughness_gd0, self.length_m + 20.0, rng,
                                 lambda n: 1 - shared(n))[1] for _ in range(count)]
            self._tracks = (lo, np.array(tracks), x, common)
        if self.wheel_path_gd0:
            self._wheel_tracks = self._wheel_path_tracks()

    def _wheel_path_tracks(self):
        lanes = self.lanes
        if len(self.wheel_path_gd0) != 2 * len(lanes):
            raise ConfigError(f"wheel_path_gd0 gives {len(self.wheel_path_gd0)} values for "
                              f"{len(lanes)} lanes; give two a lane (right, left wheel path)")
        if not 0.0 <= self.wheel_path_shared <= 1.0:
            raise ConfigError("wheel_path_shared is a share of power, 0 to 1")
        rng = np.random.default_rng([self.seed, 8608])
        size = self.length_m + 20.0
        rho = self.wheel_path_shared
        offsets, profiles = [], []
        for k, (t0, t1) in enumerate(lanes):
            x, shared = _iso_track(1.0, size, rng)
            for f, gd0 in zip(self.wheel_path_fractions, self.wheel_path_gd0[2 * k:2 * k + 2]):
                own = _iso_track(1.0, size, rng)[1]
                offsets.append(t0 + f * (t1 - t0))
                profiles.append(np.sqrt(gd0) * (np.sqrt(rho) * shared + np.sqrt(1 - rho) * own))
        order = np.argsort(offsets)
        return np.asarray(offsets)[order], np.asarray(profiles)[order], x

    # -- parts -------------------------------------------------------------------------
    def vertical_m(self, s):
        """Elevation of the profile grade line at stations ``s``."""
        s = np.asarray(s, dtype=float)
        pvi = sorted(self.vertical, key=lambda v: v.station_m)
        if len(pvi) == 1:
            return pvi[0].elevation_m + self.grade_pct / 100.0 * (s - pvi[0].station_m)
        st = np.array([v.station_m for v in pvi])
        el = np.array([v.elevation_m for v in pvi])
        grades = np.diff(el) / np.diff(st)
        z = np.interp(s, st, el, left=np.nan, right=np.nan)
        z = np.where(s < st[0], el[0] + grades[0] * (s - st[0]), z)
        z = np.where(s > st[-1], el[-1] + grades[-1] * (s - st[-1]), z)
        for i in range(1, len(pvi) - 1):
            length = pvi[i].length_m
            if length <= 0:
                continue
            x = s - (st[i] - length / 2)  # from the beginning of the curve
            inside = (x >= 0) & (x <= length)
            z = z + np.where(inside, (grades[i] - grades[i - 1]) / (2 * length)
                             * np.minimum(x, length - x) ** 2, 0.0)
        return z

    def cross_section_m(self, s, t):
        """Height of the cross section relative to the grade line."""
        t = np.asarray(t, dtype=float)
        slope = self.cross_slope_pct / 100.0
        if self.crown_offset_m is None:
            base = slope * t
        elif self.crown_shape == "parabolic":
            reach = max(abs(self.lane_edges_m[0] - self.crown_offset_m),
                        abs(self.lane_edges_m[-1] - self.crown_offset_m))
            base = -slope * (t - self.crown_offset_m) ** 2 / reach
        else:
            base = -slope * np.abs(t - self.crown_offset_m)
        if self.curvature is None or self.superelevation_pct == 0:
            return base
        k = np.asarray(self.curvature(s), dtype=float)
        w = np.clip(np.abs(k) * self.design_radius_m, 0.0, 1.0)
        banked = -np.sign(k) * self.superelevation_pct / 100.0 * t  # the inside is lower
        return (1 - w) * base + w * banked

    def ruts_m(self, s, t):
        s = np.asarray(s, dtype=float)
        t = np.asarray(t, dtype=float)
        z = np.zeros(np.broadcast(s, t).shape)
        for rut in self.ruts:
            d = np.interp(s, rut.stations_m, rut.depth_mm) / 1000.0
            half = rut.width_m / 2
            u = np.abs(t - rut.offset_m) / half
            z -= np.where(u < 1, d * 0.5 * (1 + np.cos(np.pi * u)), 0.0)
            if rut.heave_mm:
                v = (np.abs(t - rut.offset_m) - half * 1.25) / (half * 0.25)
                z += np.where(np.abs(v) < 1, rut.heave_mm / 1000.0 * 0.5
                              * (1 + np.cos(np.pi * v)), 0.0)
        return z

    def depressions_m(self, s, t):
        return local_sum(self.depressions, s, t,
                          lambda d: (d.station_m - 1.5 * d.radius_m,
                                     d.station_m + 1.5 * d.radius_m))

    def patches_m(self, s, t):
        return local_sum(self.patches, s, t, lambda p: (p.s0_m, p.s1_m))

    def cracks_m(self, s, t):
        def reach(c):
            ps = [q[0] for q in c.points]
            return min(ps) - c.width_mm / 1000.0, max(ps) + c.width_mm / 1000.0
        return local_sum(self.cracks, s, t, reach)

    def roughness_m(self, s, t):
        shape = np.broadcast(np.asarray(s), np.asarray(t)).shape
        z = np.zeros(shape)
        s = np.broadcast_to(np.asarray(s, dtype=float), shape) + 10.0
        t = np.broadcast_to(np.asarray(t, dtype=float), shape)
        if self._tracks is not None:
            lo, tracks, x, common = self._tracks
            u = (t - lo) / self.coherence_m
            j = np.clip(np.floor(u).astype(int), 0, len(tracks) - 2)
            f = np.clip(u - j, 0.0, 1.0)
            # between two independent tracks, weights whose squares sum to 1: every offset
            # has the same PSD; the correlation falls from 1 to 0 over coherence_m
            norm = np.sqrt((1 - f) ** 2 + f ** 2)
            z = z + _along(common, None, x, s) + ((1 - f) * _along(tracks, j, x, s)
                                                  + f * _along(tracks, j + 1, x, s)) / norm
        if self._wheel_tracks is not None:
            offsets, profiles, x = self._wheel_tracks
            j = np.clip(np.searchsorted(offsets, t) - 1, 0, len(offsets) - 2)
            f = np.clip((t - offsets[j]) / (offsets[j + 1] - offsets[j]), 0.0, 1.0)
            z = z + (1 - f) * _along(profiles, j, x, s) + f * _along(profiles, j + 1, x, s)
        return z

    def height(self, s, t):
        """z(s, t) of the noise-free surface, metres."""
        s = np.asarray(s, dtype=float)
        t = np.asarray(t, dtype=float)
        z = (self.vertical_m(s) + self.cross_section_m(s, t) + self.ruts_m(s, t)
             + self.depressions_m(s, t) + self.roughness_m(s, t))
        if self.patches:
            z = z + self.patches_m(s, t)
        if self.cracks:
            z = z + self.cracks_m(s, t)
        if self.marking_mm and self.markings:
            z = z + np.where(marking_mask(s, t, self.lane_edges_m), self.marking_mm / 1000.0,
                             0.0)
        if self.roadside:
            z = z + self.roadside_m(s, t)
        return z

    @property
    def carriageway_m(self) -> tuple[float, float]:
        """Offsets of the carriageway's edges (outer lane edges and shoulders)."""
        return (self.lane_edges_m[0] - self.shoulder_m, self.lane_edges_m[-1] + self.shoulder_m)

    def roadside_m(self, s, t):
        """What the roadside adds to the continued cross section beyond the carriageway:
        the cross section is held at its edge value, then curb, sidewalk and verge."""
        s = np.asarray(s, dtype=float)
        t = np.asarray(t, dtype=float)
        shape = np.broadcast(s, t).shape
        out = np.zeros(shape)
        for edge, side in zip(self.carriageway_m, (-1.0, 1.0)):
            u = np.broadcast_to((t - edge) * side, shape)  # distance beyond the edge, m
            beyond = u > 0
            if not beyond.any():
                continue
            held = self.cross_section_m(s, np.full(shape, edge)) - self.cross_section_m(s, t)
            if self.curb_mm > 0:
                curb = self.curb_mm / 1000.0
                walk = CURB_TOP_M + self.sidewalk_m
                rise = np.where(u <= CURB_TOP_M, curb,
                                np.where(u <= walk, curb + SIDEWALK_SLOPE * (u - CURB_TOP_M),
                                         curb + SIDEWALK_SLOPE * self.sidewalk_m
                                         - VERGE_SLOPE * (u - walk)))
            else:
                rise = -VERGE_SLOPE * u
            out = np.where(beyond, held + rise, out)
        return out

    def material(self, s, t) -> np.ndarray:
        """Material code (ASPHALT, MARKING, PATCH, CURB, SIDEWALK, VERGE) at (s, t)."""
        s = np.asarray(s, dtype=float)
        t = np.asarray(t, dtype=float)
        shape = np.broadcast(s, t).shape
        m = np.full(shape, ASPHALT, dtype=np.uint8)
        for patch in self.patches:
            m[np.broadcast_to(patch.contains(s, t), shape)] = PATCH
        if self.markings:
            m[np.broadcast_to(marking_mask(s, t, self.lane_edges_m), shape)] = MARKING
        if self.roadside:
            for edge, side in zip(self.carriageway_m, (-1.0, 1.0)):
                u = np.broadcast_to((t - edge) * side, shape)
                if self.curb_mm > 0:
                    m[(u > 0) & (u <= CURB_TOP_M)] = CURB
                    m[(u > CURB_TOP_M) & (u <= CURB_TOP_M + self.sidewalk_m)] = SIDEWALK
                    m[u > CURB_TOP_M + self.sidewalk_m] = VERGE
                else:
                    m[u > 0] = VERGE
        return m

    @property
    def lanes(self) -> list[tuple[float, float]]:
        e = self.lane_edges_m
        return [(e[i], e[i + 1]) for i in range(len(e) - 1)]


def local_sum(features, s, t, station_range):
    """Sum of ``feature.height`` over features, each evaluated only at the points whose
    station lies in ``station_range(feature)`` (found in the points sorted by station)."""
    s = np.asarray(s, dtype=float)
    t = np.asarray(t, dtype=float)
    shape = np.broadcast(s, t).shape
    z = np.zeros(shape)
    if not features:
        return z
    if z.size < 4096:
        for f in features:
            z += f.height(s, t)
        return z
    sf = np.broadcast_to(s, shape).ravel()
    tf = np.broadcast_to(t, shape).ravel()
    order = np.argsort(sf, kind="stable")
    ss = sf[order]
    flat = z.ravel()
    for f in features:
        a, b = station_range(f)
        lo, hi = np.searchsorted(ss, [a, b], side="left")
        idx = order[lo:hi]
        if len(idx):
            flat[idx] += f.height(sf[idx], tf[idx])
    return flat.reshape(shape)


def _along(tracks, row, x, s):
    """Profile ``tracks[row]`` (``row`` None: ``tracks`` is one profile) at stations ``s``,
    linear between its samples at ``x``."""
    u = np.clip(np.nan_to_num(s / (x[1] - x[0])), 0.0, len(x) - 1.000001)
    i = np.floor(u).astype(int)
    f = u - i
    if row is None:
        return (1 - f) * tracks[i] + f * tracks[i + 1]
    return (1 - f) * tracks[row, i] + f * tracks[row, i + 1]


def _iso_track(gd0: float, length_m: float, rng, weight=None, *, dx_m: float = 0.05,
               n0: float = 0.1):
    """A profile with displacement PSD Gd0 (n/n0)^-2 x weight(n) over 0.01-10 cycles/m."""
    size = int(np.ceil(length_m / dx_m)) + 1
    size += size % 2
    n = np.fft.rfftfreq(size, dx_m)
    amp = np.zeros_like(n)
    band = (n >= 0.01) & (n <= 10.0)
    w = np.ones(band.sum()) if weight is None else weight(n[band])
    amp[band] = np.sqrt(2 * gd0 * (n[band] / n0) ** -2 * n[1] * w)
    coeff = amp * np.exp(1j * rng.uniform(0, 2 * np.pi, len(n))) * size / 2
    return np.arange(size) * dx_m, np.fft.irfft(coeff, n=size)
