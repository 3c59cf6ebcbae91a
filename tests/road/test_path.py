"""Paths: the formats, cleaning as in the car-roof study, passes and gaps."""

import json

import numpy as np
import pytest

from roadmetry.errors import PathError
from roadmetry.road.path import (
    RoadPath,
    assign_passes,
    clean_path,
    read_path,
    reversal_splits,
    thin_poses,
)


def _tum(path, t, xy, z=None):
    z = np.zeros(len(t)) if z is None else z
    q = np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1))
    np.savetxt(path, np.column_stack([t, xy, z, q]), header="t x y z qx qy qz qw")


def test_tum_trajectory(tmp_path):
    t = np.arange(10) * 0.1
    xy = np.column_stack([t * 5.6, np.zeros(10)])
    f = tmp_path / "traj.txt"
    _tum(f, t, xy, z=np.full(10, 1.9))
    p = read_path(f)
    assert p.kind == "trajectory" and len(p) == 10
    np.testing.assert_allclose(p.xy, xy)
    np.testing.assert_allclose(p.time_s, t)
    np.testing.assert_allclose(p.rpy_rad, 0.0, atol=1e-12)


def test_kitti_poses_with_timestamps(tmp_path):
    yaw = np.deg2rad(30.0)
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    rows = [np.hstack([rot, [[i * 2.0], [i * 1.0], [0.5]]]).ravel() for i in range(5)]
    f = tmp_path / "poses.txt"
    np.savetxt(f, np.array(rows))
    times = tmp_path / "times.txt"
    np.savetxt(times, np.arange(5) * 0.1)
    p = read_path(f, timestamps=times)
    assert p.xy[3].tolist() == [6.0, 3.0]
    assert p.time_s[4] == pytest.approx(0.4)
    assert p.rpy_rad[0, 2] == pytest.approx(yaw)
    np.savetxt(times, np.arange(4) * 0.1)
    with pytest.raises(PathError, match="4 timestamps for 5 poses"):
        read_path(f, timestamps=times)


def test_ouster_kitti_pose_file_is_read():
    from conftest import DATA

    p = read_path(DATA / "ouster" / "OS-1-128_v2.3.0_1024x10_lb_n3_poses_kitti.txt")
    assert len(p) == 3 and p.kind == "trajectory" and p.time_s is None
    assert p.xy[1].tolist() == pytest.approx([0.2454105091588855, -6.861555407189934633e-03])
    assert p.z[2] == pytest.approx(-5.543355931162466e-04)


def test_csv_trajectory_and_centreline(tmp_path):
    f = tmp_path / "traj.csv"
    f.write_text("time,x,y,z,roll,pitch,yaw\n0,0,0,0,0,0,90\n1,0,5,0,0,0,90\n")
    p = read_path(f)
    assert p.kind == "trajectory" and p.rpy_rad[0, 2] == pytest.approx(np.pi / 2)
    g = tmp_path / "line.csv"
    g.write_text("x,y\n0,0\n10,0\n")
    assert read_path(g).kind == "centreline"
    bad = tmp_path / "bad.csv"
    bad.write_text("e,n\n0,0\n")
    with pytest.raises(PathError, match="naming the columns x and y"):
        read_path(bad)


def test_geojson_and_geopackage_centrelines(tmp_path):
    import pyogrio.raw
    import shapely

    line = shapely.LineString([(0, 0), (10, 0), (20, 5)])
    for name, driver in (("c.geojson", "GeoJSON"), ("c.gpkg", "GPKG")):
        f = tmp_path / name
        pyogrio.raw.write(f, np.array([shapely.to_wkb(line)], dtype=object), {}, [], [],
                          driver=driver, geometry_type="LineString", crs="EPSG:28992")
        p = read_path(f)
        assert p.kind == "centreline" and p.xy.tolist() == [[0, 0], [10, 0], [20, 5]]
        assert p.crs.to_epsg() == 28992


def test_vector_file_with_separate_lines_is_refused(tmp_path):
    f = tmp_path / "two.geojson"
    f.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": {"type": "LineString",
                                                            "coordinates": [[0, 0], [1, 0]]}},
        {"type": "Feature", "properties": {}, "geometry": {"type": "LineString",
                                                            "coordinates": [[5, 5], [6, 5]]}}]}))
    with pytest.raises(PathError, match="2 separate lines"):
        read_path(f)


def test_lines_that_continue_are_chained(tmp_path):
    f = tmp_path / "two.geojson"
    f.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": {"type": "LineString",
                                                            "coordinates": [[0, 0], [10, 0]]}},
        {"type": "Feature", "properties": {}, "geometry": {"type": "LineString",
                                                            "coordinates": [[20, 0], [10, 0]]}}]}))
    assert read_path(f).xy[:, 0].tolist() == [0, 10, 20]


def test_thinning_keeps_poses_1_5_m_apart():
    # A car stopping at a light: many poses at the same place.
    xy = np.array([[0, 0], [1.0, 0], [1.6, 0], [1.6, 0], [1.61, 0], [2.0, 0], [3.2, 0], [5, 0]])
    assert thin_poses(xy, min_spacing_m=1.5).tolist() == [0, 2, 6, 7]


def test_u_turn_splits_into_two_passes():
    # 100 m east, a 6 m radius U-turn, 100 m back west; poses every 0.5 m.
    out = np.column_stack([np.arange(0, 100, 0.5), np.zeros(200)])
    th = np.linspace(-np.pi / 2, np.pi / 2, 40)
    turn = np.column_stack([100 + 6 * np.cos(th), 6 + 6 * np.sin(th)])
    back = np.column_stack([np.arange(100, 0, -0.5), np.full(200, 12.0)])
    xy = np.vstack([out, turn, back])
    p = RoadPath(xy, time_s=np.arange(len(xy)) * 0.1)
    cleaned = clean_path(p)
    assert len(cleaned.passes) == 2
    first, second = cleaned.passes
    assert first.xy[0, 0] == 0 and np.max(first.xy[:, 0]) == pytest.approx(106, abs=0.1)
    assert second.xy[-1, 0] == pytest.approx(0.5, abs=1.6) and second.xy[-1, 1] == 12.0
    assert first.length_m > 100 and second.length_m > 100


def test_direction_reversal_without_turning():
    # Driving 50 m forward, then backing up 30 m on the same line.
    xy = np.column_stack([np.concatenate([np.arange(0, 50, 2.0), np.arange(48, 18, -2.0)]),
                          np.zeros(40)])
    assert reversal_splits(xy) == [24]


def test_gentle_curves_are_not_reversals():
    th = np.linspace(0, np.pi, 200)  # a 180 degree bend of radius 50 m over 157 m
    xy = np.column_stack([50 * np.cos(th), 50 * np.sin(th)])
    assert reversal_splits(xy) == []


def test_gaps_are_reported():
    xy = np.column_stack([np.concatenate([np.arange(0, 30, 2.0), np.arange(60, 90, 2.0)]),
                          np.zeros(30)])
    t = np.arange(30) * 0.2
    t[15:] += 5.0
    cleaned = clean_path(RoadPath(xy, time_s=t))
    (gap,) = cleaned.gaps[0]
    assert gap.distance_m == pytest.approx(32.0) and gap.duration_s == pytest.approx(5.2)
    assert gap.station_m == pytest.approx(28.0)


def test_fewer_than_two_distinct_poses():
    with pytest.raises(PathError, match="fewer than 2 distinct poses"):
        clean_path(RoadPath(np.array([[0.0, 0], [0.3, 0], [0.1, 0.1]])))


def test_points_are_assigned_to_passes_by_time():
    a = RoadPath(np.array([[0.0, 0], [10, 0]]), time_s=np.array([0.0, 10.0]))
    b = RoadPath(np.array([[10.0, 0], [0, 0]]), time_s=np.array([20.0, 30.0]))
    assert assign_passes(np.array([5.0, 15.0, 25.0]), [a, b]).tolist() == [0, -1, 1]
