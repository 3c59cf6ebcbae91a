# SPDX-License-Identifier: BSD-3-Clause
"""Deformation regions: grid cells deviating from the reference, clustered by DBSCAN.

The deviation is first split in two (:func:`split_along`): its running median along the
road over ``rut_window_m`` (20 m) at each offset, the deformation that runs along the
road (ruts, and shoving beside them), and the rest, the local deformation (settlements,
potholes, local heave). A settlement in a rutted wheel path would otherwise merge with
the rut into one region hundreds of metres long. Regions of the along-road part are
ruts (sinking) or shoving (rising); regions of the local part are classed as below.

Regions under ``min_area`` are dropped (noise in a dense cloud makes small ones) unless
they are 0.05 m2 or more and 25 mm deep or more (a pothole).

Cells whose deviation exceeds ``threshold`` (down: ruts, settlements, potholes; up:
heave, shoving) are clustered in two stages, sinking and rising cells apart, and the
sinking local areas then searched for potholes. In the local part a cell is judged by its
own deviation where the threshold stands ``NOISE_RATIO`` times above the cells' noise,
else by the median of a few cells about it (:func:`cell_noise`, :func:`detection_map`):
a real street's sparse fine cells cross the threshold by their noise alone.

1. DBSCAN on the cells' (s, t): the connected deformed areas;
2. within each, DBSCAN on (s, t, w dz) with w chosen as the drone study's eq. 15 asks,
   so that the weighted height variance is not less than the horizontal variance
   (:func:`roadmetry.surface.dbscan.height_weight`), computed over that area's cells, and a
   radius sqrt(eps^2 + (w threshold)^2): neighbouring cells stay together unless their
   depths step by more than the threshold, so a smooth bowl stays whole and a
   steep-walled pothole inside a shallow settlement comes apart. Where this splits the
   area into parts of at least ``min_area`` each that together keep at least 80 % of
   its cells, the parts become the regions; otherwise the area stays whole;
3. a pothole in a larger sinking area (a pothole in a dip or at the bottom of a
   settlement, whose cells join the area's at every depth) is split out of it: the
   cells of the area lying at least the threshold below the grey closing of the
   deviation by a ``POTHOLE_SIZE_M`` square (the closing fills every pit narrower than
   the square up to its surroundings, and leaves a bowl or a dip wider than it as it
   is), in connected parts of at most 1 m2 holding at least ``SMALL_AREA_M2`` of cells
   ``POTHOLE_DEPTH_M`` or more below it, with steep walls (the cells two around it lie
   less than 30 % of its mean depth below the closing; the middle of a small deep bowl
   sinks as far below the closing, but its depth below it falls off gently). Each such
   part is a pothole; what is left of the area, in its connected parts, stays.

Eq. 15 over a whole road would make w so large (the road's horizontal variance
against millimetres of depth) that neighbouring cells a fraction of a millimetre
apart in depth would never cluster; per area it weighs depth against the area's own
size. Per region: outline polygon (the union of its
cells, in the road frame), area, maximum and mean depth, volume (the deviation
integrated over the cells), centre station and offset, extent along and across, and
a class:

* ``heave`` - the region stands above the reference (``shoving`` where it runs along
  the road);
* ``pothole`` - small (under 1 m2), deep (25 mm or more) and steep-edged: the cells
  just around it (two cells out) sink less than 30 % of its mean depth, where a
  settlement's bowl slopes gently out past the threshold;
* ``rut`` - at least 70 % of its cells within 0.5 m of a wheel path, and either long
  along the road (3 m or more, at least twice as long as wide) or narrow (under 1 m:
  a piece of a rut that dips below the threshold only here and there);
* ``depression`` - everything else sinking: settlements and bowls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import shapely
from scipy import ndimage

from roadmetry.surface.dbscan import dbscan, height_weight

#: A region smaller than ``min_area`` is kept only if it is at least this large and this
#: deep (a pothole), m2 and m.
SMALL_AREA_M2 = 0.05
POTHOLE_DEPTH_M = 0.025
#: A pothole is under 1 m2; a grey closing by a square this wide (m) fills it to its
#: surroundings (stage 3 of the clustering).
POTHOLE_SIZE_M = 1.5

#: A region's maximum depth is the deepest of its cells' medians over squares this wide (m):
#: a measuring foot of 25 cm, not the deepest single cell (see :func:`window_depth`).
DEPTH_WINDOW_M = 0.25

#: The share of a depth window its region's cells must fill.
WINDOW_SHARE = 0.5
POTHOLE_AREA_M2 = 1.0

#: The deformation threshold stands at least this many times above the noise of the cells
#: it is applied to (see :func:`detection_map`).
NOISE_RATIO = 4.0
#: The blocks (along, across; m) a deviation map's noise is estimated in.
NOISE_BLOCK_M = (5.0, 0.5)


@dataclass
class Region:
    id: int
    kind: str
    sign: int
    area_m2: float
    max_depth_mm: float
    mean_depth_mm: float
    volume_m3: float
    s_m: float
    t_m: float
    length_m: float
    width_m: float
    cells: np.ndarray  # (k, 2) grid indices (i, j)
    polygon: object = None  # shapely geometry in (s, t)


def region_mask(regions, shape) -> np.ndarray:
    """The cells (a mask of ``shape``) in any of ``regions``."""
    mask = np.zeros(shape, dtype=bool)
    for r in regions:
        mask[r.cells[:, 0], r.cells[:, 1]] = True
    return mask


def split_along(dev, stations, *, window_m: float = 20.0):
    """(along, local): the running median of ``dev`` along the road (axis 0) over
    ``window_m`` at each offset, NaN ignored; and ``dev`` less it."""
    ds = float(stations[1] - stations[0]) if len(stations) > 1 else 1.0
    half = max(1, int(round(window_m / ds / 2)))
    # a median of at least half a window's cells; on a road shorter than the window, of
    # half its cells
    need = max(1, min(half, len(stations) // 2))
    along = running_median(np.ascontiguousarray(dev, dtype=np.float64), half, need)
    return along, dev - along


@numba.njit(parallel=True, cache=True)
def running_median(z, half, min_count):
    """The median along axis 0 of ``z`` (n, m) over ``half`` rows either side, NaN
    ignored; NaN where fewer than ``min_count`` values are there."""
    n, m = z.shape
    out = np.full((n, m), np.nan)
    for j in numba.prange(m):
        buf = np.empty(2 * half + 1)
        for i in range(n):
            k = 0
            for q in range(max(0, i - half), min(n, i + half + 1)):
                v = z[q, j]
                if v == v:
                    buf[k] = v
                    k += 1
            if k >= max(min_count, 1):
                out[i, j] = np.median(buf[:k])
    return out


def deformation_regions(dev, stations, t_centres, *, rut_window_m: float = 20.0,
                        **kw) -> list[Region]:
    """Regions of the along-road part (ruts, shoving) and of the local part of ``dev``
    (see the module docstring), numbered together."""
    along, local = split_along(dev, stations, window_m=rut_window_m)
    out = find_regions(along, stations, t_centres, along_road=True, **kw)
    out += find_regions(local, stations, t_centres, along_road=False,
                        noise_m=cell_noise(local, stations, t_centres), **kw)
    for k, r in enumerate(out, start=1):
        r.id = k
    return out


def find_regions(dev, stations, t_centres, *, threshold_m: float = 0.010,
                 eps_m: float = 0.15, min_samples: int = 4, min_area_m2: float = 0.25,
                 wheel_paths=None, along_road: bool | None = None,
                 depth_window_m: float = DEPTH_WINDOW_M,
                 noise_m=0.0) -> list[Region]:
    """Regions of ``dev`` (n_s, n_t; deviation in m, NaN off the road), each region's
    maximum depth the deepest of its cells' medians over ``depth_window_m`` squares
    (:func:`window_depth`). ``noise_m``: the cells' noise (a number or one per cell,
    :func:`cell_noise`), by which a cell is judged on its own deviation or on the
    median of a few cells about it, up to a square of ``min_area_m2`` (and no smaller
    than the measuring foot; :func:`detection_map`). ``wheel_paths``:
    (n_s, m) offsets of the wheel paths per station, for telling ruts apart;
    ``along_road`` True: every sinking region is a rut, every rising one shoving; False:
    never a rut; None: classed by shape."""
    ds = float(stations[1] - stations[0]) if len(stations) > 1 else 1.0
    dt = float(t_centres[1] - t_centres[0])
    regions: list[Region] = []
    foot = (max(1, int(round(depth_window_m / ds))), max(1, int(round(depth_window_m / dt))))
    side = max(depth_window_m, float(np.sqrt(min_area_m2)))
    judged = detection_map(dev, threshold_m=threshold_m, noise_m=noise_m,
                           most=(max(1, int(round(side / ds))), max(1, int(round(side / dt)))))
    for sign in (-1, 1):
        mask = np.nan_to_num(sign * judged, nan=0.0) >= threshold_m
        ii, jj = np.nonzero(mask)
        if len(ii) < min_samples:
            continue
        s, t, z = stations[ii], t_centres[jj], dev[ii, jj]
        # along the road the cells are ds apart: scale s so a cell's neighbours along the
        # road are as near as those across (one eps reaches the next cell either way)
        s_scaled = s * (dt / ds)
        eps = max(eps_m, 1.01 * dt)
        labels = dbscan(np.column_stack([s_scaled, t]), eps=eps, min_samples=min_samples)
        parts = []
        for lab in np.unique(labels[labels >= 0]):
            k = np.flatnonzero(labels == lab)
            w = height_weight(s[k], t[k], z[k])
            sub = dbscan(np.column_stack([s_scaled[k], t[k], w * z[k]]),
                         eps=float(np.hypot(eps, w * threshold_m)), min_samples=min_samples)
            kept = sub >= 0
            pieces = [k[sub == q] for q in np.unique(sub[kept])
                      if (sub == q).sum() * ds * dt >= min_area_m2]
            if len(pieces) >= 2 and sum(len(q) for q in pieces) >= 0.8 * len(k):
                parts += pieces
            else:
                parts.append(k)
        potholes: list = []
        if sign < 0 and not along_road:
            pits = pit_depth(dev, stations, t_centres)
            split = [_split_pits(idx, ii, jj, pits, threshold_m, ds * dt)
                     for idx in parts]
            parts = [q for rest, _ in split for q in rest]
            potholes = [q for _, holes in split for q in holes]
        for n_part, idx in enumerate(parts + potholes):
            k = np.zeros(len(s), dtype=bool)
            k[idx] = True
            area = k.sum() * ds * dt
            depth = np.abs(z[k])
            cells = np.column_stack([ii[k], jj[k]])
            # a measuring foot's depth, not the deepest cell's noise
            deepest = window_depth(sign * dev, cells, size=foot)
            # small regions are noise unless deep: a pothole is small and deep
            if area < min_area_m2 and not (area >= SMALL_AREA_M2 and
                                           deepest >= POTHOLE_DEPTH_M):
                continue
            boxes = [shapely.box(stations[a] - ds / 2, t_centres[b] - dt / 2,
                                 stations[a] + ds / 2, t_centres[b] + dt / 2) for a, b in cells]
            poly = shapely.union_all(boxes)
            length = float(s[k].max() - s[k].min() + ds)
            width = float(t[k].max() - t[k].min() + dt)
            sc, tc = float(np.average(s[k], weights=depth)), float(np.average(t[k], weights=depth))
            ring = _ring_depth(dev, cells, 2)
            near = _near_wheel_path(cells, stations, t_centres, wheel_paths)
            if along_road:
                kind = "rut" if sign < 0 else "shoving"
            elif n_part >= len(parts):
                kind = "pothole"
            else:
                kind = _classify(sign, area, depth, deepest, length, width,
                                 near if along_road is None else 0.0, ring)
            regions.append(Region(len(regions) + 1, kind, sign, float(area),
                                  1000 * deepest, 1000 * float(depth.mean()),
                                  float(depth.sum() * ds * dt), sc, tc, length, width, cells,
                                  poly))
    return regions


def cell_noise(dev, stations, t_centres, *, block_m=NOISE_BLOCK_M) -> np.ndarray:
    """The white noise of each cell of a deviation map ``dev`` (n_s, n_t; m, NaN: none):
    the robust scale of the differences between cells side by side across the road
    over sqrt(2), in blocks of ``block_m`` (along, across; the whole map's where a
    block holds fewer than 20 differences). The road's own shape changes little from
    one cell to the next; the noise of a cell's few points does, and it is not the same
    everywhere: on a real street's 12.5 x 5 cm cells 2 mm near the scanner (4 points a
    cell) and 9-11 mm at the far kerb (1-2 points), against 1 mm on a dense simulated
    cloud."""
    dev = np.asarray(dev, dtype=float)
    n_s, n_t = dev.shape
    out = np.full(dev.shape, np.nan)
    if n_t < 2:
        return np.zeros(dev.shape)
    d = np.diff(dev, axis=1)

    def scale(x):
        x = x[np.isfinite(x)]
        return 1.4826 * float(np.median(np.abs(x - np.median(x)))) / np.sqrt(2.0) \
            if x.size >= 20 else np.nan

    whole = scale(d)
    ds = float(stations[1] - stations[0]) if n_s > 1 else 1.0
    dt = float(t_centres[1] - t_centres[0])
    na, nb = max(1, int(round(block_m[0] / ds))), max(2, int(round(block_m[1] / dt)))
    for i0 in range(0, n_s, na):
        for j0 in range(0, n_t, nb):
            out[i0:i0 + na, j0:j0 + nb] = scale(d[i0:i0 + na, j0:j0 + nb])
    return np.where(np.isfinite(out), out, 0.0 if np.isnan(whole) else whole)


def detection_map(dev, *, threshold_m: float, noise_m, most=(1, 1)):
    """The deviation each cell of ``dev`` is judged by against ``threshold_m``: its own
    where the threshold stands ``NOISE_RATIO`` times above the cell's noise ``noise_m``
    (a number, or one per cell: :func:`cell_noise`) or more; else the median (NaN
    ignored; NaN where the cell has none) over the smallest box of cells about it that
    brings the noise there (the median of k cells has pi / 2 k times a cell's noise
    variance), at most ``most`` cells (along, across). With 4 mm cells under a 10 mm
    threshold (2.5 times their noise) a cell's noise alone crosses it once in 160
    cells; a real street's cells, of 1 to 8 points and heavy-tailed noise (a mixed
    pixel, a stray return below the road), cross it in clusters, and its fine grid reads
    speckled with small deep "potholes" and heaves. A median is not moved by one such
    cell, where a mean over four is by a quarter of it."""
    noise = np.broadcast_to(np.asarray(noise_m, dtype=float), np.shape(dev))
    if threshold_m <= 0 or not (NOISE_RATIO * noise > threshold_m).any():
        return dev
    need = np.pi / 2 * (NOISE_RATIO * noise / threshold_m) ** 2
    # the box for each need: widen its shorter side (in cells), each up to ``most``
    boxes = [(1, 1)]
    while boxes[-1][0] < most[0] or boxes[-1][1] < most[1]:
        a, b = boxes[-1]
        boxes.append((a, b + 1) if (b <= a and b < most[1]) or a >= most[0] else (a + 1, b))
    cells = np.array([a * b for a, b in boxes])
    pick = np.minimum(np.searchsorted(cells, need), len(boxes) - 1)
    size = np.array(boxes)[pick]
    return box_median(np.ascontiguousarray(dev, dtype=np.float64),
                      np.ascontiguousarray(size[..., 0]), np.ascontiguousarray(size[..., 1]))


@numba.njit(parallel=True, cache=True)
def box_median(z, a, b):
    """The median of ``z`` (n, m) over the box of ``a[i, j]`` x ``b[i, j]`` cells about
    each cell (an even side reaching one cell further back than forward), NaN ignored;
    NaN where ``z`` is."""
    n, m = z.shape
    out = np.full((n, m), np.nan)
    for i in numba.prange(n):
        buf = np.empty(int(a[i].max() * b[i].max()))
        for j in range(m):
            if z[i, j] != z[i, j]:
                continue
            if a[i, j] * b[i, j] == 1:
                out[i, j] = z[i, j]
                continue
            k = 0
            for p in range(max(0, i - a[i, j] // 2), min(n, i - a[i, j] // 2 + a[i, j])):
                for q in range(max(0, j - b[i, j] // 2), min(m, j - b[i, j] // 2 + b[i, j])):
                    v = z[p, q]
                    if v == v:
                        buf[k] = v
                        k += 1
            out[i, j] = np.median(buf[:k])
    return out


def window_depth(depth, cells, *, size) -> float:
    """The deepest median of ``depth`` (m, positive down for a sinking region) over a
    window of ``size`` cells (along, across) about a cell of the region ``cells``
    ((k, 2) indices), taking only the region's own cells, where they fill at least
    ``WINDOW_SHARE`` of the window; the deepest cell where no window is so full (a region
    narrower than the window).

    A fine cell holds a few points: the deepest cell of a region of hundreds is its
    deepest noise (on a 6 mm drone cloud some 10 mm too deep), where the median of a
    window's cells has its noise down by nearly the square root of their points and
    is not moved by one stray cell (on heavy-tailed noise the deepest mean of 30 mm
    bowls read 33-37 mm, the deepest median 31-33); a settlement's bottom, and a
    pothole's, are flat over a window of 25 cm."""
    i, j = cells[:, 0], cells[:, 1]
    a, b = max(0, i.min() - size[0]), max(0, j.min() - size[1])
    mask = np.zeros((i.max() - a + size[0] + 1, j.max() - b + size[1] + 1))
    vals = np.zeros_like(mask)
    mask[i - a, j - b] = 1.0
    vals[i - a, j - b] = np.nan_to_num(depth[i, j])
    den = ndimage.uniform_filter(mask, size=size, mode="constant")
    full = (mask > 0) & (den >= WINDOW_SHARE - 1e-9)
    if not full.any():
        return float(np.nanmax(depth[i, j]))
    med = box_median(np.where(mask > 0, vals, np.nan), np.full(mask.shape, size[0]),
                     np.full(mask.shape, size[1]))
    return float(med[full].max())


def pit_depth(dev, stations, t_centres, *, size_m: float = POTHOLE_SIZE_M):
    """How far each cell of ``dev`` lies below its grey closing by a ``size_m`` square
    (the black top-hat), m; 0 where ``dev`` is NaN. Cells without a height neither
    raise the closing nor lower it."""
    ds = float(stations[1] - stations[0]) if len(stations) > 1 else 1.0
    dt = float(t_centres[1] - t_centres[0]) if len(t_centres) > 1 else 1.0
    size = (max(1, int(round(size_m / ds))), max(1, int(round(size_m / dt))))
    ok = np.isfinite(dev)
    high = ndimage.maximum_filter(np.where(ok, dev, -np.inf), size=size, mode="constant",
                                  cval=-np.inf)
    closed = ndimage.minimum_filter(np.where(np.isfinite(high), high, np.inf), size=size,
                                    mode="constant", cval=np.inf)
    with np.errstate(invalid="ignore"):
        return np.where(ok & np.isfinite(closed), closed - dev, 0.0)


def _split_pits(idx, ii, jj, pits, threshold_m, cell_m2):
    """(parts, potholes): ``idx`` (indices into the cells ``ii``, ``jj``) without its
    potholes, in connected parts, and the potholes (stage 3); ``[idx]`` and none where it
    has none or is no larger than one. A pothole's walls are steep: the cells two
    around it lie less than 30 % of its mean depth below the closing (a bowl's core would
    not: its depth below the closing falls off gently)."""
    if len(idx) * cell_m2 <= POTHOLE_AREA_M2:
        return [idx], []
    a, b = ii[idx], jj[idx]
    depth = pits[a, b]
    # the part's cells within its own bounding box (labelled there, not over the grid)
    la, lb = a - a.min(), b - b.min()
    box = (int(la.max()) + 1, int(lb.max()) + 1)
    mask = np.zeros(box, dtype=bool)
    mask[la, lb] = depth >= threshold_m
    comp, n = ndimage.label(mask)
    if n == 0:
        return [idx], []
    which = comp[la, lb]
    size = np.bincount(which, minlength=n + 1) * cell_m2
    core = np.bincount(which, weights=depth >= POTHOLE_DEPTH_M, minlength=n + 1) * cell_m2
    pit = (size <= POTHOLE_AREA_M2) & (core >= SMALL_AREA_M2)
    pit[0] = False
    for q in np.flatnonzero(pit):
        on = which == q
        cells = np.column_stack([a[on], b[on]])
        pit[q] = _ring_depth(pits, cells, 2) < 0.3 * float(depth[on].mean())
    if not pit.any():
        return [idx], []
    potholes = [idx[which == q] for q in np.flatnonzero(pit)]
    rest = ~pit[which]
    parts = []
    if rest.any():
        left = np.zeros(box, dtype=bool)
        left[la[rest], lb[rest]] = True
        labels, m = ndimage.label(left)
        where = labels[la, lb]
        parts = [idx[where == q] for q in range(1, m + 1)]
    return parts, potholes


def grow(mask, k: int):
    """``mask`` grown by ``k`` cells along both grid axes (a cross-shaped dilation)."""
    out = mask.copy()
    for j in range(1, k + 1):
        out[j:, :] |= mask[:-j, :]
        out[:-j, :] |= mask[j:, :]
        out[:, j:] |= mask[:, :-j]
        out[:, :-j] |= mask[:, j:]
    return out


def _ring_depth(dev, cells, k):
    """Mean absolute deviation of the cells within ``k`` cells around a region."""
    inside = np.zeros(dev.shape, dtype=bool)
    inside[cells[:, 0], cells[:, 1]] = True
    ring = grow(inside, k) & ~inside & np.isfinite(dev)
    return float(np.abs(dev[ring]).mean()) if ring.any() else 0.0


def _near_wheel_path(cells, stations, t_centres, wheel_paths):
    """Share of a region's cells within 0.5 m of a wheel path at their station."""
    if wheel_paths is None:
        return 0.0
    wp = np.asarray(wheel_paths)[cells[:, 0]]
    d = np.nanmin(np.abs(wp - t_centres[cells[:, 1]][:, None]), axis=1)
    return float(np.mean(d <= 0.5))


def _classify(sign, area, depth, deepest, length, width, near, ring):
    if sign > 0:
        return "heave"
    if area < 1.0 and deepest >= 0.025 and ring < 0.3 * depth.mean():
        return "pothole"
    if near >= 0.7 and ((length >= 3.0 and length >= 2 * width) or width < 1.0):
        return "rut"
    return "depression"
