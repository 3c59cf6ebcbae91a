"""Centreline derived from the points of one corridor."""

import numpy as np
import pytest

from roadmetry.errors import PathError
from roadmetry.road.centreline import derive_centreline, occupancy
from roadmetry.road.frame import RoadFrame


def _corridor(rng, n=150_000):
    # An L-shaped road 8 m wide: 60 m east along y = 0, then 40 m north along x = 60.
    s = rng.uniform(0, 100, n)
    t = rng.uniform(-4, 4, n)
    return np.where(s < 60, s, 60 + t), np.where(s < 60, t, s - 60)


def test_l_corridor_centreline(rng):
    x, y = _corridor(rng)
    keys, counts = occupancy(x, y, cell_m=1.0, origin=(-10.0, -10.0))
    line = derive_centreline(keys, counts, origin=(-10.0, -10.0))
    xy = line.xy
    east = xy[(xy[:, 0] > 5) & (xy[:, 0] < 45)]  # a road width away from the corner
    north = xy[(xy[:, 1] > 15) & (xy[:, 1] < 35)]
    assert len(east) > 10 and len(north) > 5
    assert np.abs(east[:, 1]).max() < 0.3  # within 30 cm of the true centre
    assert np.abs(north[:, 0] - 60).max() < 0.3
    # The frame along it takes every point of the straight parts.
    frame = RoadFrame.from_path(xy, interpolation="linear", half_width_m=5.0)
    _, t, ok = frame.to_road(x, y)
    straight = (x > 3) & (x < 50) | (y > 12) & (y < 37)
    assert ok[straight].mean() == 1.0


def test_junction_is_refused(rng):
    x, y = _corridor(rng)
    x = np.concatenate([x, rng.uniform(20, 24, 40_000)])
    y = np.concatenate([y, rng.uniform(-30, -4, 40_000)])
    keys, counts = occupancy(x, y, cell_m=1.0, origin=(-10.0, -40.0))
    with pytest.raises(PathError, match="branches"):
        derive_centreline(keys, counts, origin=(-10.0, -40.0))


def test_two_separate_roads_are_refused(rng):
    x, y = _corridor(rng)
    x = np.concatenate([x, rng.uniform(0, 50, 50_000)])
    y = np.concatenate([y, rng.uniform(40, 48, 50_000)])
    keys, counts = occupancy(x, y, cell_m=1.0, origin=(-10.0, -10.0))
    with pytest.raises(PathError, match="separate pieces"):
        derive_centreline(keys, counts, origin=(-10.0, -10.0))
