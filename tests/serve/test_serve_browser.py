"""The web map as a person uses it, in the system's Chromium driven by Playwright: a
simulated survey run and added to a network beside synthetic roads; the page loads
without console errors, draws the sections the database holds in view, a click opens
that section's values and profiles as the database and the run folder have them, and the
road and lane filters change what is drawn. ROADMETRY_SCREENSHOTS=FOLDER keeps the
screenshots (docs/serve.md shows them)."""

import csv
import os
from pathlib import Path

import numpy as np
import pyogrio
import pytest
import shapely
from conftest import chromium, simulated_run
from pyproj import Transformer
from serve_helpers import CHROMIUM_ARGS, running_server
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.simulate.network import write_network
from roadmetry.simulate.presets import preset

runner = CliRunner()
ROAD = "Demo St"


@pytest.fixture(scope="module")
def network(tmp_path_factory):
    folder = tmp_path_factory.mktemp("map")
    sc = preset("demo", 6)
    sc.length_m = 60.0  # (the settlement and pothole lie beyond: deformation regions
    sc.spacing_m = 0.05  # come from the ruts)
    _, run = simulated_run(folder, sc, seed=6, run_args=["--set", "report.html=false"])
    db = folder / "network.gpkg"
    for day in ("2025-05-01", "2026-05-01"):
        r = runner.invoke(app, ["db", "add", str(run), "--road", ROAD, "--date", day,
                                "--db", str(db)])
        assert r.exit_code == 0, r.output
    # other roads, 20-30 km away
    write_network(str(db), roads=2, road_km=0.5, surveys=2, seed=11, area_km=50.0)
    return db, run


def _latest(db, road):
    info = pyogrio.read_info(db, layer="sections")
    _, _, geom, fields = pyogrio.raw.read(db, layer="sections")
    cols = dict(zip(info["fields"], fields))
    keep = (cols["road"] == road) & (cols["section_m"] == 10.0)
    keep &= cols["date"] == cols["date"][keep].max()
    to4326 = Transformer.from_crs(28992, 4326, always_xy=True)
    g = shapely.transform(shapely.from_wkb(geom[keep]),
                          lambda xy: np.column_stack(to4326.transform(*xy.T)))
    return {k: v[keep] for k, v in cols.items()}, g


DRAWN = """() => {
  const m = window.roadmetry.map;
  const keys = new Set(m.queryRenderedFeatures({layers: ['sections-fill']}).map(
    (f) => `${f.properties.road}|${f.properties.lane}|${f.properties.s_start_m}`));
  return [...keys].sort();
}"""


def _idle(page):
    page.wait_for_function("window.roadmetry.map.loaded() && "
                           "window.roadmetry.map.areTilesLoaded()", timeout=30000)
    page.evaluate("new Promise((r) => { const m = window.roadmetry.map; "
                  "m.once('idle', r); m.triggerRepaint(); })")


def test_map_draws_filters_and_opens_a_section_as_the_database_has_it(network, tmp_path):
    from playwright.sync_api import sync_playwright

    db, run = network
    cols, geoms = _latest(db, ROAD)
    shots = Path(os.environ.get("ROADMETRY_SCREENSHOTS") or tmp_path)
    shots.mkdir(parents=True, exist_ok=True)
    exe = chromium()
    with running_server(db) as url, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1400, "height": 850})
        problems = []
        page.on("console", lambda m: problems.append(m.text) if m.type in ("error", "warning")
                else None)
        page.on("pageerror", lambda e: problems.append(str(e)))
        rasters = []
        page.on("response", lambda r: rasters.append(r.status) if "/rasters/" in r.url
                else None)
        page.goto(url)
        page.wait_for_function("window.roadmetry && window.roadmetry.ready", timeout=60000)
        page.screenshot(path=str(shots / "serve-network.png"))
        # the survey's road in view, at a zoom that draws outlines
        c = shapely.unary_union(geoms).centroid
        page.evaluate(f"window.roadmetry.map.jumpTo({{center: [{c.x}, {c.y}], zoom: 18.5}})")
        _idle(page)
        w, s, e, n = page.evaluate("window.roadmetry.map.getBounds().toArray().flat()")
        view = shapely.box(w, s, e, n)
        want = sorted(f"{ROAD}|{int(lane)}|{s0:g}" for lane, s0, g in
                      zip(cols["lane"], cols["s_start_m"], geoms) if g.intersects(view))
        drawn = page.evaluate(DRAWN)
        assert len(want) >= 10
        assert [d.replace(".0|", "|") for d in drawn] == want
        # a click on a section opens its values: the section under the click, as stored
        full = (cols["s_end_m"] - cols["s_start_m"] == 10) & np.isfinite(cols["rut_max_mm"])
        i = int(np.flatnonzero(full)[np.argmax(cols["rut_max_mm"][full])])  # the deepest
        pt = geoms[i].representative_point()
        xy = page.evaluate(f"window.roadmetry.map.project([{pt.x}, {pt.y}])")
        box = page.locator("#map").bounding_box()
        page.mouse.click(box["x"] + xy["x"], box["y"] + xy["y"])
        page.wait_for_function("window.roadmetry.panel !== undefined", timeout=30000)
        page.wait_for_selector("#transverse svg")
        page.screenshot(path=str(shots / "serve-section.png"))
        shown = page.locator('#values td[data-measure="rut_max_mm"]').inner_text()
        assert float(shown) == pytest.approx(cols["rut_max_mm"][i], abs=1e-9)
        assert page.locator("#title").inner_text().startswith(f"{ROAD}, lane "
                                                             f"{int(cols['lane'][i])}")
        panel = page.evaluate("window.roadmetry.panel")
        assert panel["section"]["measures"]["mci"]["value"] == pytest.approx(cols["mci"][i])
        # the transverse profile is the run's section profile
        with open(run / "section_profiles.csv", encoding="utf-8") as fh:
            rows = [r for r in csv.DictReader(fh) if float(r["section_m"]) == 10
                    and int(r["lane"]) == cols["lane"][i]
                    and float(r["s_start_m"]) == cols["s_start_m"][i]]
        assert panel["transverse"]["height_mm"] == [float(r["height_mm"]) for r in rows]
        assert len(panel["history"]["surveys"]) == 2
        # filters: another road draws nothing here; lane 1 only lane 1's sections
        page.select_option("#road", "Road 001")
        _idle(page)
        assert page.evaluate(DRAWN) == []
        page.select_option("#road", ROAD)
        page.select_option("#lane", "1")
        _idle(page)
        assert [d.replace(".0|", "|") for d in page.evaluate(DRAWN)] == \
            [k for k in want if k.split("|")[1] == "1"]
        page.select_option("#lane", "")
        page.select_option("#measure", "mci")
        page.select_option("#raster", "deviation")
        _idle(page)
        page.screenshot(path=str(shots / "serve-deviation.png"))
        assert "MCI" in page.locator("#legend").inner_text()
        assert 200 in rasters and set(rasters) <= {200, 204}
        browser.close()
    assert problems == []


def test_raster_tiles_show_the_runs_deviation_where_it_has_data(network):
    import io

    import httpx
    import matplotlib.image
    import rasterio
    from scipy.stats import spearmanr

    from roadmetry.serve.tiles import tile_bounds

    db, run = network
    _, geoms = _latest(db, ROAD)
    c = shapely.unary_union(geoms).centroid
    with running_server(db) as url:
        names = [r["name"] for r in httpx.get(f"{url}/api/rasters").json()["rasters"]]
        assert names == ["height", "deviation", "density"]
        z = 19
        n = 1 << z
        x = int((c.x + 180) / 360 * n)
        y = int((1 - np.arcsinh(np.tan(np.radians(c.y))) / np.pi) / 2 * n)
        r = httpx.get(f"{url}/rasters/deviation/{z}/{x}/{y}.png")
        assert r.status_code == 200 and r.headers["content-type"] == "image/png"
        img = matplotlib.image.imread(io.BytesIO(r.content))
        far = httpx.get(f"{url}/rasters/deviation/{z}/{x + 400}/{y}.png")
        assert far.status_code == 204  # no survey there
    x0, y0, x1, y1 = tile_bounds(z, x, y)
    rows, cols = np.mgrid[8:256:16, 8:256:16]
    mx = x0 + (cols.ravel() + 0.5) * (x1 - x0) / 256
    my = y1 - (rows.ravel() + 0.5) * (y1 - y0) / 256
    ex, ey = Transformer.from_crs(3857, 28992, always_xy=True).transform(mx, my)
    with rasterio.open(run / "deviation_map.tif") as src:
        v = np.array([s[0] for s in src.sample(zip(ex, ey))], dtype=float)
    alpha = img[rows.ravel(), cols.ravel(), 3]
    assert np.isfinite(v).sum() > 20
    assert np.array_equal(alpha > 0, np.isfinite(v))
    # blue for above the reference, red below (RdBu): the colour follows the value
    px = img[rows.ravel(), cols.ravel()]
    ok = np.isfinite(v)
    assert spearmanr(v[ok], px[ok, 2] - px[ok, 0]).statistic > 0.9


def test_the_databases_words_are_shown_as_text_not_run(network, tmp_path):
    import shutil

    from playwright.sync_api import sync_playwright

    from roadmetry.network.gpkg_store import GpkgStore

    db, _ = network
    copy = tmp_path / "network.gpkg"
    shutil.copy(db, copy)
    evil = '<img src=x onerror="window.pwned=1">'
    with GpkgStore(copy, write=True) as store:  # (GDAL's triggers need its functions)
        store.conn.execute("UPDATE sections SET flags = ? WHERE road = ?", (evil, ROAD))
    cols, geoms = _latest(copy, ROAD)
    pt = geoms[len(geoms) // 2].representative_point()
    with running_server(copy) as url, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium(), args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1400, "height": 850})
        page.goto(url)
        page.wait_for_function("window.roadmetry && window.roadmetry.ready", timeout=60000)
        page.evaluate(f"window.roadmetry.map.jumpTo({{center: [{pt.x}, {pt.y}], zoom: 19}})")
        _idle(page)
        xy = page.evaluate(f"window.roadmetry.map.project([{pt.x}, {pt.y}])")
        box = page.locator("#map").bounding_box()
        page.mouse.click(box["x"] + xy["x"], box["y"] + xy["y"])
        page.wait_for_function("window.roadmetry.panel !== undefined", timeout=30000)
        assert evil in page.locator("#subtitle").inner_text()
        assert page.evaluate("window.pwned") is None
        browser.close()
