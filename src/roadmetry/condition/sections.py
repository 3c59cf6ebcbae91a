# SPDX-License-Identifier: BSD-3-Clause
"""Measures per lane section, their ranks and quality flags.

Per lane and section (default 10 m and 100 m):

* rut depth of the right and left wheel paths and the lane's maximum, by the chosen
  method, on the section's transverse profile (:mod:`roadmetry.measures.profiles`), and its
  uncertainty: the standard deviation of the per-pass depths over the square root of
  the number of passes (NaN with one pass);
* IRI of both wheel paths (m/km) and MRI, with the valid length (:mod:`roadmetry.measures.iri`);
* cross slope (%) by least squares over the lane's absolute heights;
* deformation: the share of the lane's cells beyond the deviation threshold; the SfM
  study's eqs. 3-5: dH = the sum of the individual deformations (the absolute
  deviations of the deformed cells) over the number of cells of the surface,
  dv = dH x area, and the level of distress = dv / (area x 0.1 m) x 100 %, which is
  dH / 0.1 m (the reading of eq. 5 that reproduces the study's Table 5);
* MCI from the rut depth, the flatness sigma of the wheel paths' profiles and a crack
  ratio of 0 (unless given);
* point density and passes seen; flags; and, per measure, the section's rank (1: the
  worst) among the sections of the same length.

Flags (``;``-separated): ``low_density`` (fewer points per m2 than the setting),
``few_passes`` (one pass only where the survey had several), ``lanes_assumed`` (no
markings found; fixed or default lane edges), ``object_on_road`` (cells standing more
than ``object_height_m`` above the reference: a vehicle or an object the ground filter
left; the car-roof study's failure case), ``passes_disagree`` (per-pass rut depths
spread more than the setting), ``no_profile`` (too few heights for a rut depth).
"""

from __future__ import annotations

import numpy as np

#: Depth that a 100 % level of distress stands for (SfM study, Table 5), m.
DISTRESS_DEPTH_M = 0.1

COLUMNS = ("section_m", "lane", "t_right_m", "t_left_m", "s_start_m", "s_end_m",
           "rut_right_mm", "rut_left_mm", "rut_max_mm", "rut_uncertainty_mm", "rut_passes",
           "iri_right_m_per_km", "iri_left_m_per_km", "mri_m_per_km", "iri_valid_m",
           "iri_noise_right_m_per_km", "iri_noise_left_m_per_km",
           "cross_slope_pct", "deformation_area_pct", "dh_mm", "dv_m3", "distress_level_pct",
           "flatness_sigma_mm", "mci", "points_per_m2", "passes", "flags")
#: Measures ranked (1: the worst: the largest, or for the MCI the smallest).
RANKED = ("rut_max_mm", "mri_m_per_km", "deformation_area_pct", "distress_level_pct", "mci")


def distress_level_pct(dv_m3: float, area_m2: float) -> float:
    """SfM study eq. 5 as its Table 5 reads: dv / (area x 0.1 m) x 100 %."""
    return float(100.0 * dv_m3 / (area_m2 * DISTRESS_DEPTH_M))


def dh_m(dev, threshold_m: float) -> float:
    """SfM study eq. 3: the deformed cells' absolute deviations summed, over all cells."""
    d = np.abs(dev[np.isfinite(dev)])
    if d.size == 0:
        return float("nan")
    return float(d[d >= threshold_m].sum() / d.size)


def rank(values, *, worst: str = "max") -> np.ndarray:
    """Rank 1 for the worst value (``max``: largest; ``min``: smallest); NaN last."""
    v = np.asarray(values, dtype=float)
    key = np.where(np.isfinite(v), -v if worst == "max" else v, np.inf)
    order = np.argsort(key, kind="stable")
    out = np.empty(len(v), dtype=np.int64)
    out[order] = np.arange(1, len(v) + 1)
    return out
