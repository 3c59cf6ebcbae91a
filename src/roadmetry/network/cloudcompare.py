# SPDX-License-Identifier: BSD-3-Clause
"""Cloud-to-cloud comparison (the drone study's Tables 3-4): two clouds registered by ICP,
the distribution of their distances, and their densities.

* :func:`icp`: point-to-plane ICP of cloud A onto reference B: a random subsample of A
  (``max_points``, 50,000 as the study's; seeded, drawn once so that the iterations
  converge rather than jitter), at each iteration its nearest points in B, the pairs farther
  apart than ``trim`` times their median distance dropped, and the rigid motion that brings
  the rest onto B's local planes (least-squares planes through ``k`` points) by linearised
  least squares; until an iteration moves no point by more than ``tolerance_m`` or after
  ``iterations``. Point-to-plane, not the study's point-to-point: nearest points on a
  regularly spaced cloud pull towards its sample positions and converge slowly.
* :func:`distances`: for every point of A (registered) its distance to B: ``c2c_m``, to the
  nearest point of B (CloudCompare's C2C), and ``c2plane_m``, signed, along the normal of
  the least-squares plane through its ``k`` nearest points of B, oriented upwards (positive:
  A above B), which no longer carries B's point spacing.
* :func:`density_per_cm2`: the points per cm2 of a cloud over an area: inside a box, or
  over the 10 cm cells the cloud covers.

The distances are taken for A's points over ground B covers (B's 10 cm cells): beyond B's
edges or in its holes (under a masked vehicle) a distance measures the gap.

A road is nearly flat: ICP on a road alone can slide along it, held only by what stands out
of the plane (curbs, ruts, markings' relief). The motion found is reported; use
``register=False`` for clouds already in one frame (georeferenced by the same control).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from roadmetry.errors import InputError
from roadmetry.export import atomic_dir, check_output
from roadmetry.geometry import cell_keys
from roadmetry.io import iter_points, open_cloud


@dataclass
class IcpResult:
    transform: np.ndarray  # 4 x 4, A to B
    iterations: int
    rms_m: float  # of the kept pairs at the last iteration
    pairs: int
    converged: bool
    history_m: list = field(default_factory=list)

    @property
    def shift_m(self) -> np.ndarray:
        return self.transform[:3, 3]

    @property
    def rotation_deg(self) -> float:
        c = (np.trace(self.transform[:3, :3]) - 1) / 2
        return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def icp(a: np.ndarray, b: np.ndarray, *, max_points: int = 50_000, iterations: int = 50,
        tolerance_m: float = 1e-5, trim: float = 3.0, k: int = 6, seed: int = 0,
        tree=None) -> IcpResult:
    """Register points ``a`` (n, 3) onto ``b`` (m, 3); see the module docstring."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if len(a) < 3 or len(b) < 3:
        raise InputError("ICP needs 3 points or more in each cloud")
    tree = tree or cKDTree(b)
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(a), max_points, replace=False) if len(a) > max_points \
        else np.arange(len(a))
    src = a[idx]
    t = np.eye(4)
    rms, kept, converged, history = np.nan, 0, False, []
    for _ in range(iterations):
        p = src @ t[:3, :3].T + t[:3, 3]
        d, j = tree.query(p, workers=-1)
        keep = d <= trim * max(np.median(d), 1e-9)
        if keep.sum() < 6:
            raise InputError("ICP found too few corresponding points; the clouds do not overlap "
                             "(check that both are in the same CRS)")
        q, normal = _planes(b, tree, j[keep], k)
        step = _point_to_plane(p[keep], q, normal)
        t = step @ t
        moved = np.abs(p[keep] @ step[:3, :3].T + step[:3, 3] - p[keep]).max()
        res = np.einsum("ni,ni->n", p[keep] - q, normal)
        rms, kept = float(np.sqrt(np.mean(res ** 2))), int(keep.sum())
        history.append(rms)
        if moved <= tolerance_m:
            converged = True
            break
    return IcpResult(t, len(history), rms, kept, converged, history)


def _planes(b, tree, index, k):
    """Centre and upward unit normal of the least-squares plane through the ``k`` nearest
    points of ``b`` around each of its points ``index``."""
    _, nb = tree.query(b[index], k=min(k, len(b)), workers=-1)
    return _plane_fit(b[nb.reshape(len(index), -1)])


def _plane_fit(near):
    """Centre and upward unit normal (the direction of least spread) of each set of points
    ``near`` (n, k, 3)."""
    centre = near.mean(axis=1)
    c = near - centre[:, None, :]
    normal = np.linalg.eigh(np.einsum("nki,nkj->nij", c, c))[1][:, :, 0]
    normal *= np.where(normal[:, 2] < 0, -1.0, 1.0)[:, None]
    return centre, normal


def _point_to_plane(p, q, n, damping: float = 1e-6):
    """The small rigid motion (4 x 4) bringing points ``p`` onto the planes (``q``, ``n``)
    in least squares (linearised rotation, re-orthogonalised); directions the planes do not
    hold (sliding along a flat road) are damped to no motion."""
    a = np.column_stack([np.cross(p, n), n])  # d/d(omega, t) of (R p + t - q) . n
    r = -np.einsum("ni,ni->n", p - q, n)
    h = a.T @ a
    x = np.linalg.solve(h + damping * np.trace(h) / 6 * np.eye(6), a.T @ r)
    out = np.eye(4)
    out[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix()
    out[:3, 3] = x[3:]
    return out


def distances(a: np.ndarray, b: np.ndarray, *, k: int = 6, tree=None) -> dict:
    """``c2c_m`` and ``c2plane_m`` of every point of ``a`` to ``b`` (see the module)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    tree = tree or cKDTree(b)
    k = min(k, len(b))
    d, j = tree.query(a, k=k, workers=-1)
    if k == 1:
        d, j = d[:, None], j[:, None]
    centre, normal = _plane_fit(b[j])
    return {"c2c_m": d[:, 0], "c2plane_m": np.einsum("ni,ni->n", a - centre, normal)}


def summary(values: np.ndarray, *, bins: int = 50) -> dict:
    """Mean, standard deviation, median, 5/95 % quantiles, RMS, and a histogram (edges over
    the 0.5-99.5 % range, counts)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    lo, hi = np.percentile(v, [0.5, 99.5]) if v.size else (0.0, 0.0)
    counts, edges = np.histogram(v, bins=bins, range=(lo, hi if hi > lo else lo + 1e-9))
    return {"points": int(v.size), "mean_m": float(v.mean()), "std_m": float(v.std()),
            "median_m": float(np.median(v)), "p05_m": float(np.percentile(v, 5)),
            "p95_m": float(np.percentile(v, 95)), "rms_m": float(np.sqrt(np.mean(v * v))),
            "histogram": {"edges_m": edges.tolist(), "counts": counts.tolist()}}


def covered(ref_xy: np.ndarray, xy: np.ndarray, *, cell_m: float = 0.1) -> np.ndarray:
    """Which points ``xy`` fall in a ``cell_m`` cell holding a point of ``ref_xy``."""
    keys = cell_keys(np.vstack([ref_xy, xy]), cell_m)  # one numbering for both
    return np.isin(keys[len(ref_xy):], keys[:len(ref_xy)])


def density_per_cm2(xy: np.ndarray, *, box=None, cell_m: float = 0.1) -> dict:
    """Points per cm2 of ``xy`` (n, 2): inside ``box`` (x0, y0, x1, y1), else over the
    ``cell_m`` cells holding a point; with the area it was taken over (m2)."""
    xy = np.asarray(xy, dtype=np.float64)
    if box is not None:
        x0, y0, x1, y1 = box
        if x1 <= x0 or y1 <= y0:
            raise InputError(f"the area {box} is empty; give x0,y0,x1,y1 with x1 > x0, y1 > y0")
        inside = (xy[:, 0] >= x0) & (xy[:, 0] < x1) & (xy[:, 1] >= y0) & (xy[:, 1] < y1)
        n, area = int(inside.sum()), (x1 - x0) * (y1 - y0)
    else:
        n, area = len(xy), len(np.unique(cell_keys(xy, cell_m))) * cell_m * cell_m
    return {"points": n, "area_m2": float(area),
            "points_per_cm2": float(n / (area * 1e4)) if area > 0 else float("nan")}


def read_xyz(path, *, crs=None) -> tuple[np.ndarray, object]:
    """Every point of a cloud file (n, 3, metres) and its CRS."""
    reader = open_cloud(path, crs=crs)
    parts = [np.column_stack([c.x, c.y, c.z]) for c in iter_points(reader)]
    return np.concatenate(parts), reader.info().crs


def compare_clouds(a_path, b_path, out_dir, *, register: bool = True,
                   max_points: int = 50_000, area=None, k: int = 6, seed: int = 0,
                   crs=None, overwrite: bool = False) -> dict:
    """Cloud ``a_path`` against reference ``b_path``: ICP (unless ``register`` is False),
    distances of every point of A to B, and both densities (over ``area``, x0 y0 x1 y1 in
    the clouds' CRS, else over the cells each covers). Writes ``compare_clouds.json`` and
    ``distance_histogram.csv`` into ``out_dir``; returns the summary."""


    out_dir = check_output(out_dir, overwrite=overwrite, inputs=(a_path, b_path))
    a, crs_a = read_xyz(a_path, crs=crs)
    b, crs_b = read_xyz(b_path, crs=crs)
    if crs_a is not None and crs_b is not None and not crs_a.equals(crs_b):
        raise InputError(f"{a_path}: its CRS ({crs_a.name}) is not {b_path}'s ({crs_b.name}); "
                         "reproject one of them first")
    origin = np.floor(b.min(axis=0))
    a0, b0 = a - origin, b - origin
    a_given = a0  # the densities are the clouds' own, before any registration
    lo, hi = np.maximum(a0.min(axis=0), b0.min(axis=0)), np.minimum(a0.max(axis=0),
                                                                    b0.max(axis=0))
    if np.any(hi[:2] <= lo[:2]):
        raise InputError(f"{a_path} and {b_path} do not overlap in plan; check that both are "
                         "of the same place and in the same CRS")
    tree = cKDTree(b0)
    result = {"a": str(a_path), "b": str(b_path), "points_a": len(a), "points_b": len(b),
              "parameters": {"register": register, "max_points": max_points, "k": k,
                             "seed": seed, "area": list(area) if area is not None else None}}
    if register:
        fit = icp(a0, b0, max_points=max_points, seed=seed, tree=tree)
        t = fit.transform
        a0 = a0 @ t[:3, :3].T + t[:3, 3]
        result["icp"] = {"iterations": fit.iterations, "converged": fit.converged,
                         "rms_m": fit.rms_m, "pairs": fit.pairs,
                         "shift_m": fit.shift_m.tolist(), "rotation_deg": fit.rotation_deg,
                         "transform": t.tolist()}
    # A's points over ground B covers (its 10 cm cells): beyond B's edges or holes a
    # distance measures the gap, not the clouds' agreement
    inside = covered(b0[:, :2], a0[:, :2])
    if not inside.any():
        raise InputError(f"{a_path}: none of its points lies over ground {b_path} covers; "
                         "check that both are of the same place and in the same CRS")
    result["points_a_outside_b"] = int((~inside).sum())
    d = distances(a0[inside], b0, k=k, tree=tree)
    result["c2c"] = summary(d["c2c_m"])
    result["c2plane"] = summary(d["c2plane_m"])
    box = None if area is None else (area[0] - origin[0], area[1] - origin[1],
                                     area[2] - origin[0], area[3] - origin[1])
    result["density_a"] = density_per_cm2(a_given[:, :2], box=box)
    result["density_b"] = density_per_cm2(b0[:, :2], box=box)
    result["density_ratio"] = result["density_a"]["points_per_cm2"] / \
        result["density_b"]["points_per_cm2"] if result["density_b"]["points_per_cm2"] else None
    with atomic_dir(out_dir, overwrite=overwrite) as tmp:
        (Path(tmp) / "compare_clouds.json").write_text(json.dumps(result, indent=2),
                                                        encoding="utf-8")
        with open(Path(tmp) / "distance_histogram.csv", "w", encoding="utf-8") as fh:
            fh.write("measure,lower_m,upper_m,points\n")
            for name in ("c2c", "c2plane"):
                h = result[name]["histogram"]
                for e0, e1, c in zip(h["edges_m"][:-1], h["edges_m"][1:], h["counts"]):
                    fh.write(f"{name},{e0:.6f},{e1:.6f},{c}\n")
    return result
