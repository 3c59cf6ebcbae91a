"""The map server's tiles and JSON endpoints on a synthetic network (known sections and
deterioration rates) in a GeoPackage and in PostGIS: tiles hold the sections the
database's own geometry puts there, both backends alike; a section's history gives the
rates the network was made with; bad arguments get 400; nothing is written."""

import hashlib
import math

import httpx
import mapbox_vector_tile
import numpy as np
import pyogrio
import pytest
import shapely
from conftest import postgres_url
from pyproj import Transformer
from serve_helpers import running_server

from roadmetry.serve.tiles import tile_bounds
from roadmetry.simulate.network import write_network

ROADS, KM, SURVEYS = 3, 1.0, 3


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    folder = tmp_path_factory.mktemp("synthetic-network")
    gpkg = folder / "network.gpkg"
    truth = write_network(str(gpkg), roads=ROADS, road_km=KM, surveys=SURVEYS, seed=3,
                          area_km=2.0)
    return gpkg, truth


@pytest.fixture(scope="module")
def postgis(synthetic):
    import psycopg

    url = postgres_url()
    with psycopg.connect(url, autocommit=True) as conn:
        conn.execute("DROP TABLE IF EXISTS trends, sections, profiles, surveys, "
                     "roadmetry_meta CASCADE")
    write_network(url, roads=ROADS, road_km=KM, surveys=SURVEYS, seed=3, area_km=2.0)
    return url


def _tile_of(lon, lat, z):
    n = 1 << z
    x = int((lon + 180) / 360 * n)
    y = int((1 - math.asinh(math.tan(math.radians(lat))) / math.pi) / 2 * n)
    return x, y


def _read(gpkg):
    info = pyogrio.read_info(gpkg, layer="sections")
    _, _, geom, fields = pyogrio.raw.read(gpkg, layer="sections")
    names = list(info["fields"])
    cols = {n: fields[i] for i, n in enumerate(names)}
    return info, shapely.from_wkb(geom), cols


def _in_tile(geometry) -> bool:
    xy = np.array(shapely.geometry.shape(geometry).exterior.coords
                  if geometry["type"] == "Polygon" else geometry["coordinates"], float)
    return bool(np.any(np.all((xy >= 0) & (xy <= 4096), axis=1)))


def _decode(data):
    return mapbox_vector_tile.decode(data, default_options={"y_coord_down": True})


def test_tiles_hold_the_sections_the_database_puts_there(synthetic):
    gpkg, _ = synthetic
    info, geoms, cols = _read(gpkg)
    latest = cols["date"] == max(cols["date"])
    to3857 = Transformer.from_crs(28992, 3857, always_xy=True)
    g3857 = shapely.transform(geoms, lambda xy: np.column_stack(to3857.transform(*xy.T)))
    to4326 = Transformer.from_crs(28992, 4326, always_xy=True)
    c = shapely.centroid(geoms[latest][len(geoms[latest]) // 3])
    lon, lat = to4326.transform(c.x, c.y)
    with running_server(gpkg) as url:
        for z in (16, 18):
            x, y = _tile_of(lon, lat, z)
            r = httpx.get(f"{url}/tiles/{z}/{x}/{y}.pbf", timeout=30)
            assert r.status_code == 200
            assert r.headers["content-type"] == "application/vnd.mapbox-vector-tile"
            feats = _decode(r.content)["sections"]["features"]
            got = {(f["properties"]["road"], f["properties"]["lane"],
                    f["properties"]["s_start_m"]) for f in feats}
            box = shapely.box(*tile_bounds(z, x, y))
            hit = latest & shapely.intersects(g3857, box)
            want = {(cols["road"][i], int(cols["lane"][i]), float(cols["s_start_m"][i]))
                    for i in np.flatnonzero(hit)}
            # the tile's buffer (64 of 4096 units) takes in sections just outside it
            assert want <= got
            buffered = shapely.box(*box.buffer((box.bounds[2] - box.bounds[0]) * 65 / 4096,
                                               join_style="mitre").bounds)
            near = latest & shapely.intersects(g3857, buffered)
            assert got <= {(cols["road"][i], int(cols["lane"][i]), float(cols["s_start_m"][i]))
                           for i in np.flatnonzero(near)}
            assert len(want) > 3
            # the values are the database's
            f = feats[0]["properties"]
            i = np.flatnonzero(latest & (cols["road"] == f["road"]) &
                               (cols["lane"] == f["lane"]) &
                               (cols["s_start_m"] == f["s_start_m"]))[0]
            assert f["rut_max_mm"] == pytest.approx(cols["rut_max_mm"][i], abs=1e-9)
            assert f["mci"] == pytest.approx(cols["mci"][i], abs=1e-9)
        # low zooms: lines of lanes, every section of the latest surveys in one of them
        x, y = _tile_of(lon, lat, 12)
        lines = _decode(httpx.get(f"{url}/tiles/12/{x}/{y}.pbf").content)["sections"]
        assert {f["geometry"]["type"] for f in lines["features"]} == {"LineString"}
        assert sum(f["properties"]["sections"] for f in lines["features"]) == latest.sum()
        # each line's worst rut depth is its sections' largest
        f = lines["features"][0]["properties"]
        inside = latest & (cols["road"] == f["road"]) & (cols["lane"] == f["lane"]) & \
            (cols["s_start_m"] >= f["s_start_m"]) & (cols["s_end_m"] <= f["s_end_m"] + 1e-9)
        assert inside.sum() == f["sections"]
        assert f["rut_max_mm"] == pytest.approx(cols["rut_max_mm"][inside].max())
        assert f["mci"] == pytest.approx(cols["mci"][inside].min())
        # as of the first survey's date, the first survey's values
        first = min(cols["date"])
        x, y = _tile_of(lon, lat, 18)
        old = _decode(httpx.get(f"{url}/tiles/18/{x}/{y}.pbf?as_of={first}").content)
        assert {p["properties"]["date"] for p in old["sections"]["features"]} == {first}


def test_postgis_tiles_equal_the_geopackage_tiles(synthetic, postgis):
    gpkg, _ = synthetic
    _, geoms, cols = _read(gpkg)
    to4326 = Transformer.from_crs(28992, 4326, always_xy=True)
    c = shapely.centroid(geoms[len(geoms) // 2])
    lon, lat = to4326.transform(c.x, c.y)
    got = {}
    for name, db in (("gpkg", gpkg), ("postgis", postgis)):
        with running_server(db) as url:
            out = {}
            for z in (12, 17):
                x, y = _tile_of(lon, lat, z)
                r = httpx.get(f"{url}/tiles/{z}/{x}/{y}.pbf", timeout=30)
                assert r.status_code == 200
                layer = _decode(r.content)["sections"]
                # (a feature reaching only into the tile's buffer may be dropped by
                # ST_AsMVTGeom's clipping; the drawn tile is what must agree)
                out[z] = sorted((f["properties"]["road"], f["properties"]["lane"],
                                 f["properties"]["s_start_m"],
                                 round(f["properties"]["rut_max_mm"], 9),
                                 round(f["properties"].get("rut_max_mm_per_year", -1), 9),
                                 f["geometry"]["type"]) for f in layer["features"]
                                if _in_tile(f["geometry"]))
            got[name] = out
            # as of a date before every survey: nothing
            r = httpx.get(f"{url}/tiles/17/{x}/{y}.pbf?as_of=1990-01-01")
            assert r.status_code == 200 and r.content == b""
    assert got["gpkg"][17] and got["gpkg"][12]
    assert got["gpkg"] == got["postgis"]


def test_history_gives_the_rates_the_network_was_made_with(synthetic, postgis):
    gpkg, truth = synthetic
    for db in (gpkg, postgis):
        with running_server(db) as url:
            sections = httpx.get(f"{url}/api/sections", params={
                "bbox": "-180,-85,180,85"}).json()
            assert sections["count"] == ROADS * 2 * int(KM * 100)
            s = sections["sections"][17]
            key = {k: s[k] for k in ("survey_id", "lane", "section_m", "s_start_m")}
            h = httpx.get(f"{url}/api/section/history", params=key).json()
            assert [v["date"] for v in h["surveys"]] == ["2024-05-01", "2025-05-01",
                                                         "2026-05-01"]
            rut0, rate = truth[(s["road"], s["lane"], s["s_start_m"])]["rut_max_mm"]
            assert h["trend"]["rut_max_mm"]["per_year"] == pytest.approx(rate, abs=1e-9)
            assert h["surveys"][0]["measures"]["rut_max_mm"] == pytest.approx(rut0, abs=1e-9)
            one = httpx.get(f"{url}/api/section", params=key).json()
            assert one["measures"]["rut_max_mm"]["unit"] == "mm"
            assert one["trend"]["rut_max_mm_per_year"] == pytest.approx(rate, abs=1e-9)
            # the latest survey, two years (730 days) after the first
            assert one["date"] == "2026-05-01"
            assert one["measures"]["rut_max_mm"]["value"] == pytest.approx(
                rut0 + rate * 730 / 365.25, abs=1e-9)


@pytest.mark.parametrize("path", [
    "/tiles/3/8/0.pbf", "/tiles/x/0/0.pbf", "/tiles/25/0/0.pbf",
    "/tiles/10/0/0.pbf?section_m=7", "/tiles/10/0/0.pbf?as_of=2026-13-01",
    "/api/sections?bbox=4,52,3,53", "/api/sections?bbox=abc",
    "/api/section?survey_id=1&lane=1&section_m=10", "/api/section?survey_id=x&lane=1&"
    "section_m=10&s_start_m=0", "/api/section?survey_id=1&lane=1&section_m=10&s_start_m=nan",
    "/rasters/secret/10/0/0.png", "/rasters/height/30/0/0.png"])
def test_bad_arguments_get_400_with_a_message(synthetic, path):
    gpkg, _ = synthetic
    with running_server(gpkg) as url:
        r = httpx.get(url + path)
    assert r.status_code == 400, r.text
    assert r.json()["error"]


def test_no_file_outside_the_served_folders_and_nothing_written(synthetic, postgis):
    gpkg, _ = synthetic
    before = hashlib.sha256(gpkg.read_bytes()).hexdigest()
    with running_server(gpkg) as url:
        for path in ("/static/../../../pyproject.toml", "/static/%2e%2e/app.py",
                     "/static/..%2f..%2fconfig.py", "/network.gpkg", "/etc/passwd"):
            r = httpx.get(url + path)
            assert r.status_code == 404, path
        assert httpx.get(url + "/static/maplibre/LICENSE.txt").status_code == 200
        r = httpx.get(url + "/api/section", params={"survey_id": 999, "lane": 1,
                                                   "section_m": 10, "s_start_m": 0})
        assert r.status_code == 404
    assert hashlib.sha256(gpkg.read_bytes()).hexdigest() == before
    # PostGIS: the server's connection runs read-only transactions
    from roadmetry.serve.network import NetworkView

    view = NetworkView(postgis)
    import psycopg

    with pytest.raises(psycopg.errors.ReadOnlySqlTransaction):
        view.conn.execute("DELETE FROM surveys")
    view.close()


def test_a_survey_added_while_serving_is_shown(synthetic, tmp_path):
    import shutil
    import time

    gpkg, _ = synthetic
    db = tmp_path / "network.gpkg"
    shutil.copy(gpkg, db)
    with running_server(db) as url:
        before = httpx.get(f"{url}/api/info").json()
        write_network(str(db), roads=1, road_km=0.2, surveys=1, seed=9, area_km=2.0,
                      first_date="2026-09-01")
        time.sleep(2.2)  # the server looks for changes every 2 s
        after = httpx.get(f"{url}/api/info").json()
    assert after["sections"] == before["sections"] + 2 * 20
    assert "2026-09-01" in after["dates"] and "2026-09-01" not in before["dates"]
