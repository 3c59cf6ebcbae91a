# SPDX-License-Identifier: BSD-3-Clause
"""Longitudinal profiles from the fine grid, and the IRI of their noise taken out."""

import numpy as np
import pytest

from roadmetry.analysis import _less_noise
from roadmetry.iri import iri
from roadmetry.profiles import longitudinal, longitudinal_noise

T = np.arange(-0.5, 0.5, 0.05) + 0.025  # 20 cells of 5 cm across


def _road(n, rng, gd0=64e-6, dx=0.25):
    """An ISO 8608 profile (displacement PSD gd0 (n / 0.1)^-2) of n samples dx apart."""
    f = np.fft.rfftfreq(n, dx)
    amp = np.zeros_like(f)
    band = (f >= 0.01) & (f <= 2.0)
    amp[band] = np.sqrt(2 * gd0 * (f[band] / 0.1) ** -2 * f[1])
    return np.fft.irfft(amp * np.exp(1j * rng.uniform(0, 2 * np.pi, len(f))) * n / 2, n=n)


def test_split_band_sees_what_differs_between_neighbouring_cells():
    z = np.zeros((4, len(T)))
    z[:, 0::2], z[:, 1::2] = 0.003, -0.001  # even cells 4 mm above the odd ones
    z[1, :] = np.nan
    got = longitudinal_noise(z, T, np.full(4, 0.0), band_m=0.25)
    assert got[[0, 2, 3]] == pytest.approx([0.002] * 3, abs=1e-15)
    assert np.isnan(got[1])
    # a band holding cells of one parity only: no estimate
    assert np.isnan(longitudinal_noise(z, T, np.full(4, 0.025), band_m=0.01)[0])


def test_noise_iri_comes_out_in_quadrature():
    rng = np.random.default_rng(4)
    n = 8000  # 2 km at 0.25 m: 20 segments of 100 m
    road = _road(n, rng)
    sigma_cell = 0.004  # noise of one fine cell's height
    z = road[:, None] + rng.normal(0, sigma_cell, (n, len(T)))
    offsets = np.zeros(n)
    h = longitudinal(z, T, offsets, band_m=0.25)
    noise = longitudinal_noise(z, T, offsets, band_m=0.25)
    true = iri(road, 0.25).iri_m_per_km
    measured = iri(h, 0.25).iri_m_per_km
    est = iri(noise, 0.25).iri_m_per_km
    actual = iri(h - road, 0.25).iri_m_per_km  # the noise the profile really carries
    # 4 mm a cell, the median of 11: 1.5 mm a sample, ~2.3 m/km of IRI on its own, 15 % on
    # this road's ~4 m/km; the split band sees it to 0.1 % (median of the segments; each
    # segment's estimate scatters by about 10 %, as the noise's own IRI does)
    assert np.median(measured / true) > 1.10
    assert np.median(est / actual) == pytest.approx(1.0, abs=0.03)
    corrected = np.array([_less_noise(m, e) for m, e in zip(measured, est)])
    assert np.median(corrected / true) == pytest.approx(1.0, abs=0.03)
    # and no segment further off than it was
    assert np.abs(corrected / true - 1).max() < np.abs(measured / true - 1).max()
    assert _less_noise(2.0, np.nan) == 2.0 and _less_noise(1.0, 2.0) == 0.0
