# SPDX-License-Identifier: BSD-3-Clause
"""Condition classes of a section from its MCI, with the colours the GeoPackage's style
and the report give them (the rating thresholds of :func:`roadmetry.measures.mci.rating`)."""

from __future__ import annotations

import numpy as np

from roadmetry.measures.mci import rating

#: (class, what it means, RGB colour), the last for a section without an MCI.
CONDITIONS = (("good", "MCI above 5", "26,150,65"), ("watch", "MCI 4 to 5", "166,217,106"),
              ("repair", "MCI 3 to 4", "253,174,97"),
              ("repair urgently", "MCI 3 or less", "215,25,28"),
              ("not measured", "no MCI", "160,160,160"))


def as_float(v) -> float:
    """A value of a table (a number, or its text as a CSV holds it) as a float; NaN for a
    blank or a non-number.

    >>> as_float("4.5"), as_float(""), as_float(None), as_float(3)
    (4.5, nan, nan, 3.0)
    """
    try:
        return float(v)
    except (TypeError, ValueError):
        return np.nan


def condition(mci_value) -> str:
    """A section's condition class (:data:`CONDITIONS`) from its MCI.

    >>> condition("6.2"), condition(3.0), condition("")
    ('good', 'repair urgently', 'not measured')
    """
    v = as_float(mci_value)
    return rating(v) if np.isfinite(v) else "not measured"
