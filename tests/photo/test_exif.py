# SPDX-License-Identifier: BSD-3-Clause
"""EXIF: the camera's focal length in pixels and the GPS position in the survey's CRS;
mixed cameras and missing EXIF refused."""

import numpy as np
import pytest

from roadmetry.config import RoadmetryConfig
from roadmetry.errors import InputError
from roadmetry.photo import exif

PIL = pytest.importorskip("PIL.Image")


def _image(path, size=(600, 400), ex=None, fmt=None):
    im = PIL.fromarray(np.full((size[1], size[0], 3), 90, np.uint8))
    if ex is None:
        im.save(path, format=fmt)
    else:
        im.save(path, format=fmt, exif=ex)
    return path


@pytest.mark.parametrize("suffix", ["png", "jpg"])
def test_focal_and_position_read_back(tmp_path, suffix):
    # the drone study's camera: 8.8 mm lens, 2.4 um pixels -> 3666.67 px
    ex = exif.exif_of("DJI", "FC6310", 8.8, 0.0024, -33.8567844, 151.2152967, -12.5)
    e = exif.read_exif(_image(tmp_path / f"a.{suffix}", ex=ex))
    assert e.make == "DJI" and e.model == "FC6310"
    assert e.focal_px() == pytest.approx(8.8 / 0.0024, rel=1e-9)
    # degrees, minutes, seconds to 1e-6 s: 3e-5 m
    assert e.lat_deg == pytest.approx(-33.8567844, abs=1e-9)
    assert e.lon_deg == pytest.approx(151.2152967, abs=1e-9)
    assert e.alt_m == pytest.approx(-12.5)  # GPSAltitudeRef 1: below sea level


def test_focal_from_35mm_equivalent(tmp_path):
    # 24 mm on a 36 mm wide frame is 2/3 of the width: a 3:2 image of 6000 px -> 4000 px
    ex = PIL.Exif()
    ex[exif.EXIF_IFD] = {exif.FOCAL_35MM: 24}
    e = exif.read_exif(_image(tmp_path / "b.jpg", size=(6000, 4000), ex=ex))
    assert e.focal_px() == pytest.approx(4000.0, rel=1e-9)


def test_position_in_the_survey_crs(tmp_path):
    # the Dutch RD grid's origin, Amersfoort's tower, at (155000, 463000): 52.15517 N,
    # 5.38721 E (ETRS89); pyproj's transformation of EPSG:28992 is good to about a metre
    ex = exif.exif_of("x", "y", 10.0, 0.003, 52.1551744, 5.3872035, 3.0)
    e = exif.read_exif(_image(tmp_path / "c.png", ex=ex))
    p = exif.positions([e], exif.survey_crs([e], "EPSG:28992"))["c.png"]
    assert np.hypot(p[0] - 155000.0, p[1] - 463000.0) < 2.0
    assert p[2] == pytest.approx(3.0)
    # no CRS given: the UTM zone of the images (5.39 E: zone 31, 0-6 E)
    assert exif.survey_crs([e]).to_epsg() == 32631


def test_mixed_cameras_and_missing_exif_refused(tmp_path):
    from roadmetry.photo.sfm import camera_and_positions

    a = _image(tmp_path / "a.png", ex=exif.exif_of("DJI", "FC6310", 8.8, 0.0024, 52, 5, 10))
    b = _image(tmp_path / "b.png", ex=exif.exif_of("DJI", "FC330", 3.6, 0.0016, 52, 5, 10))
    with pytest.raises(InputError, match="b.png: another camera than a.png .*model FC330"):
        camera_and_positions([a, b], RoadmetryConfig())
    bare = tmp_path / "bare"
    bare.mkdir()
    files = [_image(bare / f"{k}.png") for k in "pq"]
    with pytest.raises(InputError, match="p.png: no focal length in its EXIF.*--focal-px"):
        camera_and_positions(files, RoadmetryConfig())
    # a calibrated focal length given: no EXIF needed; nor GPS (no positions then)
    cfg = RoadmetryConfig.model_validate({"photo": {"focal_px": 3000.0}})
    focal, src, pos, pos_src, _ = camera_and_positions(files, cfg)
    assert (focal, src, pos, pos_src) == (3000.0, "photo.focal_px", {}, None)
    # the EXIF's focal length and GPS, put into the UTM zone when no CRS is given
    c = [_image(bare / f"{k}.png", ex=exif.exif_of("DJI", "FC6310", 8.8, 0.0024, 52.0 + k * 1e-4,
                                                    5.0, 30.0)) for k in range(3)]
    focal, src, pos, pos_src, crs = camera_and_positions(c, RoadmetryConfig())
    assert src == "EXIF" and focal == pytest.approx(3666.6667, rel=1e-6)
    assert pos_src == "EXIF GPS" and crs.to_epsg() == 32631
    d = np.diff([pos[f"{k}.png"][1] for k in range(3)])
    assert d == pytest.approx(11.13, abs=0.02)  # 1e-4 degree of latitude
    # ground control in a CRS not given: the EXIF GPS cannot be put into it
    _, _, pos, pos_src, crs = camera_and_positions(c, RoadmetryConfig(), need_crs=True)
    assert (pos, pos_src, crs) == ({}, "EXIF GPS not used: no --crs", None)
