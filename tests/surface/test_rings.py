"""Per-laser height biases from the road (self-calibration), on synthetic points with known
biases."""

import numpy as np
import pytest

from roadmetry.surface.rings import RingSums, ring_biases


def _road(rng, n, bias, pass_offset):
    s = rng.uniform(0, 50, n)
    t = rng.uniform(-4, 4, n)
    ring = rng.integers(0, len(bias), n)
    z = 10 + 0.02 * s - 0.025 * np.abs(t) + 0.004 * np.sin(s) + bias[ring] + pass_offset \
        + rng.normal(0, 0.01, n)
    return s, t, z, ring


def test_biases_recovered_with_pass_offsets_and_a_car():
    # 16 lasers with biases of 15 mm (std), two passes 10 mm apart in height, 1 cm noise, and
    # a car roof 1.5 m up that five lasers see: the biases come back within 0.5 mm, the
    # passes' difference within 0.5 mm
    rng = np.random.default_rng(0)
    bias = rng.normal(0, 0.015, 16)
    sums = RingSums(0.5, 0.25)
    for k, offset in enumerate((0.0, 0.010)):
        s, t, z, ring = _road(rng, 300_000, bias, offset)
        z[(s > 20) & (s < 24) & (t > 1) & (t < 3) & (ring < 5)] += 1.5
        half = len(s) // 2  # in two chunks, as the cloud is read
        sums.add(s[:half], t[:half], z[:half], ring[:half], np.full(half, k))
        sums.add(s[half:], t[half:], z[half:], ring[half:], np.full(len(s) - half, k))
    cal = ring_biases(*sums.means())
    assert list(cal.lasers) == list(range(16))
    true = bias - np.average(bias, weights=cal.points)
    np.testing.assert_allclose(cal.bias_m, true, atol=0.0005)
    assert cal.pass_offset_m[1] - cal.pass_offset_m[0] == pytest.approx(0.010, abs=0.0005)
    assert np.average(cal.bias_m, weights=cal.points) == pytest.approx(0.0, abs=1e-9)
    assert cal.residual_m < 0.006  # a cell's mean of ~6 points, and the road's slope in it
    # each point's bias, by its laser; an unknown laser is left alone
    np.testing.assert_allclose(cal.of(np.array([3, 15, 99])), [cal.bias_m[3], cal.bias_m[15], 0])


def test_cells_seen_by_one_laser_say_nothing():
    # two lasers that never share a cell: no bias can be told from the road's height
    rng = np.random.default_rng(1)
    s = rng.uniform(0, 20, 20_000)
    t = np.where(np.arange(20_000) % 2 == 0, -2.0, 2.0) + rng.uniform(-0.1, 0.1, 20_000)
    ring = (t > 0).astype(int)
    z = np.where(ring == 1, 0.03, 0.0)
    sums = RingSums()
    sums.add(s, t, z, ring)
    cal = ring_biases(*sums.means())
    assert len(cal.lasers) == 0


def test_unique_rows_by_one_key_as_numpy_sorts_rows():
    from roadmetry.surface.rings import _unique_rows

    rng = np.random.default_rng(2)
    keys = np.column_stack([rng.integers(-5_000, 900_000, 200_000),
                            rng.integers(0, 64, 200_000), rng.integers(0, 3, 200_000)])
    for k in (keys, keys * np.array([1, 1, 2 ** 40])):  # one key per row, and too wide for it
        u, inv = _unique_rows(k)
        ref, ref_inv = np.unique(k, axis=0, return_inverse=True)
        np.testing.assert_array_equal(u, ref)
        np.testing.assert_array_equal(inv, ref_inv.ravel())
