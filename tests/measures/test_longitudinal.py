# SPDX-License-Identifier: BSD-3-Clause
"""Longitudinal profiles from the fine grid, and the IRI of their noise taken out."""

import numpy as np
import pytest

from roadmetry.measures.iri import iri, less_noise
from roadmetry.measures.profiles import (
    longitudinal,
    longitudinal_noise,
    pass_noise,
    point_values,
    walsh_signs,
)

T = np.arange(-0.5, 0.5, 0.05) + 0.025  # 20 cells of 5 cm across


def _road(n, rng, gd0=64e-6, dx=0.25):
    """An ISO 8608 profile (displacement PSD gd0 (n / 0.1)^-2) of n samples dx apart."""
    f = np.fft.rfftfreq(n, dx)
    amp = np.zeros_like(f)
    band = (f >= 0.01) & (f <= 2.0)
    amp[band] = np.sqrt(2 * gd0 * (f[band] / 0.1) ** -2 * f[1])
    return np.fft.irfft(amp * np.exp(1j * rng.uniform(0, 2 * np.pi, len(f))) * n / 2, n=n)


def test_noise_beside_the_line_sees_no_quadratic_across_only_the_cells_own():
    z = np.zeros((5, len(T)))
    z[:, 0::2], z[:, 1::2] = 0.003, -0.001  # even cells 4 mm above the odd ones
    z[1, :] = np.nan
    # a 50 cm band: the 10 cells at -0.225 .. 0.225 m, their 7 third differences
    # (1, -3, 3, -1) summed with alternating signs: weights (1, -4, 7, -8, 8, -8, 8, -7, 4,
    # -1), sum of squares 388; on the band's heights (-1, 3, -1, ...) mm the sum is -112 mm;
    # the footprint's sample, the 2 cells either side of the line (1/2 each), has sqrt(1/2)
    # of a cell's noise
    got = longitudinal_noise(z, T, np.full(5, 0.0), noise_band_m=0.25)
    assert got[[0, 2, 3, 4]] == pytest.approx([-0.112 / np.sqrt(388) * np.sqrt(0.5)] * 4,
                                              abs=1e-15)
    assert np.isnan(got[1])
    # a band of fewer than four cells: no estimate
    assert np.isnan(longitudinal_noise(z, T, np.full(5, 0.0), noise_band_m=0.05)[0])
    # a surface curving across (cross slope, a rut's flank) and climbing along: no noise
    q = 0.02 * T + 0.08 * T ** 2
    z = np.arange(5)[:, None] * 0.01 + q[None, :]
    assert np.abs(longitudinal_noise(z, T, np.full(5, 0.03))).max() < 1e-15


def test_noise_iri_comes_out_in_quadrature():
    rng = np.random.default_rng(4)
    n = 8000  # 2 km at 0.25 m: 20 segments of 100 m
    road = _road(n, rng)
    sigma_cell = 0.002  # noise of one fine cell's height
    z = road[:, None] + rng.normal(0, sigma_cell, (n, len(T)))
    offsets = np.zeros(n)
    h = longitudinal(z, T, offsets)
    noise = longitudinal_noise(z, T, offsets)
    true = iri(road, 0.25).iri_m_per_km
    measured = iri(h, 0.25).iri_m_per_km
    est = iri(noise, 0.25).iri_m_per_km
    actual = iri(h - road, 0.25).iri_m_per_km  # the noise the profile really carries
    # 2 mm a cell, the mean of the 2 cells either side of the line: 1.4 mm a sample, ~2.3
    # m/km of IRI on its own, 15 % on this road's ~4 m/km; the split of the 6 cells within
    # 15 cm, scaled to the sample's standard error, sees it to 3 % (median of the segments;
    # each segment's estimate scatters by about 10 %, as the noise's own IRI does)
    assert np.median(measured / true) > 1.10
    assert np.median(est / actual) == pytest.approx(1.0, abs=0.03)
    corrected = np.array([less_noise(m, e) for m, e in zip(measured, est)])
    assert np.median(corrected / true) == pytest.approx(1.0, abs=0.03)
    # and no segment further off than it was
    assert np.abs(corrected / true - 1).max() < np.abs(measured / true - 1).max()
    assert less_noise(2.0, np.nan) == 2.0 and less_noise(1.0, 2.0) == 0.0


def test_footprint_is_a_tent_across_the_line_weighted_by_the_points():
    t = np.arange(-0.225, 0.25, 0.05)  # 10 cells across, centres at +-0.025, +-0.075, ...
    z = np.array([[9.0, 9.0, 9.0, 1.0, 2.0, 4.0, 9.0, 9.0, 9.0, 9.0]]) * 1e-3
    counts = np.array([[3, 3, 3, 3, 1, 3, 3, 3, 3, 3]])
    # on a cell's centre: that cell alone (its neighbours at half the footprint weigh 0)
    assert longitudinal(z, t, np.array([-0.025]))[0] == pytest.approx(2e-3, abs=1e-9)
    # between two centres: linear between them, by their points too
    assert longitudinal(z, t, np.array([0.0]))[0] == pytest.approx(3e-3, abs=1e-12)
    got = longitudinal(z, t, np.array([-0.0375]), counts=counts)
    w = np.array([0.25 * 3, 0.75 * 1])  # tent weights 1/4, 3/4 by 3 and 1 points
    assert got[0] == pytest.approx((w @ [1.0, 2.0]) / w.sum() * 1e-3, abs=1e-12)
    # a wider footprint reaches further cells
    assert longitudinal(z, t, np.array([0.0]), footprint_m=0.2)[0] == \
        pytest.approx((0.25 * 1 + 0.75 * 2 + 0.75 * 4 + 0.25 * 9) / 2.0 * 1e-3, abs=1e-12)
    assert np.isnan(longitudinal(np.full((1, 10), np.nan), t, np.zeros(1))[0])


def test_point_values_are_exact_for_cubics_from_their_cell_means():
    dx = 0.25
    edges = np.arange(0.0, 10.0 + 1e-9, dx)
    prim = lambda x: 0.1 * x ** 2 / 2 - 0.02 * x ** 3 / 3 + 0.003 * x ** 4 / 4 + 0.5 * x  # noqa: E731
    means = np.diff(prim(edges)) / dx  # exact cell means of 0.5 + 0.1 x - 0.02 x^2 + 0.003 x^3
    centre = edges[:-1] + dx / 2
    exact = 0.5 + 0.1 * centre - 0.02 * centre ** 2 + 0.003 * centre ** 3
    got = point_values(means)
    assert np.abs(got[1:-1] - exact[1:-1]).max() < 1e-12
    assert np.abs(means[1:-1] - exact[1:-1]).max() > 1e-4  # the means themselves are not
    # at the ends and next to a gap, the cell's own mean
    means[10] = np.nan
    got = point_values(means)
    assert got[0] == means[0] and got[9] == means[9] and got[11] == means[11]
    assert np.isnan(got[10])


def test_point_values_give_the_iri_of_the_profile_not_of_its_cell_means():
    rng = np.random.default_rng(7)
    fine = 0.01
    n = 200_000  # 2 km at 1 cm
    road = _road(n, rng, dx=fine)
    per = 25  # 25 cm cells
    means = road[: n // per * per].reshape(-1, per).mean(axis=1)
    points = road[per // 2::per][: len(means)]  # the profile at the cells' centres
    truth = iri(points, 0.25).iri_m_per_km
    of_means = iri(means, 0.25).iri_m_per_km
    of_points = iri(point_values(means), 0.25).iri_m_per_km
    # on an ISO 8608 road of wavelengths 0.5-100 m (none shorter, so 25 cm samples
    # alias nothing) the cell means lose 1.8 % of the IRI; their point values, 0.2 %
    assert np.median(of_means / truth) < 0.99
    assert np.median(of_points / truth) == pytest.approx(1.0, abs=0.005)


def test_walsh_signs_are_orthogonal_and_never_keep_the_road():
    for n in (2, 3, 4, 5, 8):
        w = walsh_signs(n)
        m = w.shape[0] + 1
        assert m >= n and m & (m - 1) == 0  # the least power of two at least n
        full = np.vstack([np.ones(n), w])
        assert full.T @ full == pytest.approx(m * np.eye(n))  # columns orthogonal
    assert walsh_signs(4).tolist() == [[1, -1, 1, -1], [1, 1, -1, -1], [1, -1, -1, 1]]


def test_pass_noise_sees_what_each_pass_got_wrong_as_a_whole():
    rng = np.random.default_rng(11)
    n = 8000  # 2 km at 0.25 m
    road = _road(n, rng)
    # a random error smooth over about a metre (a Gaussian of 0.5 m standard deviation)
    kernel = np.exp(-0.5 * (np.arange(-8, 9) * 0.5) ** 2)
    zs, cs, actual_sum, total = [], [], 0.0, 0.0
    for p, (sigma, pts) in enumerate([(0.002, 3), (0.003, 2), (0.002, 4), (0.004, 2)]):
        # each pass: its points' white noise, and a height error of its own that wanders
        # along the road (its pose), the same across the lane
        drift = np.convolve(rng.normal(size=n), kernel, mode="same")
        drift *= 0.003 / drift.std()
        c = np.full((n, len(T)), float(pts))
        z = road[:, None] + drift[:, None] + rng.normal(0, sigma / np.sqrt(pts), (n, len(T)))
        zs.append(z)
        cs.append(c)
        actual_sum = actual_sum + c * z
        total = total + c
    combined = actual_sum / total  # the cells' count-weighted mean, as the passes combine
    offsets = np.zeros(n)
    h = longitudinal(combined, T, offsets, counts=total)
    rows = pass_noise(zs, cs, T, offsets)
    assert rows.shape == (3, n)
    est = np.sqrt(np.mean([iri(r, 0.25).iri_m_per_km ** 2 for r in rows], axis=0))
    actual = iri(h - road, 0.25).iri_m_per_km  # the noise the combined profile carries
    beside = iri(longitudinal_noise(combined, T, offsets, counts=total), 0.25).iri_m_per_km
    # beside the line sees only the points' noise, not the passes' own errors
    assert np.median(beside / actual) < 0.75
    assert np.median(est / actual) == pytest.approx(1.0, abs=0.05)
    measured = iri(h, 0.25).iri_m_per_km
    true = iri(road, 0.25).iri_m_per_km
    corrected = np.array([less_noise(m, e) for m, e in zip(measured, est)])
    assert np.median(measured / true) > 1.05
    assert np.median(corrected / true) == pytest.approx(1.0, abs=0.02)
    # one pass: nothing to compare
    assert pass_noise(zs[:1], cs[:1], T, offsets).shape == (0, n)
