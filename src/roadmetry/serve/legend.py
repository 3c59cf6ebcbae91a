# SPDX-License-Identifier: BSD-3-Clause
"""The map's colour classes per measure, in the report's condition colours.

>>> c = classes(MapConfig())
>>> c["mci"]["breaks"], c["mci"]["labels"][0]
([3.0, 4.0, 5.0], 'repair urgently')
>>> [round(b, 1) for b in c["rut_max_mm"]["breaks"]]
[24.0, 31.2, 38.9]
"""

from __future__ import annotations

from roadmetry.condition.classes import CONDITIONS
from roadmetry.config import MapConfig
from roadmetry.measures.mci import GOOD, REPAIR, URGENT

#: The four condition colours, worst first, and the no-value grey.
_WORST_FIRST = [f"rgb({c})" for _, _, c in CONDITIONS[3::-1]]
NO_VALUE = f"rgb({CONDITIONS[-1][2]})"


def rut_at_mci2(level: float) -> float:
    """The rut depth (mm) at which MCI2 = 10 - 0.54 D^0.7 falls to ``level``."""
    return ((10.0 - level) / 0.54) ** (1 / 0.7)


def _colours(n_classes: int) -> list[str]:
    """``n_classes`` condition colours from good to worst (two classes: good and worst;
    three: good, repair, worst)."""
    good_first = _WORST_FIRST[::-1]
    pick = {1: [0], 2: [0, 3], 3: [0, 2, 3], 4: [0, 1, 2, 3]}.get(n_classes)
    if pick is None:
        return [good_first[min(3, round(3 * k / (n_classes - 1)))] for k in range(n_classes)]
    return [good_first[k] for k in pick]


def _classes(breaks, unit: str, *, low_is_worse: bool = False, labels=None) -> dict:
    breaks = sorted(float(b) for b in breaks)
    n = len(breaks) + 1
    colours = _colours(n)
    if low_is_worse:
        colours = colours[::-1]
    if labels is None:
        edges = [f"{b:.3g}" for b in breaks]
        labels = ([f"< {edges[0]} {unit}".strip()] +
                  [f"{a}-{b} {unit}".strip() for a, b in zip(edges, edges[1:])] +
                  [f">= {edges[-1]} {unit}".strip()]) if breaks else [unit]
    return {"breaks": breaks, "colors": colours, "labels": labels, "unit": unit,
            "low_is_worse": low_is_worse, "no_value": NO_VALUE}


def classes(cfg: MapConfig) -> dict:
    """measure -> breaks (ascending), colours and labels of its classes (lowest value
    first), unit, whether low is worse."""
    rut = cfg.rut_breaks_mm or [rut_at_mci2(m) for m in (GOOD, REPAIR, URGENT)]
    mci_labels = ["repair urgently", "repair", "watch", "good"] \
        if list(cfg.mci_breaks) == [URGENT, REPAIR, GOOD] else None
    iri = cfg.iri_breaks_m_per_km
    return {
        "rut_max_mm": _classes(rut, "mm"),
        "mri_m_per_km": _classes(iri, "m/km"),
        "iri_right_m_per_km": _classes(iri, "m/km"),
        "iri_left_m_per_km": _classes(iri, "m/km"),
        "mci": _classes(cfg.mci_breaks, "", low_is_worse=True, labels=mci_labels),
        "distress_level_pct": _classes(cfg.distress_breaks_pct, "%"),
        "deformation_area_pct": _classes(cfg.distress_breaks_pct, "%"),
        "crack_ratio_pct": _classes(cfg.distress_breaks_pct, "%"),
        "rut_max_mm_per_year": _classes(cfg.rut_rate_breaks_mm_per_year, "mm/year"),
        "mri_m_per_km_per_year": _classes(cfg.iri_rate_breaks_m_per_km_per_year,
                                          "m/km/year"),
    }
