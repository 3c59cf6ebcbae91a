"""Laser self-calibration through ``roadmetry run``: a simulated car-roof VLP-16 whose lasers
are uncalibrated, against the simulator's own calibration errors and the road's truth."""

import csv

import laspy
import numpy as np
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.simulate.alignment import Alignment, straight
from roadmetry.simulate.lidar import LidarModel, calibration, drive
from roadmetry.simulate.surface import RoadSurface, Rut


def test_uncalibrated_lasers_estimated_from_the_road_and_taken_out(tmp_path):
    # elevation errors of 0.15 deg and range errors of 2 cm (std) per laser, one pass: each
    # laser's ring sits up to 60 mm off the road; the run finds every laser's bias within
    # 10 % + 1 mm of what the simulator's calibration makes of it on level ground, and the
    # ruts (10 and 8 mm in lane 1, none in lane 2) come out within 1 mm
    road = Alignment([straight(50.0)])
    surf = RoadSurface(cross_slope_pct=2.0, length_m=50.0,
                       ruts=(Rut(-2.625, (0, 50), (10, 10)), Rut(-0.875, (0, 50), (8, 8))))
    model = LidarModel(noise_m=0.01, elevation_error_deg=0.15, range_error_m=0.02,
                       wander_m=0.0)
    pts = drive(surf, road, model, start_m=5.0, end_m=45.0, seed=1).points
    header = laspy.LasHeader(point_format=1, version="1.2")
    header.scales, header.offsets = [0.001] * 3, [0.0] * 3
    header.add_extra_dim(laspy.ExtraBytesParams("ring", np.uint16))
    las = laspy.LasData(header)
    las.x, las.y, las.z, las.ring = pts.x, pts.y, pts.z, pts.attrs["ring"]
    las.write(tmp_path / "cloud.laz")
    (tmp_path / "centre.csv").write_text("x,y\n0,0\n50,0\n")
    out = tmp_path / "run"
    result = CliRunner().invoke(app, [
        "run", str(tmp_path / "cloud.laz"), "--path", str(tmp_path / "centre.csv"), "-o",
        str(out), "--lanes=-3.5,0,3.5", "--set", "report.html=false",
        "--set", "report.geopackage=false"])
    assert result.exit_code == 0, result.output
    rows = list(csv.DictReader(open(out / "ring_calibration.csv", encoding="utf-8")))
    ring = np.array([int(r["ring"]) for r in rows])
    bias = np.array([float(r["bias_mm"]) for r in rows])
    points = np.array([int(r["points"]) for r in rows])
    assert len(ring) >= 5  # the lasers that meet the road within the frame
    # the simulator's errors on level ground: the true beam meets the road, the measured
    # range is placed along the nominal beam from the sensor 1.9 m up
    d_elev, d_range = calibration(model)
    elev = np.deg2rad(np.asarray(model.elevations_deg))[ring]
    expected = 1000 * (1.9 + (1.9 / np.sin(-(elev + d_elev[ring])) + d_range[ring])
                       * np.sin(elev))
    expected -= np.average(expected, weights=points)
    assert np.ptp(expected) > 50  # uncalibrated: the lasers disagree by centimetres
    assert np.all(np.abs(bias - expected) < 0.1 * np.abs(expected) + 1.0), (bias, expected)
    sections = [r for r in csv.DictReader(open(out / "sections.csv", encoding="utf-8"))
                if float(r["section_m"]) == 10 and 10 <= float(r["s_start_m"]) < 40]
    lane1 = [r for r in sections if r["lane"] == "1"]
    lane2 = [r for r in sections if r["lane"] == "2"]
    np.testing.assert_allclose([float(r["rut_right_mm"]) for r in lane1], 10.0, atol=1.0)
    np.testing.assert_allclose([float(r["rut_left_mm"]) for r in lane1], 8.0, atol=1.0)
    assert max(float(r["rut_max_mm"]) for r in lane2) < 1.0
    assert max(float(r["deformation_area_pct"]) for r in sections) < 5.0
