# SPDX-License-Identifier: BSD-3-Clause
"""Coordinate reference systems and length units.

Inside roadmetry every length is in metres. A cloud's x and y are its CRS
coordinates times the CRS's horizontal unit factor, z its height times the
vertical unit factor. The factors come, in this order, from the user
(``--units``/``--z-units``), from the CRS (the vertical axis of a compound CRS,
else the horizontal unit, since a projected CRS alone says nothing about
heights and surveys in feet keep their heights in feet), or default to metres.
"""

from __future__ import annotations

from pyproj import CRS
from pyproj.exceptions import CRSError as ProjCRSError

from roadmetry.errors import CRSError

#: Length units by name, in metres.
UNITS_M = {
    "m": 1.0,
    "metre": 1.0,
    "meter": 1.0,
    "mm": 0.001,
    "cm": 0.01,
    "ft": 0.3048,  # international foot
    "foot": 0.3048,
    "us-ft": 1200.0 / 3937.0,  # US survey foot
    "us_survey_foot": 1200.0 / 3937.0,
}


def unit_factor(name: str | float | None) -> float | None:
    """Metres per unit for a unit name (``m``, ``mm``, ``cm``, ``ft``, ``us-ft``) or number.

    >>> unit_factor("us-ft")
    0.3048006096012192
    >>> unit_factor(None) is None
    True
    """
    if name is None:
        return None
    if isinstance(name, (int, float)):
        if name <= 0:
            raise CRSError(f"unit factor {name} must be positive (metres per unit)")
        return float(name)
    key = str(name).strip().lower()
    if key in UNITS_M:
        return UNITS_M[key]
    try:
        return unit_factor(float(key))
    except ValueError:
        raise CRSError(
            f"unknown length unit {name!r}; use one of m, mm, cm, ft, us-ft or metres per unit"
        ) from None


def parse_crs(text):
    """A pyproj CRS from ``EPSG:nnnn``, WKT or a PROJ string; ``None`` passes through."""
    if text is None:
        return None
    if isinstance(text, CRS):
        return text
    try:
        return CRS.from_user_input(text)
    except ProjCRSError as exc:
        raise CRSError(f"cannot read the CRS {text!r} ({exc}); give it as EPSG:nnnn") from None


def crs_units_m(crs) -> tuple[float, float | None]:
    """Horizontal and vertical metres-per-unit of a CRS (vertical ``None`` when it has none).

    A geographic (degrees) CRS is refused: distances along a road need a projected CRS.
    """
    if crs.is_geographic and not crs.is_compound:
        raise CRSError(
            f"the CRS {crs.name!r} is geographic (degrees); reproject the cloud to a projected CRS "
            "in metres or feet, e.g. its UTM zone"
        )
    horizontal = None
    vertical = None
    subs = crs.sub_crs_list if crs.is_compound else [crs]
    for sub in subs:
        for axis in sub.axis_info:
            direction = axis.direction.lower()
            if direction in ("up", "down"):
                vertical = axis.unit_conversion_factor
            elif horizontal is None:
                if sub.is_geographic:
                    raise CRSError(
                        f"the CRS {crs.name!r} has geographic (degree) axes; reproject the cloud "
                        "to a projected CRS"
                    )
                horizontal = axis.unit_conversion_factor
    if horizontal is None:
        raise CRSError(f"the CRS {crs.name!r} has no horizontal axes; give a projected CRS")
    return float(horizontal), (None if vertical is None else float(vertical))


def resolve_units(crs, *, xy_unit_m: float | None = None, z_unit_m: float | None = None):
    """The (xy, z) metres-per-unit factors by the rule in this module's docstring."""
    crs_xy, crs_z = (None, None) if crs is None else crs_units_m(crs)
    xy = xy_unit_m if xy_unit_m is not None else (crs_xy if crs_xy is not None else 1.0)
    if z_unit_m is not None:
        z = z_unit_m
    elif crs_z is not None:
        z = crs_z
    elif xy_unit_m is not None:
        z = xy_unit_m
    else:
        z = crs_xy if crs_xy is not None else 1.0
    return float(xy), float(z)


def horizontal_crs(crs):
    """The horizontal part of a compound CRS (the CRS itself otherwise)."""
    if crs is not None and crs.is_compound:
        return next((c for c in crs.sub_crs_list if not c.is_vertical), crs)
    return crs


def same_crs(a, b) -> bool:
    """True when two CRS share their horizontal system (``None`` matches anything).

    A 2D path in EPSG:28992 matches a cloud in EPSG:7415 (RD New + NAP height).
    """
    if a is None or b is None:
        return True
    if a == b or a.equals(b, ignore_axis_order=True):
        return True
    ha, hb = horizontal_crs(a), horizontal_crs(b)
    return ha == hb or ha.equals(hb, ignore_axis_order=True)


def crs_label(crs) -> str:
    """``EPSG:nnnn`` where one is known, else the CRS name; ``none`` for no CRS."""
    if crs is None:
        return "none"
    epsg = crs.to_epsg(min_confidence=70)
    return f"EPSG:{epsg}" if epsg else crs.name
