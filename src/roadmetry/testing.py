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


def arc_chain(radius_m: float, angle_rad: float, count: int):
    """``count`` arcs of one radius turning left, right, left, ..., joined tangentially.

    Starts at the origin heading east. Returns ``(poses_fn, point_fn, length_m)``:
    ``poses_fn(spacing)`` gives poses along the curve; ``point_fn(u, offset)`` gives
    the world points at arc length ``u`` and signed offset (left +), whose true road
    coordinates are therefore (u, offset).
    """
    starts, headings, signs = [np.zeros(2)], [0.0], []
    for k in range(count):
        sign = 1.0 if k % 2 == 0 else -1.0
        h = headings[-1]
        centre = starts[-1] + sign * radius_m * np.array([-np.sin(h), np.cos(h)])
        h_end = h + sign * angle_rad
        starts.append(centre - sign * radius_m * np.array([-np.sin(h_end), np.cos(h_end)]))
        headings.append(h_end)
        signs.append(sign)
    starts, headings, signs = np.array(starts), np.array(headings), np.array(signs)
    arc = radius_m * angle_rad
    length = arc * count

    def point(u, offset):
        u = np.asarray(u, dtype=float)
        offset = np.asarray(offset, dtype=float)
        k = np.clip((u // arc).astype(int), 0, count - 1)
        sign = signs[k]
        h0 = headings[k]
        centre = starts[k] + (sign * radius_m)[..., None] * np.column_stack(
            [-np.sin(h0), np.cos(h0)])
        h = h0 + sign * (u - k * arc) / radius_m
        normal = np.column_stack([-np.sin(h), np.cos(h)])
        return centre - (sign * radius_m)[:, None] * normal + offset[:, None] * normal

    def poses(spacing):
        u = np.arange(0.0, length + 1e-9, spacing)
        return point(u, np.zeros_like(u))

    return poses, point, length


def s_curve(radius_m: float, angle_rad: float):
    """Two arcs of equal radius, left then right: :func:`arc_chain` with two arcs."""
    return arc_chain(radius_m, angle_rad, 2)


def quarter_car_sinusoid_iri(wavelength_m: float, amplitude_m: float, *, base_m: float = 0.25,
                             k1: float = 653.0, k2: float = 63.3, c: float = 6.0,
                             mu: float = 0.15, speed_kmh: float = 80.0) -> float:
    """Steady-state IRI (m/km) of a sinusoidal profile from the quarter car's transfer
    function (independent of the discrete simulation in :mod:`roadmetry.measures.iri`).

    Relative displacement D of the masses for a profile Y e^{iwt}: from
    (-w^2 + icw + k2) Zs = (k2 + icw) Zu and (-mu w^2 + icw + k1 + k2) Zu -
    (k2 + icw) Zs = k1 Y. The suspension's rectified slope is |w D| / v, whose mean over a
    period is 2/pi of its amplitude; a moving average of base B scales the input by
    sin(x)/x, x = pi B / L.
    """
    v = speed_kmh / 3.6
    w = 2 * np.pi * v / wavelength_m
    g = (k2 + 1j * c * w) / (-w ** 2 + 1j * c * w + k2)  # Zs / Zu
    zu = k1 / (-mu * w ** 2 + 1j * c * w + k1 + k2 - (k2 + 1j * c * w) * g)
    d = (g - 1) * zu
    x = np.pi * base_m / wavelength_m
    gain = np.sin(x) / x if base_m > 0 else 1.0
    return float(1000 * (2 / np.pi) * w * abs(d) / v * amplitude_m * gain)
