# SPDX-License-Identifier: BSD-3-Clause
"""Domain assertions and analytic road geometries for tests."""

from __future__ import annotations

import numpy as np


def assert_within_mm(actual, expected, tol_mm: float, what: str = "value") -> None:
    """Every ``actual`` within ``tol_mm`` millimetres of ``expected`` (NaN fails)."""
    err = np.abs(np.asarray(actual, dtype=float) - np.asarray(expected, dtype=float)) * 1000.0
    if not np.all(np.isfinite(err)):
        raise AssertionError(f"{what}: {int((~np.isfinite(err)).sum())} NaN value(s)")
    worst = float(err.max()) if err.size else 0.0
    if worst > tol_mm:
        raise AssertionError(f"{what}: worst error {worst:.3f} mm exceeds {tol_mm} mm")


def arc_path(radius_m: float, angle_rad: float, spacing_m: float, *, centre=(0.0, 0.0)):
    """Poses every ``spacing_m`` along a counter-clockwise arc starting at angle 0."""
    th = np.arange(0.0, angle_rad + 1e-12, spacing_m / radius_m)
    return np.column_stack([centre[0] + radius_m * np.cos(th), centre[1] + radius_m * np.sin(th)])


def s_curve(radius_m: float, angle_rad: float):
    """Two arcs of equal radius, left then right, joined tangentially.

    Returns ``(pose_fn, truth_fn)``: ``pose_fn(spacing)`` gives poses along the
    curve; ``truth_fn(u, offset)`` gives world points at arc length ``u`` and
    signed offset (left +) together with their true (s, t).
    """
    c1 = np.array([0.0, radius_m])  # first arc turns left around c1, starting at the origin
    end1 = c1 + radius_m * np.array([np.sin(angle_rad), -np.cos(angle_rad)])
    c2 = 2 * end1 - c1  # second arc turns right around c2
    length = 2 * radius_m * angle_rad

    def point(u, offset):
        u = np.asarray(u, dtype=float)
        offset = np.asarray(offset, dtype=float)
        first = u <= radius_m * angle_rad
        a1 = u / radius_m
        p1 = c1 + (radius_m - offset)[:, None] * np.column_stack([np.sin(a1), -np.cos(a1)])
        a2 = (u - radius_m * angle_rad) / radius_m
        # on the second arc the direction from c2 to the curve starts at -(end1 - c1)
        phi = angle_rad - a2
        p2 = c2 + (radius_m + offset)[:, None] * np.column_stack([-np.sin(phi), np.cos(phi)])
        return np.where(first[:, None], p1, p2)

    def poses(spacing):
        u = np.arange(0.0, length + 1e-9, spacing)
        return point(u, np.zeros_like(u))

    return poses, point, length
