# SPDX-License-Identifier: BSD-3-Clause
"""Crack masks scored against the truth, with a tolerance in pixels (the usual measure of
crack detection: a detected pixel within ``tol_px`` of a true crack pixel is right, a
true pixel within ``tol_px`` of a detected one is found).

>>> import numpy as np
>>> truth = np.zeros((20, 20), bool); truth[10, 2:18] = True
>>> found = np.zeros((20, 20), bool); found[11, 2:18] = True
>>> s = pixel_scores(found, truth, tol_px=2)
>>> round(s["f1"], 3), round(pixel_scores(found, truth, tol_px=0)["f1"], 3)
(1.0, 0.0)
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def pixel_scores(found: np.ndarray, truth: np.ndarray, *, tol_px: float = 2.0) -> dict:
    """Precision, recall and F1 of ``found`` against ``truth`` (bool masks) with a
    tolerance of ``tol_px`` (Euclidean)."""
    found = np.asarray(found, bool)
    truth = np.asarray(truth, bool)
    d_truth = ndimage.distance_transform_edt(~truth) if truth.any() else \
        np.full(truth.shape, np.inf)
    d_found = ndimage.distance_transform_edt(~found) if found.any() else \
        np.full(found.shape, np.inf)
    tp_found = int((found & (d_truth <= tol_px)).sum())
    tp_truth = int((truth & (d_found <= tol_px)).sum())
    precision = tp_found / found.sum() if found.any() else 1.0
    recall = tp_truth / truth.sum() if truth.any() else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return {"precision": float(precision), "recall": float(recall), "f1": float(f1),
            "found_px": int(found.sum()), "truth_px": int(truth.sum())}


def false_area_pct(found: np.ndarray, truth: np.ndarray, sound: np.ndarray, *,
                   tol_px: float = 2.0) -> float:
    """The share (%) of the sound pavement ``sound`` (bool) reported cracked: detected
    pixels farther than ``tol_px`` from any true crack."""
    d_truth = ndimage.distance_transform_edt(~np.asarray(truth, bool)) if truth.any() else \
        np.full(truth.shape, np.inf)
    wrong = np.asarray(found, bool) & (d_truth > tol_px) & np.asarray(sound, bool)
    return float(100.0 * wrong.sum() / max(int(np.asarray(sound, bool).sum()), 1))
