"""End to end on a simulated mobile-mapping survey: the pipeline's grid and the rut and
IRI methods against the simulator's ground truth."""

import numpy as np
import pytest
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.simulate.alignment import Alignment, arc, straight
from roadmetry.simulate.sensors import marking_mask, mobile_mapping, write_laz
from roadmetry.simulate.surface import RoadSurface, Rut
from roadmetry.simulate.truth import rut_truth


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sim")
    road = Alignment([straight(20.0), arc(40.0, 120.0)], start=(1000.0, 2000.0))
    ruts = (Rut(-2.625, (0, 60), (6, 18), width_m=0.8),
            Rut(-0.875, (0, 60), (12, 12), width_m=0.7))
    surface = RoadSurface(ruts=ruts, cross_slope_pct=2.5, length_m=60.0)
    points = mobile_mapping(surface, road, length_m=60.0, spacing_m=0.02, noise_mm=3.0, seed=5)
    cloud = folder / "sim.laz"
    write_laz(points, cloud, offsets=(1000.0, 2000.0, 0.0))
    s = np.arange(0.0, 60.0 + 1e-9, 0.5)
    x, y = road.to_world(s, np.zeros_like(s))
    path = folder / "centreline.csv"
    np.savetxt(path, np.column_stack([x, y]), delimiter=",", header="x,y", comments="")
    return folder, cloud, path, surface, points


def test_markings_are_bright(survey):
    _, _, _, surface, points = survey
    assert marking_mask(np.array([1.0, 1.0, 4.0]), np.array([3.5, 0.0, 0.0]),
                        surface.lane_edges_m).tolist() == [True, True, False]
    bright = points.attrs["intensity"] > 30000
    assert 0.03 < bright.mean() < 0.08


def test_pipeline_grid_recovers_the_true_rut_depths(survey):
    folder, cloud, path, surface, _ = survey
    out = folder / "run"
    runner = CliRunner()
    result = runner.invoke(app, ["run", str(cloud), "--path", str(path), "-o", str(out),
                                 "--half-width", "5"])
    assert result.exit_code == 0, result.output
    rut_csv = folder / "rut.csv"
    result = runner.invoke(app, ["rut", str(out / "grid.csv"), "--lane", "-3.5:0",
                                 "--lane", "0:3.5", "-o", str(rut_csv)])
    assert result.exit_code == 0, result.output
    got = np.loadtxt(rut_csv, delimiter=",", skiprows=1)
    truth = rut_truth(surface, length_m=60.0, dt_m=0.05)
    for lane, (t0, _) in enumerate(surface.lanes):
        mine = got[got[:, 1] == t0]
        true = truth["wire_mm"][truth["lane"] == lane]
        stations = np.round(truth["s_m"][truth["lane"] == lane], 3)
        measured = mine[np.isin(np.round(mine[:, 0], 3), stations), 5]
        err = measured - true[np.isin(stations, np.round(mine[:, 0], 3))]
        assert len(err) >= 55
        if lane == 0:  # the rutted lane: 6-18 mm and 12 mm ruts
            assert np.abs(np.median(err)) < 0.6, np.median(err)
            assert np.percentile(np.abs(err), 95) < 1.5, np.percentile(np.abs(err), 95)
        else:  # a flat lane: the wire rests on the highest noisy cells (cell means of
            # ~125 points with 3 mm noise scatter by 0.3 mm): a noise floor of ~1 mm
            assert np.all((measured >= 0) & (measured < 2.5)), measured.max()
