# SPDX-License-Identifier: BSD-3-Clause
"""The straightened road frame: station s along the path, offset t across it (left +).

Method: the car-roof study's straightening (eqs. 1-6), quad by quad. Between consecutive
path nodes c_i, c_i+1 the quad l_i r_i l_i+1 r_i+1, with l, r at +-W across the path, is
mapped onto the strip [s_i, s_i+1] x [-W, W]; s_i is the cumulative segment length (the
study's eq. 6 prints '+' where differences are meant). The study splits each quad into
two triangles mapped affinely; here each quad is mapped along its own straight
cross-section lines instead (below), which the triangles only approximate.

Two departures, both for accuracy:

* Nodes. Poses 1.5 m apart on a 50 m radius put the chord 5.6 mm inside the arc,
  more than the frame's 5 mm budget. A trajectory is therefore interpolated by a
  cubic spline through its kept poses and re-sampled every ``node_spacing_m``
  (0.25 m: 0.16 mm chord error on a 50 m radius). A digitised centreline is
  followed vertex to vertex (``interpolation="linear"``), densified likewise.
* Normals. l_i and r_i lie along the path's normal *at the node* (the spline's,
  or the bisector at a polyline vertex) instead of the normal of the chord
  c_i -> c_i+1, so neighbouring quads share their edge: no wedge of the outside of
  a curve is left uncovered and no point is mapped twice there.

Station within a quad: a point lies on the line from c(u) = c_i + u (c_i+1 - c_i) along
n(u) = n_i + u (n_i+1 - n_i) (a quadratic in u), s = s_i + u (s_i+1 - s_i), and t is its
distance from c(u) along n(u). On an arc these lines pass through the centre, so s is the
arc station up to the chord's sub-millimetre difference; the study's two affine triangles
would put a point at the middle of a 0.25 m quad on a 50 m radius 21 mm off in s (W =
10 m), a saw-tooth along the road. :meth:`RoadFrame.to_world` is the exact inverse.

Assignment rule: on the inside of a curve tighter than W the quads fold over one
another; a point on the lines of several quads takes the one giving the smallest |t|
(the nearest stretch of road), ties to the lowest station. A point on no quad's lines
within W (beyond the path's ends or further than W) is outside the frame; points are
kept up to W + 5 mm (the frame's accuracy budget) so that the mapping's own
sub-millimetre error never drops a point that lies within W.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy.interpolate import CubicSpline

from roadmetry.errors import ConfigError, PathError

_EPS = 1e-9
#: How far the quads reach beyond W (covers the outer chords' sagitta, 1.6 mm at 0.25 m
#: node spacing on a 5 m radius).
_MARGIN_M = 0.01
#: Points are kept up to W + this, the frame's accuracy budget, so that its own mapping
#: error (under 1 mm on a 50 m radius) never drops a point lying within W.
_KEEP_TOL_M = 0.005


@dataclass(frozen=True)
class RoadFrame:
    """Nodes, normals and the lookup structure of a straightened road.

    Build with :meth:`from_path`; map with :meth:`to_road` and :meth:`to_world`.
    """

    nodes: np.ndarray  # (n, 2) metres
    normals: np.ndarray  # (n, 2) unit, pointing left
    station_m: np.ndarray  # (n,)
    half_width_m: float
    quad: np.ndarray  # (n-1, 13) per quad: see _quad_table
    lookup: tuple  # (origin, cell_m, shape, table, items); see _build_lookup

    @classmethod
    def from_path(cls, xy, *, half_width_m: float = 10.0, node_spacing_m: float = 0.25,
                  interpolation: str = "spline", lookup_cell_m: float = 0.5) -> "RoadFrame":
        """A frame along the polyline ``xy`` (metres, at least 2 distinct vertices).

        Examples
        --------
        >>> f = RoadFrame.from_path(np.array([[0.0, 0.0], [100.0, 0.0]]), interpolation="linear")
        >>> s, t, ok = f.to_road(np.array([30.0]), np.array([2.5]))
        >>> float(s[0]), float(t[0]), bool(ok[0])
        (30.0, 2.5, True)
        """
        if half_width_m <= 0 or node_spacing_m <= 0 or lookup_cell_m <= 0:
            raise ConfigError("frame.half_width_m, frame.node_spacing_m and frame.lookup_cell_m "
                              "must be positive")
        xy = np.asarray(xy, dtype=np.float64)
        if interpolation == "spline":
            nodes, tangents = _spline_nodes(xy, node_spacing_m)
        elif interpolation == "linear":
            nodes, tangents = _polyline_nodes(xy, node_spacing_m)
        else:
            raise ConfigError(f"frame.interpolation {interpolation!r}: use 'spline' or 'linear'")
        normals = np.column_stack([-tangents[:, 1], tangents[:, 0]])
        station = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(nodes, axis=0).T))])
        # The quads reach _MARGIN_M beyond W so that the chords of their outer edges do not
        # cut off points lying within W of a curved path; points beyond W are then dropped.
        return cls.from_nodes(nodes, normals, station, half_width_m=half_width_m,
                              lookup_cell_m=lookup_cell_m)

    @classmethod
    def from_nodes(cls, nodes, normals, station_m, *, half_width_m: float,
                   lookup_cell_m: float = 0.5) -> "RoadFrame":
        """The frame of given nodes, unit left normals and stations (metres): a finished
        run's frame again, from its ``path.csv``."""
        nodes = np.asarray(nodes, dtype=np.float64)
        normals = np.asarray(normals, dtype=np.float64)
        station = np.asarray(station_m, dtype=np.float64)
        w_quad = half_width_m + _MARGIN_M
        lookup = _build_lookup(nodes, normals, w_quad, lookup_cell_m)
        quad = _quad_table(nodes, normals, station)
        return cls(nodes, normals, station, float(half_width_m), quad, lookup)

    @property
    def length_m(self) -> float:
        return float(self.station_m[-1])

    def to_road(self, x, y):
        """World (x, y) in metres -> (s, t, inside). Outside points get NaN.

        Points in no order along the road (neighbours in the array metres of station
        apart) are mapped in the order of coarse map cells and put back: the search then
        starts from the previous point's quad and stays in cache. The result is the same
        either way.
        """
        x = np.ascontiguousarray(x, dtype=np.float64)
        y = np.ascontiguousarray(y, dtype=np.float64)
        order = None
        if len(x) >= _SORT_MIN_POINTS:
            probe, _ = self._map(x[:_PROBE_POINTS], y[:_PROBE_POINTS])
            step = np.abs(np.diff(probe))
            step = step[np.isfinite(step)]
            if step.size and step.mean() > _UNORDERED_STEP_M:
                origin, cell, shape, _, _ = self.lookup
                order = _cell_order(x, y, origin, shape, cell)
                x, y = x[order], y[order]
        s, t = self._map(x, y)
        if order is not None:
            s_out, t_out = np.empty_like(s), np.empty_like(t)
            s_out[order], t_out[order] = s, t
            s, t = s_out, t_out
        return s, t, np.isfinite(s)

    def _map(self, x, y):
        origin, cell, shape, table, items = self.lookup
        return _forward(x, y, origin[0], origin[1], cell, shape[0], shape[1], table, items,
                        self.quad, self.half_width_m + _MARGIN_M,
                        self.half_width_m + _KEEP_TOL_M,
                        max(1, min(len(x) // 4096, 64 * numba.get_num_threads())))

    def to_world(self, s, t):
        """Road (s, t) in metres -> world (x, y); NaN outside [0, length] x [-W, W]."""
        s = np.asarray(s, dtype=np.float64)
        t = np.asarray(t, dtype=np.float64)
        st = self.station_m
        i = np.clip(np.searchsorted(st, s, side="right") - 1, 0, len(st) - 2)
        u = ((s - st[i]) / (st[i + 1] - st[i]))[:, None]  # 0..1 along the quad
        c = self.nodes[i] + u * (self.nodes[i + 1] - self.nodes[i])
        n = self.normals[i] + u * (self.normals[i + 1] - self.normals[i])
        out = c + t[:, None] * n / np.hypot(n[:, 0], n[:, 1])[:, None]
        bad = (s < -_EPS) | (s > st[-1] + 1e-6) | (np.abs(t) > self.half_width_m + _KEEP_TOL_M) \
            | ~np.isfinite(s + t)
        out[bad] = np.nan
        return out[:, 0], out[:, 1]


#: Below this many points the order of the points is taken as it comes.
_SORT_MIN_POINTS = 50_000
#: Points probed for their order along the road.
_PROBE_POINTS = 5_000
#: Consecutive points further apart than this in station on average (m) count as unordered.
_UNORDERED_STEP_M = 2.0
#: Map cell of the reordering, m.
_ORDER_CELL_M = 8.0


def _cell_order(x, y, origin, shape, cell):
    """An order of the points cell by cell on the map (a counting sort; points off the
    lookup grid go last)."""
    factor = max(1, int(round(_ORDER_CELL_M / cell)))
    nx = shape[0] // factor + 1
    ny = shape[1] // factor + 1
    return _counting_cells(x, y, origin[0], origin[1], cell * factor, nx, ny)


@numba.njit(cache=True)
def _counting_cells(x, y, ox, oy, size, nx, ny):
    n = x.shape[0]
    buckets = nx * ny + 1
    key = np.empty(n, dtype=np.int64)
    count = np.zeros(buckets + 1, dtype=np.int64)
    for p in range(n):
        ix = np.floor((x[p] - ox) / size)
        iy = np.floor((y[p] - oy) / size)
        k = buckets - 1  # off the grid, or NaN
        if ix >= 0 and iy >= 0 and ix < nx and iy < ny:
            k = int(ix) * ny + int(iy)
        key[p] = k
        count[k + 1] += 1
    for b in range(buckets):
        count[b + 1] += count[b]
    order = np.empty(n, dtype=np.int64)
    for p in range(n):
        order[count[key[p]]] = p
        count[key[p]] += 1
    return order


# --------------------------------------------------------------------------- nodes


def _distinct(xy: np.ndarray) -> np.ndarray:
    step = np.hypot(*np.diff(xy, axis=0).T)
    keep = np.concatenate([[True], step > 1e-9])
    out = xy[keep]
    if len(out) < 2:
        raise PathError("the path has fewer than 2 distinct vertices; give a path along the road")
    return out


def _spline_nodes(xy: np.ndarray, spacing: float):
    xy = _distinct(xy)
    if len(xy) < 3:
        return _polyline_nodes(xy, spacing)
    u = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    spline = CubicSpline(u, xy)  # not-a-knot ends: no false straightening there
    # Arc length of the spline on a fine parameter grid, inverted to place nodes evenly.
    fine = np.linspace(0, u[-1], max(int(u[-1] / spacing) * 8, 16) + 1)
    pts = spline(fine)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    count = max(int(np.ceil(arc[-1] / spacing)), 1)
    target = np.linspace(0.0, arc[-1], count + 1)
    uu = np.interp(target, arc, fine)
    nodes = spline(uu)
    tangent = spline(uu, 1)
    tangent /= np.hypot(tangent[:, 0], tangent[:, 1])[:, None]
    return nodes, tangent


def _polyline_nodes(xy: np.ndarray, spacing: float):
    xy = _distinct(xy)
    seg = np.diff(xy, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    seg_dir = seg / seg_len[:, None]
    nodes, tangents = [xy[:1]], [seg_dir[:1]]
    for k in range(len(seg)):
        m = max(int(np.ceil(seg_len[k] / spacing)), 1)
        f = np.arange(1, m + 1)[:, None] / m
        nodes.append(xy[k] + f * seg[k])
        tan = np.repeat(seg_dir[k:k + 1], m, axis=0)
        if k + 1 < len(seg):  # the vertex between two segments takes their bisector
            b = seg_dir[k] + seg_dir[k + 1]
            nb = np.hypot(*b)
            tan[-1] = b / nb if nb > 1e-9 else seg_dir[k]
        tangents.append(tan)
    return np.vstack(nodes), np.vstack(tangents)


# --------------------------------------------------------------------------- lookup


def _build_lookup(nodes, normals, W, cell):
    """Cells of ``cell`` metres listing the quads that touch them, in an open-addressing hash.

    Each table row is (cell key, first item, end item, simple): one cache line per lookup.
    """
    L = nodes + W * normals
    R = nodes - W * normals
    allpts = np.vstack([L, R])
    origin = allpts.min(axis=0) - cell
    shape = (np.ceil((allpts.max(axis=0) - origin) / cell).astype(np.int64) + 2)
    cell_keys, quad_ids = _quad_cells(L, R, origin[0], origin[1], cell, shape[1])
    order = np.argsort(cell_keys, kind="stable")
    cell_keys, quad_ids = cell_keys[order], quad_ids[order].astype(np.int32)
    uniq, start = np.unique(cell_keys, return_index=True)
    offsets = np.append(start, len(cell_keys)).astype(np.int64)
    size = 1 << int(np.ceil(np.log2(max(2 * len(uniq), 16))))
    simple = _simple_cells(offsets, quad_ids, _convex_quads(L, R))
    table = _hash_build(uniq, offsets, simple, size)
    return origin, float(cell), (int(shape[0]), int(shape[1])), table, quad_ids


def _convex_quads(L, R) -> np.ndarray:
    """True for quads l_i l_i+1 r_i+1 r_i that are strictly convex (not folded)."""
    quad = np.stack([L[:-1], L[1:], R[1:], R[:-1]], axis=1)  # (n, 4, 2), in order round
    edge = np.roll(quad, -1, axis=1) - quad
    nxt = np.roll(edge, -1, axis=1)
    cross = edge[..., 0] * nxt[..., 1] - edge[..., 1] * nxt[..., 0]
    return (cross > 0).all(axis=1) | (cross < 0).all(axis=1)


@numba.njit(cache=True)
def _simple_cells(offsets, items, convex):
    # A cell whose quads are one unbroken run of convex neighbours is tiled by them without
    # overlap: the first quad that holds a point is the only one, so the search can stop.
    out = np.zeros(offsets.shape[0] - 1, dtype=np.bool_)
    for j in range(out.shape[0]):
        lo = items[offsets[j]]
        hi = lo
        ok = True
        for q in range(offsets[j], offsets[j + 1]):
            lo = min(lo, items[q])
            hi = max(hi, items[q])
            ok = ok and convex[items[q]]
        out[j] = ok and (hi - lo + 1 == offsets[j + 1] - offsets[j])
    return out


@numba.njit(cache=True)
def _hash_slot(key, size):
    h = (key * 0x9E3779B97F4A7C15) & 0x7FFFFFFFFFFFFFFF
    return h & (size - 1)


@numba.njit(cache=True)
def _hash_build(uniq, offsets, simple, size):
    table = np.full((size, 4), -1, dtype=np.int64)
    for j in range(uniq.shape[0]):
        k = uniq[j]
        slot = _hash_slot(k, size)
        while table[slot, 0] != -1:
            slot = (slot + 1) & (size - 1)
        table[slot, 0] = k
        table[slot, 1] = offsets[j]
        table[slot, 2] = offsets[j + 1]
        table[slot, 3] = 1 if simple[j] else 0
    return table


@numba.njit(cache=True)
def _hash_find(table, key):
    size = table.shape[0]
    slot = _hash_slot(key, size)
    while True:
        k = table[slot, 0]
        if k == key:
            return slot
        if k == -1:
            return -1
        slot = (slot + 1) & (size - 1)


@numba.njit(cache=True)
def _tri_box_overlap(ax, ay, bx, by, cx, cy, x0, y0, x1, y1):
    # Separating axis test: the box's two axes, then the triangle's three edge normals.
    if max(ax, bx, cx) < x0 or min(ax, bx, cx) > x1:
        return False
    if max(ay, by, cy) < y0 or min(ay, by, cy) > y1:
        return False
    px = (ax, bx, cx)
    py = (ay, by, cy)
    for e in range(3):
        ex = px[(e + 1) % 3] - px[e]
        ey = py[(e + 1) % 3] - py[e]
        nx, ny = -ey, ex
        tmin = 1e300
        tmax = -1e300
        for k in range(3):
            v = nx * px[k] + ny * py[k]
            tmin = min(tmin, v)
            tmax = max(tmax, v)
        bmin = 1e300
        bmax = -1e300
        for cxk, cyk in ((x0, y0), (x1, y0), (x0, y1), (x1, y1)):
            v = nx * cxk + ny * cyk
            bmin = min(bmin, v)
            bmax = max(bmax, v)
        if tmax < bmin or bmax < tmin:
            return False
    return True


@numba.njit(cache=True)
def _quad_cells(L, R, ox, oy, cell, ny):
    n = L.shape[0] - 1
    cap = 64 * n + 64
    keys = np.empty(cap, dtype=np.int64)
    ids = np.empty(cap, dtype=np.int64)
    m = 0
    for i in range(n):
        tris = ((L[i], R[i], L[i + 1]), (R[i], L[i + 1], R[i + 1]))
        xs = (L[i, 0], R[i, 0], L[i + 1, 0], R[i + 1, 0])
        ys = (L[i, 1], R[i, 1], L[i + 1, 1], R[i + 1, 1])
        ix0 = int(np.floor((min(xs) - ox) / cell))
        ix1 = int(np.floor((max(xs) - ox) / cell))
        iy0 = int(np.floor((min(ys) - oy) / cell))
        iy1 = int(np.floor((max(ys) - oy) / cell))
        for ix in range(ix0, ix1 + 1):
            for iy in range(iy0, iy1 + 1):
                bx0 = ox + ix * cell
                by0 = oy + iy * cell
                hit = False
                for tr in tris:
                    if _tri_box_overlap(tr[0][0], tr[0][1], tr[1][0], tr[1][1], tr[2][0],
                                        tr[2][1], bx0, by0, bx0 + cell, by0 + cell):
                        hit = True
                        break
                if hit:
                    if m == cap:
                        cap *= 2
                        k2 = np.empty(cap, dtype=np.int64)
                        i2 = np.empty(cap, dtype=np.int64)
                        k2[:m] = keys[:m]
                        i2[:m] = ids[:m]
                        keys, ids = k2, i2
                    keys[m] = ix * ny + iy
                    ids[m] = i
                    m += 1
    return keys[:m], ids[:m]


@numba.njit(cache=True, inline="always")
def _in_quad(q, x, y, w):
    """(hit, s, t) of (x, y) on the quad's cross-section lines (see the module docstring):
    hit where its line lies within the quad (0 <= u <= 1) and |t| <= ``w``. ``q``: a row
    of :func:`_quad_table`. The root of the quadratic comes from the linear one,
    u1 = -c0 / c1, by its series in c2 (of the order of the quad's turn), and a Newton
    step where the quad turns sharply."""
    qx, qy = x - q[0], y - q[1]
    # cross(q - u dc, n0 + u dn) = c0 + c1 u + c2 u^2 = 0
    c0 = qx * q[5] - qy * q[4]
    c1 = (qx * q[7] - qy * q[6]) - q[11]
    c2 = q[10]
    if c1 == 0.0:
        return False, 0.0, 0.0
    r = 1.0 / c1
    u = -c0 * r
    e = c2 * u * r
    u -= u * e * (1.0 - 2.0 * e)
    if abs(e) > 1e-3:
        u -= (c0 + u * (c1 + c2 * u)) / (c1 + 2.0 * c2 * u)
    if not (-1e-9 <= u <= 1.0 + 1e-9):
        return False, 0.0, 0.0
    nx = q[4] + u * q[6]
    ny = q[5] + u * q[7]
    # |n(u)|^2 = 1 - u (1 - u) |dn|^2 for unit n_i, n_i+1: 1 / |n(u)| by its series
    a = u * (1.0 - u) * q[12]
    t = ((qx - u * q[2]) * nx + (qy - u * q[3]) * ny) * (1.0 + a * (0.5 + 0.375 * a))
    if abs(t) > w:
        return False, 0.0, 0.0
    return True, q[8] + u * q[9], t


def _quad_table(nodes, normals, station):
    """Per quad: c_i, c_i+1 - c_i, n_i, n_i+1 - n_i, s_i, s_i+1 - s_i, the constants of
    :func:`_in_quad`'s quadratic, -cross(dc, dn) and cross(dc, n_i), and |dn|^2."""
    dc = np.diff(nodes, axis=0)
    dn = np.diff(normals, axis=0)
    n0 = normals[:-1]
    return np.column_stack([nodes[:-1], dc, n0, dn, station[:-1], np.diff(station),
                            -(dc[:, 0] * dn[:, 1] - dc[:, 1] * dn[:, 0]),
                            dc[:, 0] * n0[:, 1] - dc[:, 1] * n0[:, 0],
                            (dn * dn).sum(axis=1)])


@numba.njit(parallel=True, cache=True)
def _forward(x, y, ox, oy, cell, nx, ny, table, items, quad, w_quad, half_width, n_blocks):
    n = x.shape[0]
    s_out = np.full(n, np.nan)
    t_out = np.full(n, np.nan)
    # Blocks of consecutive points, each walked in order by one thread with a hint: the quad
    # of the previous point. Survey files come in acquisition order, so the hint mostly hits.
    for b in numba.prange(n_blocks):
        hint = -1
        for p in range(b * n // n_blocks, (b + 1) * n // n_blocks):
            ix = int(np.floor((x[p] - ox) / cell))
            iy = int(np.floor((y[p] - oy) / cell))
            if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
                continue
            j = _hash_find(table, ix * ny + iy)
            if j < 0:
                continue
            simple = table[j, 3] == 1
            best = 1e300
            bs = np.nan
            bt = np.nan
            if simple and hint >= 0:
                hit, s, t = _in_quad(quad[hint], x[p], y[p], w_quad)
                if hit:
                    best = abs(t)
                    bs = s
                    bt = t
            if best == 1e300:
                for q in range(table[j, 1], table[j, 2]):
                    if simple and best < 1e300:
                        break
                    seg = items[q]
                    hit, s, t = _in_quad(quad[seg], x[p], y[p], w_quad)
                    if hit and abs(t) < best - 1e-12:
                        best = abs(t)
                        bs = s
                        bt = t
                        hint = seg
            if best <= half_width:
                s_out[p] = bs
                t_out[p] = bt
    return s_out, t_out


def frame_for(path, fc) -> RoadFrame:
    """The road frame along a :class:`~roadmetry.road.path.RoadPath` with the frame settings
    ``fc`` (:class:`~roadmetry.config.FrameConfig`): ``interpolation`` ``auto`` is a
    spline through a trajectory's poses and straight lines between a centreline's
    vertices."""
    interpolation = fc.interpolation
    if interpolation == "auto":
        interpolation = "spline" if path.kind == "trajectory" else "linear"
    return RoadFrame.from_path(path.xy, half_width_m=fc.half_width_m,
                               node_spacing_m=fc.node_spacing_m, interpolation=interpolation,
                               lookup_cell_m=fc.lookup_cell_m)

