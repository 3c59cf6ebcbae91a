# SPDX-License-Identifier: BSD-3-Clause
"""What both plane-sweep backends (numba: :mod:`roadmetry.photo.mvs`, torch:
:mod:`roadmetry.photo.mvs_torch`) share: the winning surface of each pixel."""

from __future__ import annotations

import numpy as np


def winner(best, best_k, minus, plus, deltas, base, vi):
    """(z, confidence, sharpness, texture) from the best score per pixel, its surface
    and the scores either side of it: the parabola's vertex between surfaces, winners on
    the band's edge rejected."""
    n = len(deltas)
    step = float(deltas[1] - deltas[0])
    edge = (best_k <= 0) | (best_k >= n - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        den = minus - 2 * best + plus
        off = np.where(np.isfinite(den) & (den < 0), 0.5 * (minus - plus) / den, 0.0)
    off = np.clip(off, -0.5, 0.5)
    delta = deltas[0] + (best_k + off) * step
    z = base + delta
    z = np.where(edge, np.nan, z)
    conf = np.where(edge, 0.0, best)
    with np.errstate(invalid="ignore"):
        sharp = np.where(np.isfinite(den) & ~edge, -den / step ** 2, 0.0)
    # the texture of each pixel's window: the standard deviation of its grey levels
    return z, conf, sharp, np.sqrt(np.clip(vi, 0, None))
