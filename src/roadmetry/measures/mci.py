# SPDX-License-Identifier: BSD-3-Clause
"""MCI, the Japanese Maintenance Control Index of an asphalt pavement section.

The MCI rates a section from 0 to 10 from its crack ratio C (% of the area cracked),
rut depth D (mm; :func:`roadmetry.measures.rutting.mlit_rut`) and flatness sigma (mm;
:func:`roadmetry.measures.ride.flatness_sigma_mm`). It was derived by the Public Works
Research Institute of Japan's Ministry of Construction from engineers' maintenance
judgements (PWRI, 1981, the study of planning pavement maintenance and repair,
"Hosou no iji shuuzen no keikaku ni kansuru chousa kenkyuu"), and is the index
of the Ministry's pavement management, as the prefectures' pavement maintenance
plans restate it (e.g. Ibaraki Prefecture, Hosou iji shuuzen keikaku, 2016).
Four forms, the section's MCI being the smallest of them::

    MCI  = 10 - 1.48 C^0.3 - 0.29 D^0.7 - 0.47 sigma^0.2
    MCI0 = 10 - 1.51 C^0.3 - 0.30 D^0.7
    MCI1 = 10 - 2.23 C^0.3
    MCI2 = 10 - 0.54 D^0.7

Where flatness was not measured, the smallest of MCI0, MCI1 and MCI2 is used.
Usual thresholds: 3 or less, repair urgently; 4 or less, repair; above 5, good;
between, watch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roadmetry.errors import InputError

#: MCI at or below which a section needs repair urgently / needs repair; above GOOD
#: it is in good condition.
URGENT, REPAIR, GOOD = 3.0, 4.0, 5.0


@dataclass(frozen=True)
class Mci:
    """The four forms and the section's MCI (their minimum)."""

    mci_full: float
    mci0: float
    mci1: float
    mci2: float

    @property
    def mci(self) -> float:
        forms = [self.mci0, self.mci1, self.mci2]
        if np.isfinite(self.mci_full):
            forms.append(self.mci_full)
        return float(min(forms))

    @property
    def rating(self) -> str:
        return rating(self.mci)


def mci(crack_pct: float, rut_mm: float, sigma_mm: float | None = None) -> Mci:
    """MCI of a section from crack ratio (%), rut depth (mm) and flatness sigma (mm).

    >>> m = mci(0.0, 0.0, 0.0)
    >>> m.mci, m.rating
    (10.0, 'good')
    >>> round(mci(20.0, 0.0).mci, 3)      # cracking alone: MCI1 = 10 - 2.23 x 20^0.3
    4.522
    """
    values = {"crack ratio": crack_pct, "rut depth": rut_mm}
    if sigma_mm is not None:
        values["flatness sigma"] = sigma_mm
    for name, v in values.items():
        if not np.isfinite(v) or v < 0:
            raise InputError(f"{name} {v!r}: give a value >= 0 (crack ratio in %, rut depth "
                             "and flatness sigma in mm)")
    if crack_pct > 100:
        raise InputError(f"crack ratio {crack_pct!r} %: a ratio of the area lies in 0..100")
    c, d = crack_pct ** 0.3, rut_mm ** 0.7
    full = (10.0 - 1.48 * c - 0.29 * d - 0.47 * sigma_mm ** 0.2) if sigma_mm is not None \
        else np.nan
    return Mci(float(full), 10.0 - 1.51 * c - 0.30 * d, 10.0 - 2.23 * c, 10.0 - 0.54 * d)


def rating(value: float) -> str:
    """``repair urgently`` (<= 3), ``repair`` (<= 4), ``watch`` (<= 5) or ``good``."""
    if value <= URGENT:
        return "repair urgently"
    if value <= REPAIR:
        return "repair"
    if value <= GOOD:
        return "watch"
    return "good"
