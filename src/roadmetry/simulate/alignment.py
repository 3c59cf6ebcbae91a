# SPDX-License-Identifier: BSD-3-Clause
"""Horizontal alignment: straights, circular arcs and clothoids, joined tangentially.

Each element has a length and the curvature at its start and end (1/R, left turns
positive); along a clothoid the curvature changes linearly with station, along an
arc it is constant, along a straight it is zero. The heading is the integral of the
curvature and the position the integral of the heading, evaluated exactly for
arcs and straights and by Gauss-Legendre quadrature (to well below a micrometre)
for clothoids.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roadmetry.errors import ConfigError


@dataclass(frozen=True)
class Element:
    """One piece of alignment: ``length_m`` and curvature from ``k0`` to ``k1`` (1/m)."""

    length_m: float
    k0: float = 0.0
    k1: float = 0.0


def straight(length_m: float) -> Element:
    return Element(length_m, 0.0, 0.0)


def arc(length_m: float, radius_m: float) -> Element:
    """A circular arc; a negative radius turns right."""
    return Element(length_m, 1.0 / radius_m, 1.0 / radius_m)


def clothoid(length_m: float, k0: float, k1: float) -> Element:
    """A transition whose curvature goes linearly from ``k0`` to ``k1``."""
    return Element(length_m, k0, k1)


class Alignment:
    """Elements laid end to end from ``start`` heading ``heading_rad``.

    >>> a = Alignment([straight(10.0), arc(np.pi * 5, 10.0)])
    >>> x, y, h = a.point(np.array([10.0, 10.0 + np.pi * 5]))
    >>> np.round(x, 9).tolist(), np.round(y, 9).tolist(), np.round(h, 9).tolist()
    ([10.0, 20.0], [0.0, 10.0], [0.0, 1.570796327])
    """

    def __init__(self, elements, *, start=(0.0, 0.0), heading_rad: float = 0.0):
        self.elements = list(elements)
        if not self.elements or any(e.length_m <= 0 for e in self.elements):
            raise ConfigError("an alignment needs elements of positive length")
        self.starts_m = np.concatenate([[0.0], np.cumsum([e.length_m for e in self.elements])])
        self.length_m = float(self.starts_m[-1])
        # position and heading at the start of each element
        self._x0 = [np.asarray(start, dtype=float)]
        self._h0 = [float(heading_rad)]
        for e in self.elements:
            x, y, h = self._within(e, self._x0[-1], self._h0[-1], np.array([e.length_m]))
            self._x0.append(np.array([x[0], y[0]]))
            self._h0.append(float(h[0]))

    @staticmethod
    def _within(e: Element, p0, h0, u):
        """Position and heading at distance u into element e."""
        dk = (e.k1 - e.k0) / e.length_m
        heading = h0 + e.k0 * u + 0.5 * dk * u ** 2
        if dk == 0.0 and e.k0 == 0.0:
            return p0[0] + u * np.cos(h0), p0[1] + u * np.sin(h0), heading
        if dk == 0.0:
            r = 1.0 / e.k0
            return (p0[0] + r * (np.sin(heading) - np.sin(h0)),
                    p0[1] - r * (np.cos(heading) - np.cos(h0)), heading)
        # clothoid: integrate cos and sin of the heading by 24-point Gauss-Legendre per 10 m
        nodes, weights = np.polynomial.legendre.leggauss(24)
        pieces = max(1, int(np.ceil(e.length_m / 10.0)))
        x = np.full(len(u), p0[0])
        y = np.full(len(u), p0[1])
        for j in range(pieces):
            a = u * j / pieces
            b = u * (j + 1) / pieces
            mid, half = 0.5 * (a + b), 0.5 * (b - a)
            v = mid[:, None] + half[:, None] * nodes[None, :]
            hv = h0 + e.k0 * v + 0.5 * dk * v ** 2
            x += half * (weights * np.cos(hv)).sum(axis=1)
            y += half * (weights * np.sin(hv)).sum(axis=1)
        return x, y, heading

    def point(self, s):
        """Map position (x, y) and heading (rad) at stations ``s`` (clipped to the road)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length_m)
        idx = np.clip(np.searchsorted(self.starts_m, s, side="right") - 1, 0,
                      len(self.elements) - 1)
        x = np.empty_like(s)
        y = np.empty_like(s)
        h = np.empty_like(s)
        for k in np.unique(idx):
            sel = idx == k
            x[sel], y[sel], h[sel] = self._within(self.elements[k], self._x0[k], self._h0[k],
                                                  s[sel] - self.starts_m[k])
        return x, y, h

    def curvature(self, s):
        """Curvature (1/m, left positive) at stations ``s``."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length_m)
        idx = np.clip(np.searchsorted(self.starts_m, s, side="right") - 1, 0,
                      len(self.elements) - 1)
        k0 = np.array([e.k0 for e in self.elements])[idx]
        k1 = np.array([e.k1 for e in self.elements])[idx]
        length = np.array([e.length_m for e in self.elements])[idx]
        return k0 + (k1 - k0) * (s - self.starts_m[idx]) / length

    def to_world(self, s, t):
        """World (x, y) of road-frame points (station s, offset t left positive)."""
        x, y, h = self.point(s)
        t = np.asarray(t, dtype=float)
        return x - t * np.sin(h), y + t * np.cos(h)
