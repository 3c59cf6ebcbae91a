"""Vector tiles: the tile grid against its closed forms, and our MVT encoding read back by
an independent decoder (mapbox-vector-tile)."""

import math

import mapbox_vector_tile
import numpy as np
import pytest
import shapely

from roadmetry.errors import InputError
from roadmetry.serve.tiles import (
    HALF_WORLD_M,
    check_bbox,
    check_tile,
    encode_layer,
    metres_per_pixel,
    polygon_parts,
    tile_bounds,
    to_tile,
)


def test_tile_bounds_halve_the_world_at_each_zoom():
    assert tile_bounds(0, 0, 0) == pytest.approx((-HALF_WORLD_M, -HALF_WORLD_M,
                                                  HALF_WORLD_M, HALF_WORLD_M))
    # zoom 1: the north-west quarter is tile (0, 0)
    assert tile_bounds(1, 0, 0) == pytest.approx((-HALF_WORLD_M, 0, 0, HALF_WORLD_M))
    x0, y0, x1, y1 = tile_bounds(17, 67338, 43086)
    assert x1 - x0 == pytest.approx(2 * HALF_WORLD_M / 2 ** 17)
    # the equator's metres per pixel at zoom 0 with 512 px tiles: 40075016.7 / 512
    assert metres_per_pixel(0, 0.0) == pytest.approx(40075016.686 / 512, rel=1e-9)
    assert metres_per_pixel(10, 60.0) == pytest.approx(40075016.686 / 512 / 1024 / 2,
                                                       rel=1e-9)


@pytest.mark.parametrize("bad", [("a", 0, 0), (3, 8, 0), (3, 0, -1), (25, 0, 0), (-1, 0, 0)])
def test_bad_tiles_are_refused(bad):
    with pytest.raises(InputError, match="tile"):
        check_tile(*bad)


@pytest.mark.parametrize("bad", ["1,2,3", "a,b,c,d", "5,52,4,53", "4,53,5,52", "nan,1,2,3",
                                 "-190,0,1,1"])
def test_bad_bboxes_are_refused(bad):
    with pytest.raises(InputError, match="bbox"):
        check_bbox(bad)


def test_polygon_with_a_hole_and_a_line_read_back_by_an_independent_decoder():
    bounds = tile_bounds(16, 33652, 21538)
    x0, y0, x1, y1 = bounds
    side = x1 - x0
    # a square with a square hole, counter-clockwise in the map (y up) as GIS writes it
    outer = [(x0 + 0.25 * side, y0 + 0.25 * side), (x0 + 0.75 * side, y0 + 0.25 * side),
             (x0 + 0.75 * side, y0 + 0.75 * side), (x0 + 0.25 * side, y0 + 0.75 * side)]
    hole = [(x0 + 0.4 * side, y0 + 0.4 * side), (x0 + 0.4 * side, y0 + 0.6 * side),
            (x0 + 0.6 * side, y0 + 0.6 * side), (x0 + 0.6 * side, y0 + 0.4 * side)]
    poly = shapely.MultiPolygon([shapely.Polygon(outer, [hole])])
    line = np.array([[x0, y1], [x0 + side / 2, y0 + side / 2], [x1, y0]])
    data = (encode_layer("sections", [(7, {"road": "A", "lane": 2, "rut_max_mm": 12.5,
                                           "mci": float("nan"), "flags": None},
                                       polygon_parts(poly, bounds))], kind="polygon") +
            encode_layer("lines", [(None, {"n": 3}, [to_tile(line, bounds)])], kind="line"))
    tile = mapbox_vector_tile.decode(data, default_options={"y_coord_down": True})
    (f,) = tile["sections"]["features"]
    assert f["id"] == 7
    assert f["properties"] == {"road": "A", "lane": 2, "rut_max_mm": 12.5}  # NaN, None left out
    assert f["geometry"]["type"] == "Polygon"
    ext, inner = f["geometry"]["coordinates"]
    # tile coordinates, y down: the square's corners at 1024 and 3072
    assert sorted(map(tuple, ext[:-1])) == [(1024, 1024), (1024, 3072), (3072, 1024),
                                            (3072, 3072)]
    assert sorted(map(tuple, inner[:-1])) == [(1638, 1638), (1638, 2458), (2458, 1638),
                                              (2458, 2458)]

    def area(ring):  # the surveyor's formula in tile coordinates
        r = np.array(ring[:-1], float)
        return 0.5 * np.sum(r[:, 0] * np.roll(r[:, 1], -1) - np.roll(r[:, 0], -1) * r[:, 1])

    # the specification: the exterior ring's area positive, the hole's negative
    assert area(ext) == pytest.approx(2048 ** 2) and area(inner) < 0
    (g,) = tile["lines"]["features"]
    assert g["geometry"]["coordinates"] == [[0, 0], [2048, 2048], [4096, 4096]]
    assert tile["sections"]["extent"] == 4096


def test_features_nothing_is_left_of_are_dropped():
    bounds = tile_bounds(10, 526, 336)
    x0, y0 = bounds[0] + 100, bounds[1] + 100
    speck = shapely.Polygon([(x0, y0), (x0 + 0.01, y0), (x0, y0 + 0.01)])  # 1 cm at z10
    assert encode_layer("s", [(None, {}, polygon_parts(speck, bounds))], kind="polygon") == b""


def test_lonlat_of_tile_corner_matches_the_mercator_closed_form():
    # north edge of tile row 0 at zoom 0 is the Mercator limit 85.0511 degrees
    _, _, _, y1 = tile_bounds(0, 0, 0)
    lat = math.degrees(2 * math.atan(math.exp(y1 / 6378137.0)) - math.pi / 2)
    assert lat == pytest.approx(85.05112878, abs=1e-8)
