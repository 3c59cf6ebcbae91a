"""`roadmetry run` measures cracks where the points can show them: a dense cloud whose
intensity shows the cracks (rendered, with its truth masks) gets a cracking ratio per
section within 5 points of the mesh rule on the truth, the MCI takes it, and the crack
layer and map are written; a cloud too coarse says so and measures none."""

import csv
import json

import laspy
import numpy as np
import pyogrio
import pytest
import shapely
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.cracks.mesh import mesh_cells
from roadmetry.measures.mci import mci
from roadmetry.simulate.pavement import patch_cracks, pavement_cloud

pytest.importorskip("torch")

LENGTH, LANE, SECTION = 6.0, (-1.75, 1.75), 3.0
X0, Y0 = 1000.0, 2000.0


def _rows(path):
    with open(path, encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def dense(tmp_path_factory):
    folder = tmp_path_factory.mktemp("dense")
    rng = np.random.default_rng(21)
    cracks = patch_cracks(rng, s_m=(0.0, LENGTH), t_m=LANE, longitudinal=2, transverse=4,
                          alligator=1)
    cols, truth = pavement_cloud(cracks, s_m=(0.0, LENGTH), t_m=(-2.0, 2.0), seed=21,
                                 texture="dense", stains=2, joints=1, shadows=1)
    las = laspy.LasData(laspy.LasHeader(point_format=1, version="1.4"))
    las.header.scales = [0.0005, 0.0005, 0.0005]
    las.header.offsets = [X0, Y0, 0.0]
    las.x, las.y, las.z = cols["s"] + X0, cols["t"] + Y0, cols["z"] + 10.0
    las.intensity = cols["intensity"]
    las.write(folder / "dense.laz")
    np.savetxt(folder / "path.csv", [[X0, Y0], [X0 + LENGTH, Y0]], delimiter=",",
               header="x,y", comments="")
    out = folder / "run"
    result = CliRunner().invoke(app, [
        "run", str(folder / "dense.laz"), "--path", str(folder / "path.csv"), "-o", str(out),
        "--half-width", "2", "--set", f"lanes.fixed_edges_m=[{LANE[0]}, {LANE[1]}]",
        "--set", f"sections.lengths_m=[{SECTION}]", "--set", "cracks.tile_m=3"])
    assert result.exit_code == 0, result.output
    return out, truth


def _truth_ratio(truth, a, b):
    """The mesh rule on the truth mask over the lane's [a, b): cells from the lane's right
    edge (the image's row 0 lies at its largest offset, 2 m)."""
    g = truth.gsd_m
    rows = slice(int(round((2.0 - LANE[1]) / g)), int(round((2.0 - LANE[0]) / g)))
    cols = slice(int(round(a / g)), int(round(b / g)))
    mask = truth.cracks[rows, cols][::-1]  # rows from the right edge up
    cells = mesh_cells(mask, gsd_m=g)
    return 100 * float((cells.counted_share() * cells.area_m2).sum() / cells.area_m2.sum())


def test_cracking_ratio_per_section_and_the_mci(dense):
    out, truth = dense
    rows = [r for r in _rows(out / "sections.csv") if float(r["s_end_m"]) <= LENGTH]
    assert len(rows) == 2
    summary = json.loads((out / "summary.json").read_text())["cracks"]
    assert summary["measured"] and summary["source"] == "intensity"
    assert summary["pixel_mm"] == pytest.approx(2.0, abs=0.2)
    for r in rows:
        a, b = float(r["s_start_m"]), float(r["s_end_m"])
        expected = _truth_ratio(truth, a, b)
        assert expected > 10  # cracked sections, not an empty case
        assert float(r["crack_ratio_pct"]) == pytest.approx(expected, abs=5.0)
        assert float(r["crack_length_m"]) > 1.0
        # the MCI takes the cracking ratio (C) with the rut depth and flatness
        sigma = float(r["flatness_sigma_mm"]) if r["flatness_sigma_mm"] else None
        want = mci(float(r["crack_ratio_pct"]), max(float(r["rut_max_mm"]), 0.0), sigma).mci
        assert float(r["mci"]) == pytest.approx(want, abs=2e-3)
        assert float(r["mci"]) < 7.5  # cracking lowers it from about 10


def test_crack_layer_table_and_map(dense):
    out, _ = dense
    lines = _rows(out / "cracks.csv")
    assert len(lines) >= 5
    assert all(0.03 <= float(c["length_m"]) <= 8 for c in lines)
    assert all(0.5 <= float(c["width_mm"]) <= 30 for c in lines)
    layers = [name for name, _ in pyogrio.list_layers(out / "survey.gpkg")]
    assert "cracks" in layers
    _, _, geoms, _ = pyogrio.raw.read(out / "survey.gpkg", layer="cracks")
    assert len(geoms) == len(lines)
    # the lines lie on the lane, on the map
    b = shapely.total_bounds(shapely.from_wkb(geoms))
    assert X0 - 0.1 <= b[0] and b[2] <= X0 + LENGTH + 0.1
    assert Y0 + LANE[0] - 0.2 <= b[1] and b[3] <= Y0 + LANE[1] + 0.2
    assert (out / "cracking_map.tif").is_file()
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "Cracks measured from the points' intensity" in page
    assert (out / "figures" / "cracks.png").is_file()
    # rendered again from the run's files: the same crack layer, map and section
    (out / "figures" / "cracks.png").unlink()
    result = CliRunner().invoke(app, ["report", str(out), "--overwrite"])
    assert result.exit_code == 0, result.output
    assert (out / "figures" / "cracks.png").is_file()
    assert "cracking_map.tif" in result.output
    _, _, again, _ = pyogrio.raw.read(out / "survey.gpkg", layer="cracks")
    assert len(again) == len(lines)


def test_a_crack_tile_off_the_mesh_is_refused(tmp_path):
    from conftest import AMSTERDAM, AMSTERDAM_PATH

    out = tmp_path / "o"
    result = CliRunner().invoke(app, ["run", str(AMSTERDAM), "--path", str(AMSTERDAM_PATH),
                                      "--crs", "EPSG:7415", "-o", str(out), "--set",
                                      "cracks.tile_m=0.7"])
    assert result.exit_code == 2
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "cracks.tile_m" in lines[0] and "cracks.cell_m" in lines[0]
    assert not out.exists()
