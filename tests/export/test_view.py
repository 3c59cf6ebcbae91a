"""A run seen from memory (what the GeoPackage and the report are rendered from during the
run) holds what its folder holds when read back by `roadmetry report`: every table field,
feature and raster value, and the same map geometry."""

import numpy as np
import pytest

from roadmetry.config import load_config
from roadmetry.export.view import open_run
from roadmetry.pipeline import RunInputs, run
from roadmetry.pipeline.orchestrator import memory_view
from roadmetry.simulate.presets import preset
from roadmetry.simulate.run import write_survey


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    folder = tmp_path_factory.mktemp("view")
    sc = preset("demo", 3)
    sc.spacing_m = 0.05
    (folder / "sim").mkdir()
    write_survey(sc, folder / "sim", seed=3)
    cfg = load_config(overrides={"report.html": False, "report.geopackage": False})
    result = run(RunInputs(folder / "sim" / "cloud.laz", path=folder / "sim" / "centreline.csv"),
                 cfg, out_dir=folder / "run")
    return result, memory_view(result, (folder / "run" / "config.yaml").read_text()), \
        open_run(folder / "run")


def test_tables_are_the_files_field_for_field(finished):
    _, mem, disk = finished
    names = ("sections.csv", "section_profiles.csv", "transverse_profiles.csv",
             "longitudinal_profiles.csv", "lanes.csv", "deformation_regions.csv")
    for name in names:
        assert mem.table(name) == disk.table(name), name
    assert len(mem.table("sections.csv")) > 20 and mem.table("compare/heights.csv") is None


def test_features_rasters_and_frame_are_the_files(finished):
    result, mem, disk = finished
    for name in ("markings.geojson", "deformation_regions.geojson"):
        a, b = mem.feature_list(name), disk.feature_list(name)
        assert [f["properties"] for f in a] == [f["properties"] for f in b]
    assert len(mem.feature_list("markings.geojson")) >= 2
    for name in ("deviation.tif", "height.tif", "density.tif"):
        a, b = mem.raster(name), disk.raster(name)
        assert a.spec == b.spec
        for band in a.stats:
            np.testing.assert_array_equal(a[band], b[band])
    assert mem.summary == disk.summary and mem.config_text == disk.config_text
    s = np.linspace(0, disk.frame.length_m, 50)
    for t in (-3.0, 0.0, 3.0):
        xm, ym = mem.world(s, np.full_like(s, t))
        xd, yd = disk.world(s, np.full_like(s, t))
        np.testing.assert_array_equal(xm, xd)
        np.testing.assert_array_equal(ym, yd)
    # and the recorded frame is the computed one to the 0.1 mm path.csv keeps
    inner = s[:-1]  # the last node's station, rounded, may fall a hair outside the frame
    x, y = result.survey.frame.to_world(inner, np.zeros_like(inner))
    xd, yd = disk.world(inner, np.zeros_like(inner))
    assert np.max(np.hypot(x - xd, y - yd)) < 2e-4
