# SPDX-License-Identifier: BSD-3-Clause
"""The classical crack detector: dark thin lines of a pavement image.

A crack is a line darker than the surface on *both* sides and at most a centimetre wide.
The detector follows that definition step by step:

1. the black top-hat (a grey closing, wider than the widest crack, minus the image),
   relative to the closing: what is darker than its surroundings and narrow, as a share
   of the local brightness, so that a shadow's or a stain's broad darkening and every step
   edge (a marking's, a patch's, a shadow's border) give nothing;
2. a line measure on it: the Hessian's eigenvalues over the scales of crack widths
   (Frangi's vesselness for bright lines on the top-hat): lines, not grains or pits;
3. the response in units of its own robust spread (the texture's), squashed to a
   probability;
4. the mask: hysteresis between two levels, then the pieces shorter than
   ``min_length_m`` dropped, and the long straight even lines (sawn joints) dropped.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from roadmetry.errors import InputError


def _hessian_lines(img: np.ndarray, sigma: float, c: float, beta: float = 0.5):
    """Frangi's line measure for bright lines at scale ``sigma`` (px), scale-normalised,
    ``c`` the structure's strength at which it is half on."""
    hxx = ndimage.gaussian_filter(img, sigma, order=(0, 2)) * sigma ** 2
    hyy = ndimage.gaussian_filter(img, sigma, order=(2, 0)) * sigma ** 2
    hxy = ndimage.gaussian_filter(img, sigma, order=(1, 1)) * sigma ** 2
    tmp = np.sqrt((hxx - hyy) ** 2 + 4 * hxy ** 2)
    l1 = 0.5 * (hxx + hyy + tmp)
    l2 = 0.5 * (hxx + hyy - tmp)
    # |l_big| >= |l_small|
    big = np.where(np.abs(l1) > np.abs(l2), l1, l2)
    small = np.where(np.abs(l1) > np.abs(l2), l2, l1)
    rb = np.abs(small) / (np.abs(big) + 1e-12)
    s = np.hypot(big, small)
    v = np.exp(-rb ** 2 / (2 * beta ** 2)) * (1 - np.exp(-s ** 2 / (2 * c ** 2)))
    v[big > 0] = 0.0  # a bright line has a negative second derivative across it
    return v


def crack_probability(image: np.ndarray, *, gsd_m: float, max_width_mm: float = 10.0,
                      min_width_mm: float = 1.0, spread: float = 4.0) -> np.ndarray:
    """Per pixel, the probability of a crack (0-1) in a grey pavement image (any scale:
    the response is relative to the local brightness) of ``gsd_m`` per pixel."""
    img = np.asarray(image, dtype=np.float64)
    if img.ndim != 2:
        raise InputError("crack detection: give a single-band (grey) image")
    if not np.isfinite(img).any():
        raise InputError("crack detection: the image has no valid pixels")
    img = np.where(np.isfinite(img), img, np.nanmedian(img))
    px_mm = gsd_m * 1000
    rel = relative_tophat(img, gsd_m=gsd_m, max_width_mm=max_width_mm)
    sigmas = np.unique(np.clip(np.geomspace(max(min_width_mm, px_mm) / px_mm / 2,
                                            max_width_mm / px_mm / 2, 4), 0.7, None))
    resp = np.zeros_like(img)
    for sg in sigmas:
        resp = np.maximum(resp, _hessian_lines(rel, float(sg), c=0.02))
    line = resp * rel
    med = np.median(line)
    mad = 1.4826 * np.median(np.abs(line - med)) + 1e-9
    z = (line - med) / mad
    return (1 / (1 + np.exp(-(z - 2 * spread) / spread))).astype(np.float32)


def relative_tophat(img: np.ndarray, *, gsd_m: float, max_width_mm: float = 10.0,
                    eps: float = 1e-6) -> np.ndarray:
    """The black top-hat relative to the closing (a disk half again as wide as the widest
    crack): what is darker than its surroundings and narrow, as a share of the local
    brightness (in the image's dtype)."""
    k = max(3, int(np.ceil(1.5 * max_width_mm / (gsd_m * 1000))) | 1)
    r = k // 2
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    closed = ndimage.grey_closing(img, footprint=x ** 2 + y ** 2 <= r ** 2 + 0.5)
    return (closed - img) / (closed + eps)


def crack_mask(prob: np.ndarray, *, gsd_m: float, high: float = 0.8, low: float = 0.5,
               min_length_m: float = 0.03, joint_length_m: float = 0.5,
               joint_straightness_px: float = 1.5) -> np.ndarray:
    """The crack pixels of a probability map: hysteresis (``high`` seeds, grown through
    ``low``), pieces shorter than ``min_length_m`` dropped, and straight pieces longer than
    ``joint_length_m`` whose pixels stay within ``joint_straightness_px`` of their line
    (sawn joints, not cracks) dropped."""
    weak = prob >= low
    labels, n = ndimage.label(weak, structure=np.ones((3, 3)))
    if n == 0:
        return np.zeros_like(weak)
    strong = np.zeros(n + 1, bool)
    strong[np.unique(labels[prob >= high])] = True
    strong[0] = False
    keep = strong.copy()
    objs = ndimage.find_objects(labels)
    for i, sl in enumerate(objs, start=1):
        if not keep[i] or sl is None:
            continue
        rr, cc = np.nonzero(labels[sl] == i)
        pts = np.column_stack([rr, cc]).astype(float)
        if len(pts) < 3:
            keep[i] = False
            continue
        centred = pts - pts.mean(axis=0)
        _, sv, vt = np.linalg.svd(centred, full_matrices=False)
        along = centred @ vt[0]
        length_px = np.ptp(along)
        across = np.abs(centred @ vt[1])
        if length_px * gsd_m < min_length_m:
            keep[i] = False
        elif length_px * gsd_m >= joint_length_m and \
                np.percentile(across, 95) <= joint_straightness_px + 0.5 * _width_px(
                    len(pts), length_px):
            keep[i] = False
    return keep[labels]


def _width_px(n_pixels: int, length_px: float) -> float:
    return n_pixels / max(length_px, 1.0)
