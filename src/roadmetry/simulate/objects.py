# SPDX-License-Identifier: BSD-3-Clause
"""What stands on and beside the road: vehicles, pedestrians, poles, walls, vegetation,
debris; exact ray intersection and surface sampling for the sensors.

An :class:`Obstacle` is placed in the road frame (station, offset, heading relative to
the road) and stands on the surface under its centre. Shapes: ``box`` (length along its
heading, width, height; a vehicle, wall, building or piece of debris), ``cylinder``
(diameter = width; a pole or a pedestrian) and ``ellipsoid`` (a bush or a tree's
crown, resting on the ground or lifted by ``lift_m``). ``pass_id`` 0 stands there on
every pass (parked cars, poles); k > 0 only on pass k (moving traffic, which differs
between passes).

:func:`place` turns obstacles into a world array; :func:`cast` intersects rays with it
exactly (slab test, quadratic for cylinders and ellipsoids) in one parallel numba loop;
:func:`sample_surfaces` covers the visible surfaces with points (for the mobile-mapping
cloud); :func:`random_clutter` draws a street's worth of them by seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from roadmetry.errors import ConfigError

#: Obstacle kinds (the material codes that follow the surface's, 0-5).
KINDS = {"vehicle": 10, "pedestrian": 11, "pole": 12, "wall": 13, "vegetation": 14,
         "debris": 15}
SHAPES = {"box": 0, "cylinder": 1, "ellipsoid": 2}
#: Columns of the world array.
_COLUMNS = ("shape", "kind", "x", "y", "z0", "half_l", "half_w", "height", "heading",
            "lift", "pass_id", "radius")


@dataclass(frozen=True)
class Obstacle:
    kind: str
    s_m: float
    t_m: float
    length_m: float
    width_m: float
    height_m: float
    shape: str = "box"
    heading_deg: float = 0.0  # relative to the road's direction
    lift_m: float = 0.0  # ellipsoids: height of the lowest point above the ground
    pass_id: int = 0

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ConfigError(f"obstacle kind {self.kind!r}: use one of {', '.join(KINDS)}")
        if self.shape not in SHAPES:
            raise ConfigError(f"obstacle shape {self.shape!r}: use box, cylinder or ellipsoid")
        if min(self.length_m, self.width_m, self.height_m) <= 0:
            raise ConfigError(f"obstacle {self.kind} at {self.s_m:g} m: sizes must be > 0")


def place(obstacles, surface, alignment) -> np.ndarray:
    """World array (one row per obstacle, columns ``_COLUMNS``) of the obstacles."""
    out = np.zeros((len(obstacles), len(_COLUMNS)))
    for i, ob in enumerate(obstacles):
        x, y = alignment.to_world(np.array([ob.s_m]), np.array([ob.t_m]))
        _, _, heading = alignment.point(np.array([ob.s_m]))
        z0 = float(surface.height(np.array([ob.s_m]), np.array([ob.t_m]))[0])
        hl, hw = ob.length_m / 2, ob.width_m / 2
        out[i] = (SHAPES[ob.shape], KINDS[ob.kind], x[0], y[0], z0, hl, hw, ob.height_m,
                  heading[0] + np.deg2rad(ob.heading_deg), ob.lift_m, ob.pass_id,
                  np.sqrt(hl ** 2 + hw ** 2 + (ob.height_m + ob.lift_m) ** 2))
    return out


def cast(world, ox, oy, oz, dx, dy, dz, pass_id: int = 0, max_m=np.inf):
    """Distance along each ray (unit directions) to the first obstacle it meets within
    ``max_m`` (per ray or one value), and that obstacle's row (-1 and inf: none).
    Obstacles of other passes are ignored."""
    n = len(ox)
    if len(world) == 0:
        return np.full(n, np.inf), np.full(n, -1, dtype=np.int64)
    f = lambda a: np.ascontiguousarray(np.broadcast_to(a, (n,)), dtype=np.float64)  # noqa
    reach = np.where(np.isfinite(max_m), max_m, 1e12)
    return _cast(np.ascontiguousarray(world), f(ox), f(oy), f(oz), f(dx), f(dy), f(dz),
                 float(pass_id), f(reach))


@numba.njit(parallel=True, cache=True)
def _cast(world, ox, oy, oz, dx, dy, dz, pass_id, reach):
    n = ox.shape[0]
    best = np.full(n, np.inf)
    which = np.full(n, -1, dtype=np.int64)
    for i in numba.prange(n):
        for k in range(world.shape[0]):
            # quick reject: the obstacle lies beyond the ray's reach
            qx, qy = world[k, 2] - ox[i], world[k, 3] - oy[i]
            lim = reach[i] + world[k, 11]
            if qx * qx + qy * qy > lim * lim:
                continue
            pk = world[k, 10]
            if pk != 0.0 and pass_id != 0.0 and pk != pass_id:
                continue
            if pk != 0.0 and pass_id == 0.0:
                continue
            # bounding sphere around the middle of the obstacle
            cz = world[k, 4] + 0.5 * (world[k, 7] + world[k, 9])
            px, py, pz = world[k, 2] - ox[i], world[k, 3] - oy[i], cz - oz[i]
            along = px * dx[i] + py * dy[i] + pz * dz[i]
            rad = world[k, 11]
            if along < -rad:
                continue
            miss2 = px * px + py * py + pz * pz - along * along
            if miss2 > rad * rad:
                continue
            r = _hit(world[k], ox[i], oy[i], oz[i], dx[i], dy[i], dz[i])
            if r < best[i] and r <= reach[i]:
                best[i] = r
                which[i] = k
    return best, which


@numba.njit(cache=True)
def _hit(ob, ox, oy, oz, dx, dy, dz):
    c, s = np.cos(ob[8]), np.sin(ob[8])
    # into the obstacle's frame: x along its heading, z up from its base
    qx, qy, qz = ox - ob[2], oy - ob[3], oz - ob[4]
    px = c * qx + s * qy
    py = -s * qx + c * qy
    ux = c * dx + s * dy
    uy = -s * dx + c * dy
    shape = ob[0]
    hl, hw, h, lift = ob[5], ob[6], ob[7], ob[9]
    if shape == 0.0:  # box: slabs
        t0, t1 = -np.inf, np.inf
        for p, u, lo, hi in ((px, ux, -hl, hl), (py, uy, -hw, hw), (qz, dz, 0.0, h)):
            if abs(u) < 1e-12:
                if p < lo or p > hi:
                    return np.inf
            else:
                a, b = (lo - p) / u, (hi - p) / u
                if a > b:
                    a, b = b, a
                t0, t1 = max(t0, a), min(t1, b)
        if t0 > t1 or t1 < 0:
            return np.inf
        return t0 if t0 > 0 else np.inf
    if shape == 1.0:  # vertical cylinder of radius hw from 0 to h
        best = np.inf
        a = ux * ux + uy * uy
        if a > 1e-12:
            b = px * ux + py * uy
            cc = px * px + py * py - hw * hw
            disc = b * b - a * cc
            if disc >= 0:
                t = (-b - np.sqrt(disc)) / a
                z = qz + t * dz
                if t > 0 and 0.0 <= z <= h:
                    best = t
        if abs(dz) > 1e-12:  # the top
            t = (h - qz) / dz
            if 0 < t < best:
                x, y = px + t * ux, py + t * uy
                if x * x + y * y <= hw * hw:
                    best = t
        return best
    # ellipsoid: semi-axes hl, hw, h / 2, centred lift + h / 2 above the base
    ez = h / 2
    mz = qz - lift - ez
    ax, ay, az = px / hl, py / hw, mz / ez
    bx, by, bz = ux / hl, uy / hw, dz / ez
    a = bx * bx + by * by + bz * bz
    b = ax * bx + ay * by + az * bz
    cc = ax * ax + ay * ay + az * az - 1.0
    disc = b * b - a * cc
    if disc < 0:
        return np.inf
    t = (-b - np.sqrt(disc)) / a
    return t if t > 0 else np.inf


def top_height(world, x, y, pass_id: int = 0):
    """Height of the highest obstacle surface above (x, y) (NaN: none there)."""
    r, k = cast(world, x, y, np.full(len(x), 1e4), 0.0, 0.0, -1.0, pass_id)
    return np.where(k >= 0, 1e4 - r, np.nan), k


def sample_surfaces(world, spacing_m: float, rng, pass_id: int = 0):
    """Points on the sides and tops of the obstacles, about ``spacing_m`` apart:
    (x, y, z, row). Bottoms are not sampled; the ground under an obstacle is the
    sensor's to drop."""
    xs, ys, zs, rows = [], [], [], []
    for k, ob in enumerate(world):
        if ob[10] != 0 and ob[10] != pass_id:
            continue
        shape, hl, hw, h, lift = ob[0], ob[5], ob[6], ob[7], ob[9]
        if shape == 0:
            area = 2 * (2 * hl + 2 * hw) * h + 4 * hl * hw
        elif shape == 1:
            area = 2 * np.pi * hw * h + np.pi * hw * hw
        else:
            area = 4 * np.pi * ((hl * hw) ** 1.6 + (hl * h / 2) ** 1.6
                                + (hw * h / 2) ** 1.6) ** (1 / 1.6) / 3 ** (1 / 1.6)
        n = max(8, int(area / spacing_m ** 2))
        if shape == 0:
            # faces by area: 4 sides and the top
            w = np.array([2 * hl * h, 2 * hl * h, 2 * hw * h, 2 * hw * h, 4 * hl * hw])
            face = rng.choice(5, n, p=w / w.sum())
            u, v = rng.uniform(-1, 1, n), rng.uniform(0, 1, n)
            px = np.select([face == 0, face == 1, face == 2, face == 3], [u * hl, u * hl, -hl,
                                                                            hl], u * hl)
            py = np.select([face == 0, face == 1, face == 2, face == 3], [-hw, hw, u * hw,
                                                                            u * hw],
                           rng.uniform(-1, 1, n) * hw)
            pz = np.where(face == 4, h, v * h)
        elif shape == 1:
            top = rng.random(n) < (np.pi * hw * hw) / area
            a = rng.uniform(0, 2 * np.pi, n)
            rr = np.where(top, hw * np.sqrt(rng.random(n)), hw)
            px, py = rr * np.cos(a), rr * np.sin(a)
            pz = np.where(top, h, rng.uniform(0, h, n))
        else:
            d = rng.normal(size=(n, 3))
            d /= np.linalg.norm(d, axis=1)[:, None]
            px, py, pz = d[:, 0] * hl, d[:, 1] * hw, lift + h / 2 + d[:, 2] * h / 2
        c, s = np.cos(ob[8]), np.sin(ob[8])
        xs.append(ob[2] + c * px - s * py)
        ys.append(ob[3] + s * px + c * py)
        zs.append(ob[4] + pz)
        rows.append(np.full(n, k))
    if not xs:
        empty = np.zeros(0)
        return empty, empty, empty, np.zeros(0, dtype=np.int64)
    return (np.concatenate(xs), np.concatenate(ys), np.concatenate(zs),
            np.concatenate(rows).astype(np.int64))


def footprint_mask(world, x, y, *, margin_m: float = 0.0, kinds=None, pass_id: int = 0):
    """True where (x, y) lies under an obstacle (grown by ``margin_m``)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    under = np.zeros(x.shape, dtype=bool)
    for ob in world:
        if (ob[10] != 0 and ob[10] != pass_id) or (kinds is not None and ob[1] not in kinds):
            continue
        c, s = np.cos(ob[8]), np.sin(ob[8])
        px = c * (x - ob[2]) + s * (y - ob[3])
        py = -s * (x - ob[2]) + c * (y - ob[3])
        if ob[0] == 0:
            under |= (np.abs(px) <= ob[5] + margin_m) & (np.abs(py) <= ob[6] + margin_m)
        elif ob[0] == 1:
            under |= np.hypot(px, py) <= ob[6] + margin_m
        else:
            under |= (px / (ob[5] + margin_m)) ** 2 + (py / (ob[6] + margin_m)) ** 2 <= 1
    return under


def random_clutter(surface, length_m: float, rng, *, passes: int = 1, parked_per_100m=4.0,
                   moving_per_pass=3, pedestrians_per_100m=3.0, pole_spacing_m=35.0,
                   walls: bool | str = True, vegetation_per_100m=6.0, debris=2) -> list[Obstacle]:
    """A street's clutter, drawn from ``rng``: parked cars (on a shoulder 2 m or wider,
    its outer side up to 0.25 m from the edge; else on the verge beyond the roadside), moving
    vehicles in the lanes (different on each pass), pedestrians on the sidewalks,
    poles and vegetation on the verges, walls (building fronts in 6 m pieces) 3 m
    beyond the roadside (``walls="buildings"``: buildings 8-20 m long and 6 m deep, each
    set back 0-1.2 m, with passages between some, as a street's fronts step and break),
    and debris on the carriageway."""
    lo, hi = surface.carriageway_m
    lanes = surface.lanes
    out: list[Obstacle] = []

    def car(s, t, pass_id=0, parked=False):
        kind = rng.choice(["car", "van", "truck"], p=[0.75, 0.25, 0.0] if parked
                          else [0.7, 0.2, 0.1])
        size = {"car": (4.4, 1.8, 1.5), "van": (5.5, 2.0, 2.3), "truck": (9.0, 2.5, 3.4)}[kind]
        jitter = rng.uniform(0.92, 1.08, 3)
        return Obstacle("vehicle", s, t, size[0] * jitter[0], size[1] * jitter[1],
                        size[2] * jitter[2], heading_deg=rng.normal(0, 1.5), pass_id=pass_id)

    beyond = 0.15 + surface.sidewalk_m if surface.curb_mm > 0 else 0.0
    for _ in range(rng.poisson(parked_per_100m * length_m / 100)):
        side = rng.choice([-1, 1])
        edge = lo if side < 0 else hi
        vehicle = car(rng.uniform(5, length_m - 5), 0.0, parked=True)
        half = vehicle.width_m / 2
        where = edge - side * min(half + 0.25, surface.shoulder_m - half - 0.05) \
            if surface.shoulder_m >= 2.0 else edge + side * (beyond + half + 0.5)
        out.append(Obstacle("vehicle", vehicle.s_m, float(where), vehicle.length_m,
                            vehicle.width_m, vehicle.height_m, heading_deg=vehicle.heading_deg))
    for p in range(1, passes + 1):
        for _ in range(moving_per_pass):
            a, b = lanes[rng.integers(len(lanes))]
            out.append(car(rng.uniform(5, length_m - 5), 0.5 * (a + b) + rng.normal(0, 0.2),
                           pass_id=p))
    for _ in range(rng.poisson(pedestrians_per_100m * length_m / 100)):
        side = rng.choice([-1, 1])
        edge = lo if side < 0 else hi
        t = edge + side * (0.3 + rng.uniform(0, max(beyond, 1.0)))
        out.append(Obstacle("pedestrian", rng.uniform(0, length_m), t, 0.5, 0.5,
                            rng.uniform(1.55, 1.9), shape="cylinder",
                            pass_id=int(rng.integers(0, passes + 1))))
    for side in (-1, 1):
        edge = lo if side < 0 else hi
        for s in np.arange(rng.uniform(0, pole_spacing_m), length_m, pole_spacing_m):
            out.append(Obstacle("pole", float(s), edge + side * (beyond + 0.6), 0.16, 0.16,
                                rng.uniform(5, 9), shape="cylinder"))
        if walls == "buildings":
            s = 0.0
            while s < length_m:
                size = rng.uniform(8.0, 20.0)
                setback = rng.uniform(0.0, 1.2)
                out.append(Obstacle("wall", s + size / 2, edge + side * (beyond + 3.0 + setback
                                                                          + 3.0), size, 6.0,
                                    rng.uniform(4, 12)))
                s += size + (rng.uniform(1.5, 4.0) if rng.random() < 0.3 else 0.0)
        elif walls:
            for s in np.arange(0.0, length_m, 6.0):
                out.append(Obstacle("wall", float(s) + 3.0, edge + side * (beyond + 3.0), 6.0,
                                    0.4, rng.uniform(3, 12)))
    for _ in range(rng.poisson(vegetation_per_100m * length_m / 100)):
        side = rng.choice([-1, 1])
        edge = lo if side < 0 else hi
        size = rng.uniform(0.8, 2.5)
        out.append(Obstacle("vegetation", rng.uniform(0, length_m),
                            edge + side * (beyond + rng.uniform(1.2, 2.5)), size, size,
                            size * rng.uniform(0.8, 1.4), shape="ellipsoid"))
    for _ in range(debris):
        a, b = lanes[rng.integers(len(lanes))]
        out.append(Obstacle("debris", rng.uniform(5, length_m - 5), rng.uniform(a + 0.3, b - 0.3),
                            rng.uniform(0.2, 0.5), rng.uniform(0.15, 0.4),
                            rng.uniform(0.05, 0.2), heading_deg=rng.uniform(0, 180)))
    return out
