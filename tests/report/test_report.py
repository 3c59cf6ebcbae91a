"""The survey on the map and for the reader: the GeoPackage read back by GDAL (pyogrio),
the rasters in the survey's CRS, the HTML report rendered by headless Chromium, and
`roadmetry report` on a finished run."""

import csv
import json
import subprocess

import numpy as np
import pyogrio
import pyogrio.raw
import pytest
import rasterio
import shapely
from conftest import chromium, simulated_run
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.export.gpkg import LAYERS
from roadmetry.export.grid import read_grid_tiff
from roadmetry.export.view import open_run
from roadmetry.simulate.presets import preset

runner = CliRunner()


def _survey(folder, crs="EPSG:28992"):
    sc = preset("demo", 5)
    sc.spacing_m = 0.05
    sc.crs = crs
    sim, out = simulated_run(folder, sc, seed=5)
    return sc, sim, out


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return _survey(tmp_path_factory.mktemp("report"))


def _table(path, layer):
    meta, _, geom, fields = pyogrio.raw.read(str(path), layer=layer)
    return meta, geom, dict(zip(meta["fields"], fields))


def test_geopackage_layers_and_sections_on_the_map(demo):
    sc, sim, out = demo
    gpkg = out / "survey.gpkg"
    layers = dict(pyogrio.list_layers(gpkg))
    # all but the cracks: a 3 cm mobile-mapping cloud cannot show them
    assert set(layers) == {name for name, _, _ in LAYERS} - {"cracks"}
    assert layers["sections"] == "MultiPolygon" and layers["path"] == "LineString"
    assert layers["survey"] is None and layers["layer_styles"] is None
    info = pyogrio.read_info(gpkg, layer="sections")
    assert "28992" in info["crs"]
    with open(out / "sections.csv", encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
        n_rows = sum(1 for _ in fh)
    meta, geom, fields = _table(gpkg, "sections")
    assert info["features"] == n_rows
    assert set(header) | {"condition"} == set(meta["fields"])
    run = open_run(out)
    for k in range(0, n_rows, 7):  # each polygon is its section's rectangle on the map
        poly = shapely.from_wkb(geom[k])
        s0, s1 = fields["s_start_m"][k], fields["s_end_m"][k]
        t0, t1 = fields["t_right_m"][k], fields["t_left_m"][k]
        assert poly.area == pytest.approx((s1 - s0) * (t1 - t0), rel=0.02)
        c = poly.centroid
        s, t, ok = run.frame.to_road(np.array([c.x]), np.array([c.y]))
        assert ok[0] and s[0] == pytest.approx((s0 + s1) / 2, abs=0.05)
        assert t[0] == pytest.approx((t0 + t1) / 2, abs=0.05)
    for m, cond in zip(fields["mci"], fields["condition"]):
        want = "not measured" if not np.isfinite(m) else "good" if m > 5 else \
            "watch" if m > 4 else "repair" if m > 3 else "repair urgently"
        assert cond == want


def test_geopackage_tables_style_and_metadata(demo):
    sc, sim, out = demo
    gpkg = out / "survey.gpkg"
    regions = json.loads((out / "deformation_regions.geojson").read_text())["features"]
    assert pyogrio.read_info(gpkg, layer="deformation_regions")["features"] == len(regions)
    meta, geom, fields = _table(gpkg, "deformation_regions")
    for g, f in zip(geom, regions):
        assert shapely.from_wkb(g).area == pytest.approx(
            shapely.geometry.shape(f["geometry"]).area, rel=1e-9)
    with open(out / "transverse_profiles.csv", encoding="utf-8") as fh:
        n = sum(1 for _ in fh) - 1
    assert pyogrio.read_info(gpkg, layer="transverse_profiles")["features"] == n
    _, _, style = _table(gpkg, "layer_styles")
    assert style["f_table_name"][0] == "sections" and bool(style["useAsDefault"][0])
    assert "categorizedSymbol" in style["styleQML"][0] and 'attr="condition"' in \
        style["styleQML"][0]
    _, _, survey = _table(gpkg, "survey")
    assert survey["crs"][0] == "EPSG:28992" and "grid:" in survey["config"][0]
    assert survey["points"][0] == str(json.loads((out / "summary.json").read_text())["points"])


def test_rasters_in_the_survey_crs_carry_the_road_frame_values(demo):
    sc, sim, out = demo
    run = open_run(out)
    dev = read_grid_tiff(out / "deviation.tif")
    sp = dev.spec
    pot = next(d for d in sc.surface.depressions if d.kind == "pothole")
    with rasterio.open(out / "deviation_map.tif") as ds:
        assert ds.crs.to_epsg() == 28992
        band = ds.read(1)
        # the map cell over the pothole holds the road-frame cell its centre falls in
        x, y = run.world(np.array([pot.station_m]), np.array([pot.offset_m]))
        r, c = ds.index(float(x[0]), float(y[0]))
        xc, yc = ds.xy(r, c)
        s, t, ok = run.frame.to_road(np.array([xc]), np.array([yc]))
        i = int((s[0] - sp.s0_m) // sp.cell_s_m)
        j = int((t[0] - sp.t0_m) // sp.cell_t_m)
        assert band[r, c] == pytest.approx(dev.stats["deviation_m"][i, j], abs=1e-6)
        assert band[r, c] < -0.02  # deep in the pothole
        corner = band[0, 0]
    assert np.isnan(corner)  # outside the frame
    with rasterio.open(out / "density_map.tif") as ds:
        d = ds.read(1)
        on_lanes = np.isfinite(band)
        assert np.median(d[on_lanes]) == pytest.approx(1 / 0.05 ** 2, rel=0.2)  # 5 cm apart
    h = read_grid_tiff(out / "height.tif").stats["height_m"]
    assert np.nanmin(h) > 0.5 and np.nanmax(h) < 5  # the demo road's elevations


def test_report_renders_every_figure_without_console_errors(demo, tmp_path):
    sc, sim, out = demo
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "http://" not in html and "https://" not in html  # opens offline
    # how much of each IRI is noise: the 100 m sections' noise share, as sections.csv has it
    summary = json.loads((out / "summary.json").read_text())
    assert summary["profiles"]["footprint_m"] == 0.1
    assert "IRI and the noise in it" in html and "footprint 0.1 m wide" in html
    with open(out / "sections.csv", encoding="utf-8") as fh:
        row = next(r for r in csv.DictReader(fh) if float(r["section_m"]) == 100)
    iri, noise, raw = (float(row[f"iri_{k}right_m_per_km"]) for k in ("", "noise_", "profile_"))
    assert f"<td>{iri:.2f}</td><td>{noise:.2f}</td><td>{100 * noise / raw:.0f} %" in html
    assert all((out / "figures" / n).stat().st_size > 10_000 for n in
               ("map.png", "along.png", "transverse.png", "deviation.png"))
    exe = chromium()
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run",
           f"--user-data-dir={tmp_path / 'profile'}", "--enable-logging=stderr", "--v=0",
           "--virtual-time-budget=5000", "--dump-dom", (out / "report.html").as_uri()]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert 'data-figures="4/4"' in done.stdout
    console = [line for line in done.stderr.splitlines() if "CONSOLE" in line]
    assert console == []


def test_report_command_refuses_to_overwrite_and_renders_again(demo):
    sc, sim, out = demo
    before = (out / "survey.gpkg").stat().st_mtime_ns
    r = runner.invoke(app, ["report", str(out)])
    assert r.exit_code == 2 and "--overwrite" in r.stderr
    assert (out / "survey.gpkg").stat().st_mtime_ns == before
    r = runner.invoke(app, ["report", str(out), "--overwrite"])
    assert r.exit_code == 0, r.output
    assert set(dict(pyogrio.list_layers(out / "survey.gpkg"))) == \
        {n for n, _, _ in LAYERS} - {"cracks"}
    r = runner.invoke(app, ["report", str(sim)])
    assert r.exit_code == 2 and "not a finished `roadmetry run` folder" in r.stderr


def test_survey_without_crs_goes_into_a_local_engineering_crs(tmp_path):
    with pytest.warns(UserWarning, match="cloud.laz: the survey has no CRS"):
        sc, sim, out = _survey(tmp_path, crs=None)
    info = pyogrio.read_info(out / "survey.gpkg", layer="sections")
    assert "roadmetry local" in info["crs"]
    with rasterio.open(out / "deviation_map.tif") as ds:
        assert "roadmetry local" in ds.crs.to_wkt()
    log = (out / "log.txt").read_text()
    assert "geopackage and report" in log
