# SPDX-License-Identifier: BSD-3-Clause
"""What a drone writes into its images' EXIF: the camera (make, model, focal length), and
the image's GPS position.

The focal length in pixels is ``FocalLength`` (mm) times ``FocalPlaneXResolution`` (pixels
per ``FocalPlaneResolutionUnit`` on the sensor), or, lacking those, the 35 mm equivalent
``FocalLengthIn35mmFilm`` scaled by the image's diagonal over the 43.27 mm of a 36 x 24 mm
frame (CIPA DC-008's definition). It is the lens's nominal value: a calibrated one
(``--focal-px``) is better where there is one.

GPS positions (``GPSLatitude``, ``GPSLongitude`` as degrees, minutes, seconds with their
hemisphere; ``GPSAltitude`` in metres, below sea level where ``GPSAltitudeRef`` is 1) go
into the survey's CRS by pyproj, the altitude taken as that CRS's height (a drone's
altitude is often metres off: the ground control, not the GPS, fixes the heights).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pyproj import CRS, Transformer
from pyproj.aoi import AreaOfInterest
from pyproj.database import query_utm_crs_info

from roadmetry.errors import ConfigError, CRSError, InputError
from roadmetry.io.crs import parse_crs

# EXIF tag numbers (CIPA DC-008)
MAKE, MODEL = 0x010F, 0x0110
EXIF_IFD, GPS_IFD = 0x8769, 0x8825
FOCAL_LENGTH, FOCAL_35MM = 0x920A, 0xA405
FOCAL_PLANE_X_RES, FOCAL_PLANE_UNIT = 0xA20E, 0xA210
GPS_LAT_REF, GPS_LAT, GPS_LON_REF, GPS_LON, GPS_ALT_REF, GPS_ALT = 1, 2, 3, 4, 5, 6
#: millimetres per FocalPlaneResolutionUnit (2 inch, 3 cm, 4 mm, 5 um)
_UNIT_MM = {1: 25.4, 2: 25.4, 3: 10.0, 4: 1.0, 5: 1e-3}
_DIAGONAL_35MM = float(np.hypot(36.0, 24.0))


@dataclass(frozen=True)
class ImageExif:
    """An image's camera and GPS as its EXIF gives them (None where absent)."""

    name: str
    width: int
    height: int
    make: str | None = None
    model: str | None = None
    focal_mm: float | None = None
    focal_35mm: float | None = None
    plane_px_per_mm: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_m: float | None = None

    def focal_px(self) -> float | None:
        """The focal length in pixels (see the module docstring), or None."""
        if self.focal_mm and self.plane_px_per_mm:
            return self.focal_mm * self.plane_px_per_mm
        if self.focal_35mm:
            return self.focal_35mm * float(np.hypot(self.width, self.height)) / _DIAGONAL_35MM
        return None

    def camera(self) -> tuple:
        """What one camera has in common across its images."""
        return (self.make, self.model, self.focal_mm, self.width, self.height)

    @property
    def has_gps(self) -> bool:
        return self.lat_deg is not None and self.lon_deg is not None


def _number(v) -> float | None:
    try:
        return float(v)
    except (TypeError, ValueError, ZeroDivisionError):
        return None


def _text(v) -> str | None:
    if isinstance(v, bytes):
        v = v.decode("ascii", "ignore")
    v = str(v).strip("\x00 ") if v is not None else ""
    return v or None


def _degrees(dms, ref) -> float | None:
    try:
        d, m, s = (float(x) for x in dms)
    except (TypeError, ValueError, ZeroDivisionError):
        return None
    sign = -1.0 if _text(ref) in ("S", "W") else 1.0
    return sign * (d + m / 60.0 + s / 3600.0)


def read_exif(path: Path) -> ImageExif:
    """The EXIF of one image (JPEG, TIFF or PNG)."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    try:
        with Image.open(path) as im:
            width, height = im.size
            ex = im.getexif()
    except (OSError, UnidentifiedImageError) as e:
        raise InputError(f"{path}: cannot read the image ({e}); replace or remove it") \
            from None
    sub = ex.get_ifd(EXIF_IFD)
    gps = ex.get_ifd(GPS_IFD)
    unit = _UNIT_MM.get(int(sub.get(FOCAL_PLANE_UNIT, 2) or 2))
    res = _number(sub.get(FOCAL_PLANE_X_RES))
    alt = _number(gps.get(GPS_ALT))
    ref = gps.get(GPS_ALT_REF, 0)
    if isinstance(ref, bytes):
        ref = ref[0] if ref else 0
    if alt is not None and int(ref or 0) == 1:
        alt = -alt
    lat = _degrees(gps.get(GPS_LAT), gps.get(GPS_LAT_REF)) if GPS_LAT in gps else None
    lon = _degrees(gps.get(GPS_LON), gps.get(GPS_LON_REF)) if GPS_LON in gps else None
    return ImageExif(path.name, int(width), int(height), _text(ex.get(MAKE)),
                     _text(ex.get(MODEL)), _number(sub.get(FOCAL_LENGTH)) or None,
                     _number(sub.get(FOCAL_35MM)) or None,
                     res / unit if res and unit else None, lat, lon, alt)


def exif_of(camera_make: str, camera_model: str, focal_mm: float, pixel_mm: float,
            lat_deg: float, lon_deg: float, alt_m: float):
    """A ``PIL.Image.Exif`` with a camera and a GPS position, as a drone writes them
    (for rendered surveys)."""
    from PIL import Image

    def dms(deg):
        a = abs(deg)
        d = int(a)
        m = int((a - d) * 60)
        return (float(d), float(m), round((a - d - m / 60.0) * 3600.0, 6))

    ex = Image.Exif()
    ex[MAKE] = camera_make
    ex[MODEL] = camera_model
    ex[EXIF_IFD] = {FOCAL_LENGTH: float(focal_mm), FOCAL_PLANE_X_RES: 1.0 / pixel_mm,
                    FOCAL_PLANE_UNIT: 4}
    ex[GPS_IFD] = {GPS_LAT_REF: "N" if lat_deg >= 0 else "S", GPS_LAT: dms(lat_deg),
                   GPS_LON_REF: "E" if lon_deg >= 0 else "W", GPS_LON: dms(lon_deg),
                   GPS_ALT_REF: 0 if alt_m >= 0 else 1, GPS_ALT: round(abs(alt_m), 3)}
    return ex


def one_camera(exifs: list[ImageExif], files) -> None:
    """Refuse images of more than one camera (make, model, focal length, size)."""
    first = exifs[0].camera()
    for e, f in zip(exifs[1:], files[1:]):
        if e.camera() != first:
            what = ", ".join(f"{k} {a} vs {b}" for k, a, b in
                             zip(("make", "model", "focal mm", "width", "height"), e.camera(),
                                 first) if a != b)
            raise InputError(f"{f}: another camera than {exifs[0].name} ({what}); one survey, "
                             "one camera: put images of other cameras in their own folder")


def user_crs(crs):
    """The pyproj CRS of a ``--crs`` given by the user (EPSG:nnnn, WKT, PROJ;
    :func:`roadmetry.io.crs.parse_crs`); a one-line error naming the option otherwise."""
    try:
        return parse_crs(crs)
    except CRSError:
        raise ConfigError(f"--crs {crs!r}: not a CRS pyproj knows; give e.g. EPSG:28992") \
            from None


def survey_crs(exifs: list[ImageExif], crs=None):
    """The CRS positions go into: ``crs`` if given, else the UTM zone of the images'
    mean position."""
    if crs is not None:
        return user_crs(crs)
    lat = float(np.mean([e.lat_deg for e in exifs if e.has_gps]))
    lon = float(np.mean([e.lon_deg for e in exifs if e.has_gps]))
    info = query_utm_crs_info(datum_name="WGS 84",
                              area_of_interest=AreaOfInterest(lon, lat, lon, lat))
    return CRS.from_epsg(int(info[0].code))


def positions(exifs: list[ImageExif], crs) -> dict[str, np.ndarray]:
    """Image name -> GPS position (x, y, z) in ``crs`` (a pyproj CRS), for images with a
    GPS fix; an image without an altitude is left out."""
    have = [e for e in exifs if e.has_gps and e.alt_m is not None]
    if not have:
        return {}
    tr = Transformer.from_crs(CRS.from_epsg(4326), crs, always_xy=True)
    x, y = tr.transform([e.lon_deg for e in have], [e.lat_deg for e in have])
    return {e.name: np.array([xi, yi, e.alt_m]) for e, xi, yi in zip(have, x, y)}
