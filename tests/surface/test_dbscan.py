"""Grid DBSCAN against scikit-learn's on the same input; the drone study's eq. 15."""

import numpy as np
import pytest
from sklearn.cluster import DBSCAN

from roadmetry.surface.dbscan import dbscan, height_weight


def blobs(rng, n, dim, spread=1.0):
    centres = rng.uniform(0, 30, (8, dim))
    parts = [c + rng.normal(0, spread, (n // 16, dim)) for c in centres]
    return np.concatenate(parts + [rng.uniform(0, 30, (n // 2, dim))])


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("eps, min_samples", [(0.5, 5), (0.8, 3), (0.3, 1), (2.0, 20)])
def test_same_labels_as_scikit_learn(dim, eps, min_samples):
    p = blobs(np.random.default_rng(dim * 10 + min_samples), 4000, dim)
    expected = DBSCAN(eps=eps, min_samples=min_samples).fit(p).labels_
    np.testing.assert_array_equal(dbscan(p, eps, min_samples), expected)


def test_border_point_goes_to_the_first_cluster_found():
    # two clusters of 3 core points each; the point at x = 1.5 is within eps of a core
    # point of both but has only 3 neighbours itself (min_samples 4): a border point
    p = np.array([[0.0, 0], [0.5, 0], [1.0, 0], [2.0, 0], [2.5, 0], [3.0, 0], [1.5, 0]])
    got = dbscan(p, 0.55, 3)
    assert got.tolist() == DBSCAN(eps=0.55, min_samples=3).fit(p).labels_.tolist()
    assert got[-1] == got[0]


def test_all_noise_and_empty():
    p = np.array([[0.0, 0.0], [10.0, 0.0]])
    assert dbscan(p, 1.0, 2).tolist() == [-1, -1]
    assert dbscan(np.zeros((0, 3)), 1.0, 2).size == 0


def test_height_weight_equalises_the_variances():
    rng = np.random.default_rng(0)
    x, y, z = rng.uniform(0, 4, 500), rng.uniform(0, 2, 500), rng.normal(0, 0.01, 500)
    w = height_weight(x, y, z)
    assert np.var(w * z) == pytest.approx(np.var(x) + np.var(y), rel=1e-12)
    assert height_weight(x, y, 100 * x) == 1.0  # already dominant: left alone
