"""Ride-quality tools on sinusoids and synthetic ISO 8608 profiles with known answers."""

import numpy as np
import pytest

from roadmetry.errors import ConfigError, InputError
from roadmetry.measures.ride import (
    butterworth,
    iso8608_class,
    moving_average,
    profile_psd,
    rolling_straightedge,
)

DX = 0.05
X = np.arange(0, 2000, DX)


def sine(wavelength, amplitude=0.002, phase=0.3):
    return amplitude * np.sin(2 * np.pi * X / wavelength + phase)


def test_psd_of_a_sinusoid_integrates_to_its_variance():
    h = sine(12.5, 0.003)
    n, g = profile_psd(h, DX, segment_m=200.0)
    assert n[np.argmax(g)] == pytest.approx(1 / 12.5, abs=1 / 200)
    variance = np.trapezoid(g, n)
    assert variance == pytest.approx(0.003 ** 2 / 2, rel=0.02)


def _iso_profile(gd0, rng, n0=0.1):
    # random phases, each frequency's amplitude from Gd(n) = Gd0 (n / n0)^-2 (inverse FFT
    # of a_k e^{i phi_k}: h_j = sum_k a_k cos(2 pi k j / N + phi_k))
    size = len(X)
    n = np.fft.rfftfreq(size, DX)
    dn = n[1]
    amp = np.zeros_like(n)
    band = (n >= 0.01) & (n <= 3.0)
    amp[band] = np.sqrt(2 * gd0 * (n[band] / n0) ** -2 * dn)
    coeff = amp * np.exp(1j * rng.uniform(0, 2 * np.pi, len(n))) * size / 2
    return np.fft.irfft(coeff, n=size)


@pytest.mark.parametrize("gd0,klass", [(16e-6, "A"), (64e-6, "B"), (1024e-6, "D")])
def test_iso8608_class_of_synthetic_roads(gd0, klass, rng):
    n, g = profile_psd(_iso_profile(gd0, rng), DX, segment_m=200.0)
    fitted, got = iso8608_class(n, g)
    assert fitted == pytest.approx(gd0, rel=0.15)
    assert got == klass


def test_butterworth_pass_stop_and_cut_off():
    for wavelength, expected in ((100.0, 1.0), (2.0, 0.0)):
        out = butterworth(sine(wavelength), DX, kind="low", cutoff_m=10.0)
        gain = np.std(out[5000:-5000]) / np.std(sine(wavelength)[5000:-5000])
        assert gain == pytest.approx(expected, abs=0.01)
    # zero phase: forward and backward, so half the amplitude at the cut-off
    at_cut = butterworth(sine(10.0), DX, kind="low", cutoff_m=10.0)
    assert np.std(at_cut[5000:-5000]) / np.std(sine(10.0)[5000:-5000]) == pytest.approx(
        0.5, abs=0.01)
    assert np.argmax(at_cut[5000:5200]) == np.argmax(sine(10.0)[5000:5200])  # no shift
    high = butterworth(sine(100.0) + sine(2.0), DX, kind="high", cutoff_m=10.0)
    np.testing.assert_allclose(high[5000:-5000], sine(2.0)[5000:-5000], atol=2e-5)
    band = butterworth(sine(200.0) + sine(10.0) + sine(0.5), DX, kind="band",
                       cutoff_m=(2.0, 50.0))
    np.testing.assert_allclose(band[5000:-5000], sine(10.0)[5000:-5000], atol=1e-4)
    with pytest.raises(ConfigError, match="longer than two samples"):
        butterworth(sine(10.0), DX, kind="low", cutoff_m=0.05)


def test_moving_average_gain_and_gaps():
    k = 21  # 1.05 m base at 5 cm
    for wavelength in (3.0, 7.5, 20.0):
        out = moving_average(sine(wavelength), DX, base_m=k * DX)
        gain = np.sin(np.pi * k * DX / wavelength) / (k * np.sin(np.pi * DX / wavelength))
        np.testing.assert_allclose(out[100:-100], gain * sine(wavelength)[100:-100], atol=1e-12)
    gap = sine(10.0)
    gap[1000] = np.nan
    out = moving_average(gap, DX, base_m=k * DX)
    assert np.isnan(out[990:1011]).all() and np.isfinite(out[[989, 1011]]).all()


@pytest.mark.parametrize("wavelength", [3.0, 6.0, 4.2])
def test_rolling_straightedge_mid_point_deviation(wavelength):
    # d(x) = h(x) - (h(x - L/2) + h(x + L/2)) / 2 = A sin(kx) (1 - cos(k L / 2))
    L, A = 3.0, 0.002
    d = rolling_straightedge(sine(wavelength, A), DX, length_m=L)
    k = 2 * np.pi / wavelength
    expected = (1 - np.cos(k * L / 2)) * sine(wavelength, A)
    half = int(round(L / 2 / DX))
    np.testing.assert_allclose(d[half:-half], expected[half:-half], atol=1e-12)
    assert np.isnan(d[:half]).all()


def test_bad_profiles_for_ride_tools():
    with pytest.raises(InputError, match="NaN"):
        profile_psd(np.array([0.0, np.nan, 0.0, 0.0, 0.0]), 0.25)
    with pytest.raises(ConfigError, match="does not fit"):
        rolling_straightedge(np.zeros(10), 0.25, length_m=3.0)
    with pytest.raises(ConfigError, match="use low, high or band"):
        butterworth(np.zeros(100), 0.25, kind="notch", cutoff_m=5.0)
