"""MCI forms, minimum and thresholds; flatness sigma of analytic profiles."""

import numpy as np
import pytest

from roadmetry.errors import ConfigError, InputError
from roadmetry.measures.mci import mci, rating
from roadmetry.measures.ride import flatness_sigma_mm


def test_mci_forms_by_hand():
    # C = 10 %, D = 20 mm, sigma = 3 mm: C^0.3 = 1.995262, D^0.7 = 8.141810,
    # sigma^0.2 = 1.245731 (powers worked out separately)
    m = mci(10.0, 20.0, 3.0)
    assert m.mci_full == pytest.approx(10 - 1.48 * 1.995262 - 0.29 * 8.141810
                                       - 0.47 * 1.245731, abs=1e-5)
    assert m.mci0 == pytest.approx(10 - 1.51 * 1.995262 - 0.30 * 8.141810, abs=1e-5)
    assert m.mci1 == pytest.approx(10 - 2.23 * 1.995262, abs=1e-5)
    assert m.mci2 == pytest.approx(10 - 0.54 * 8.141810, abs=1e-5)
    assert m.mci == pytest.approx(min(m.mci_full, m.mci0, m.mci1, m.mci2))
    assert m.mci == pytest.approx(4.1004, abs=1e-4)  # the full form is the smallest here
    assert m.rating == "watch"  # above 4, not above 5


def test_mci_without_flatness_and_the_thresholds():
    assert np.isnan(mci(5.0, 10.0).mci_full)
    assert mci(0.0, 0.0).mci == 10.0
    assert mci(0.0, 40.0).mci == pytest.approx(10 - 0.54 * 40 ** 0.7)  # ruts alone: MCI2
    assert [rating(v) for v in (2.0, 3.0, 3.5, 4.0, 4.5, 5.0, 5.1)] == \
        ["repair urgently", "repair urgently", "repair", "repair", "watch", "watch", "good"]
    # worse distress never raises the index
    values = [mci(c, 15.0, 2.0).mci for c in (0, 1, 5, 20, 50)]
    assert values == sorted(values, reverse=True)


@pytest.mark.parametrize("args", [(-1.0, 0.0), (0.0, float("nan")), (120.0, 0.0),
                                  (0.0, 0.0, -2.0)])
def test_mci_bad_values(args):
    with pytest.raises(InputError):
        mci(*args)


@pytest.mark.parametrize("wavelength_m", [4.0, 7.0, 11.0])
def test_flatness_sigma_of_a_sinusoid(wavelength_m):
    # a 3 m profilometer reads A (1 - cos(2 pi 1.5 / L)) sin(...): sigma is that over sqrt 2
    dx = 0.01
    x = np.arange(0, 2000, dx)
    a = 0.002
    expected = 1000 * a * (1 - np.cos(2 * np.pi * 1.5 / wavelength_m)) / np.sqrt(2)
    got = flatness_sigma_mm(a * np.sin(2 * np.pi * x / wavelength_m + 0.3), dx)
    assert got == pytest.approx(expected, rel=0.01)


def test_flatness_sigma_needs_readings():
    with pytest.raises(ConfigError, match="fewer than 2"):
        flatness_sigma_mm(np.zeros(350), 0.01)
