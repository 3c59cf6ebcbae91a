# SPDX-License-Identifier: BSD-3-Clause
"""Cloud-to-cloud comparison (roadmetry.network.cloudcompare, `roadmetry compare-clouds`): ICP
recovers a known motion, the distances are the noise put in, densities count exactly; on a
real laser scan of a pothole cast and through the command."""

import json

import laspy
import numpy as np
import pytest
from conftest import DATA
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.errors import InputError
from roadmetry.network.cloudcompare import density_per_cm2, distances, icp, read_xyz

CAST = DATA / "pothole-casts" / "model3_model_1.ply"


def _surface(x, y):
    """A patch of pavement with relief to hold ICP: waves, a rut and a 12 cm curb."""
    return 0.02 * np.sin(2 * np.pi * x / 1.3) * np.cos(2 * np.pi * y / 0.9) \
        - 0.015 * np.exp(-((y - 1.0) / 0.3) ** 2) + 0.12 * (y > 3.0)


def _grid(step, offset=0.0, size=(4.0, 4.0)):
    x, y = np.meshgrid(np.arange(offset, size[0], step), np.arange(offset, size[1], step))
    x, y = x.ravel(), y.ravel()
    return np.column_stack([x, y, _surface(x, y)])


def _moved(points, rotvec, shift):
    r = Rotation.from_rotvec(rotvec)
    return r.apply(points) + shift


def test_icp_recovers_a_known_motion_and_the_distances_are_the_noise():
    rng = np.random.default_rng(0)
    b = _grid(0.01)
    a_true = _grid(0.02, offset=0.005)
    a_true[:, 2] += rng.normal(0, 0.001, len(a_true))  # 1 mm of noise
    rotvec, shift = np.radians([0.2, -0.1, 0.3]), np.array([0.03, -0.02, 0.01])
    a = _moved(a_true, rotvec, shift)
    fit = icp(a, b, max_points=20_000, seed=1)
    assert fit.converged and fit.iterations < 10
    back = a @ fit.transform[:3, :3].T + fit.transform[:3, 3]
    # every point back where it was: 0.02 mm in height, 0.2-0.3 mm in plan (the waves, the
    # rut and the curb hold it there)
    assert np.abs(back - a_true)[:, 2].max() < 1e-4
    assert np.linalg.norm((back - a_true)[:, :2], axis=1).max() < 1e-3
    d = distances(back, b)
    inner = (a_true[:, 1] > 0.1) & (a_true[:, 1] < 3.9) & (np.abs(a_true[:, 1] - 3.0) > 0.05) \
        & (a_true[:, 0] > 0.1) & (a_true[:, 0] < 3.9)
    assert np.mean(d["c2plane_m"][inner]) == pytest.approx(0.0, abs=2e-4)
    assert np.std(d["c2plane_m"][inner]) == pytest.approx(0.001, rel=0.15)
    # to the nearest point the spacing of B adds in: half the 1 cm diagonal at most
    assert np.median(d["c2c_m"][inner]) > np.median(np.abs(d["c2plane_m"][inner]))
    assert d["c2c_m"].max() < 0.05


def test_density_counts():
    b = _grid(0.01)  # one point per cm2
    got = density_per_cm2(b[:, :2], box=(1.0, 1.0, 2.0, 1.5))
    assert got["points"] == 5000 and got["points_per_cm2"] == pytest.approx(1.0)
    assert density_per_cm2(b[:, :2])["points_per_cm2"] == pytest.approx(1.0)
    with pytest.raises(InputError, match="is empty"):
        density_per_cm2(b[:, :2], box=(1.0, 1.0, 0.5, 2.0))


def test_real_cast_scan_against_itself_moved():
    """The laser scan of a pothole cast (its units millimetres, 76 x 75 x 24): half its
    points, turned by 1 degree and moved by 2 / 1 / -0.5 units with 0.02 of noise,
    registered back onto the whole scan."""
    pts, _ = read_xyz(CAST)
    rng = np.random.default_rng(3)
    half = pts[rng.random(len(pts)) < 0.5]
    rotvec, shift = np.radians([0.0, 0.0, 1.0]), np.array([2.0, 1.0, -0.5])
    centre = half.mean(axis=0)
    a = _moved(half - centre, rotvec, shift) + centre
    a += rng.normal(0, 0.02, a.shape)
    fit = icp(a, pts, seed=0)
    back = a @ fit.transform[:3, :3].T + fit.transform[:3, 3]
    err = np.linalg.norm(back - half, axis=1)
    assert fit.converged and fit.rotation_deg == pytest.approx(1.0, abs=0.02)
    assert np.median(err) < 0.05


def _laz(path, xyz):
    h = laspy.LasHeader(point_format=3, version="1.2")
    h.scales = [0.0001] * 3
    h.offsets = np.floor(xyz.min(axis=0))
    las = laspy.LasData(h)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    las.write(path)


def test_compare_clouds_command(tmp_path):
    rng = np.random.default_rng(0)
    b = _grid(0.01) + [1000.0, 2000.0, 10.0]
    a = _grid(0.02, offset=0.005) + [1000.0, 2000.0, 10.0]
    a[:, 2] += rng.normal(0, 0.001, len(a)) + 0.002  # 2 mm above
    _laz(tmp_path / "a.laz", a)
    _laz(tmp_path / "b.laz", b)
    run = CliRunner().invoke(app, ["compare-clouds", str(tmp_path / "a.laz"),
                                   str(tmp_path / "b.laz"), "-o", str(tmp_path / "c"),
                                   "--no-icp", "--area", "1001,2001,1002,2002"])
    assert run.exit_code == 0, run.output
    res = json.loads((tmp_path / "c" / "compare_clouds.json").read_text())
    assert "icp" not in res and res["points_a"] == len(a)
    assert res["c2plane"]["median_m"] == pytest.approx(0.002, abs=3e-4)
    assert res["density_b"]["points_per_cm2"] == pytest.approx(1.0)
    assert res["density_a"]["points_per_cm2"] == pytest.approx(0.25)
    assert res["density_ratio"] == pytest.approx(0.25)
    hist = (tmp_path / "c" / "distance_histogram.csv").read_text().splitlines()
    assert hist[0] == "measure,lower_m,upper_m,points" and len(hist) == 101
    # an existing output is kept
    again = CliRunner().invoke(app, ["compare-clouds", str(tmp_path / "a.laz"),
                                     str(tmp_path / "b.laz"), "-o", str(tmp_path / "c")])
    assert again.exit_code == 2 and "--overwrite" in again.stderr
    # clouds of two places
    _laz(tmp_path / "far.laz", b + [500.0, 0.0, 0.0])
    far = CliRunner().invoke(app, ["compare-clouds", str(tmp_path / "a.laz"),
                                   str(tmp_path / "far.laz"), "-o", str(tmp_path / "d")])
    assert far.exit_code == 2 and "do not overlap" in far.stderr
    assert not (tmp_path / "d").exists()
    bad = CliRunner().invoke(app, ["compare-clouds", str(tmp_path / "a.laz"),
                                   str(tmp_path / "b.laz"), "-o", str(tmp_path / "e"),
                                   "--area", "1,2,3"])
    assert bad.exit_code == 2 and "four numbers" in bad.stderr
