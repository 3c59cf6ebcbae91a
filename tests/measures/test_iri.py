"""IRI against the published Golden Car tables, the quarter car's analytic response, and a
real profile (ASTM E1926 / World Bank Technical Paper 46)."""

import re

import numpy as np
import pytest
from conftest import DATA

from roadmetry.errors import InputError
from roadmetry.measures.iri import (
    IN_PER_MI_PER_M_PER_KM,
    IriMeter,
    base_samples,
    continuous_iri,
    iri,
    quarter_car_matrices,
    resample_profile,
    track_iri,
)
from roadmetry.testing import quarter_car_sinusoid_iri

TABLES = DATA / "reference" / "golden_car_tables.txt"
PROFILE_1 = DATA / "profiles" / "profile_1.txt"
PROFILE_2 = DATA / "profiles" / "profile_2.txt"


def _published(dx):
    """ST and PR as printed in the reference file for sample interval dx."""
    text = TABLES.read_text()
    block = text.split(f"dx = {dx} m")[1]
    st_text = block.split("ST = [")[1].split("]")[0]
    pr_text = block.split("PR = [")[1].split("]")[0]
    num = r"[-+]?\.?\d[\d.]*(?:E[-+]?\d+)?"
    st = np.array([float(v) for v in re.findall(num, st_text)]).reshape(4, 4)
    pr = np.array([float(v) for v in re.findall(num, pr_text)])
    return st, pr


def _sig(a, b, digits):
    """True where a and b agree to ``digits`` significant digits (relative 0.5e-(d-1))."""
    return np.abs(a - b) <= 0.5 * 10.0 ** (1 - digits) * np.abs(b) + 1e-300


@pytest.mark.parametrize("dx", [0.25, 0.1])
def test_matrices_reproduce_the_published_tables(dx):
    st_pub, pr_pub = _published(dx)
    st, pr = quarter_car_matrices(dx)
    # The tables print 7 digits (6 after a leading zero); compare to 6 significant digits.
    assert _sig(st, st_pub, 6).all(), np.abs(st - st_pub) / np.abs(st_pub)
    assert _sig(pr[1:], pr_pub[1:], 6).all()
    # PR[0] is misprinted in the tables (4th-5th digit); the reference file gives the
    # recomputed values.
    recomputed = {0.25: 5.4762056e-03, 0.1: 3.7967684e-04}[dx]
    assert pr[0] == pytest.approx(recomputed, rel=1e-7)
    assert not _sig(pr[0], pr_pub[0], 6)  # the printed PR[0] is off in its 5th-6th digit


@pytest.mark.parametrize("wavelength", [1.0, 1.7, 2.5, 4.0, 7.0, 12.0, 20.0, 30.0])
def test_sinusoid_matches_the_analytic_quarter_car(wavelength):
    dx = 0.01
    amplitude = 0.002 * wavelength / 5  # a few mm: the response is linear anyway
    x = np.arange(0, 400 + 40 * wavelength, dx)
    h = amplitude * np.sin(2 * np.pi * x / wavelength)
    # segments of whole wavelengths, so that each holds whole periods of the rectified slope
    length = wavelength * np.ceil(100 / wavelength)
    seg = iri(h, dx, segment_m=length)
    # skip the first 200 m (the start-up transient of the lightly damped car)
    steady = seg.iri_m_per_km[(seg.start_m >= 200) & (seg.valid_m >= length - 0.5)]
    expected = quarter_car_sinusoid_iri(wavelength, amplitude)
    assert steady.size >= 1
    np.testing.assert_allclose(steady, expected, rtol=0.005)


def test_real_profile_per_20_and_100_m():
    d, h = np.loadtxt(PROFILE_1).T
    assert np.allclose(np.diff(d), 0.25)
    seg100 = iri(h, 0.25, segment_m=100.0, start_m=d[0])
    seg20 = iri(h, 0.25, segment_m=20.0, start_m=d[0])
    assert seg100.start_m[0] == 478.0 and seg100.end_m[-1] == pytest.approx(1022.0)
    assert seg100.valid_m.tolist() == [100.0] * 5 + [44.0]
    # 100 m IRI of the length-weighted 20 m ones: the same rectified slopes, regrouped
    w = seg20.valid_m
    regrouped = [np.sum((seg20.iri_m_per_km * w)[k * 5:(k + 1) * 5]) / np.sum(w[k * 5:(k + 1) * 5])
                 for k in range(5)]
    np.testing.assert_allclose(seg100.iri_m_per_km[:5], regrouped, rtol=1e-12)
    # a fair asphalt road: 2-5 m/km
    assert np.all((seg100.iri_m_per_km > 2) & (seg100.iri_m_per_km < 5))
    whole = iri(h, 0.25, segment_m=1000.0, start_m=d[0])
    assert whole.iri_m_per_km[0] == pytest.approx(
        np.sum(seg100.iri_m_per_km * seg100.valid_m) / seg100.valid_m.sum(), rel=1e-12)


def test_real_profile_resampled_to_5_cm():
    d, h = np.loadtxt(PROFILE_1).T
    ref = iri(h, 0.25, start_m=d[0]).iri_m_per_km
    start, fine = resample_profile(d, h, dx_m=0.05)
    assert base_samples(0.05) == 5
    got = iri(fine, 0.05, start_m=start).iri_m_per_km
    # Interpolated linearly and smoothed by the standard's 250 mm moving average, the slopes
    # are averaged twice (a triangle 0.5 m wide), which removes some short-wave roughness:
    # 0.7-2.1 % lower per 100 m, 1.2 % over the whole profile.
    rel = got / ref - 1
    assert np.all((rel < 0) & (rel > -0.025)), rel
    whole = [iri(v, dd, segment_m=1e6).iri_m_per_km[0] for v, dd in ((h, 0.25), (fine, 0.05))]
    assert whole[1] / whole[0] - 1 == pytest.approx(-0.012, abs=0.005)


def test_irregular_copy_of_the_real_profile():
    d1, h1 = np.loadtxt(PROFILE_1).T
    d2, h2 = np.loadtxt(PROFILE_2).T
    assert np.diff(d2).max() == pytest.approx(0.4938, abs=1e-3)
    start, grid = resample_profile(d2, h2, dx_m=0.25)
    assert start == 478.0 and np.isfinite(grid).all()
    a = iri(h1, 0.25, start_m=d1[0]).iri_m_per_km
    b = iri(grid, 0.25, start_m=start).iri_m_per_km
    # The irregular copy lost the short wavelengths its up to 0.49 m spacing cannot hold:
    # 4-8 % lower per 100 m.
    rel = b / a - 1
    assert np.all((rel < -0.03) & (rel > -0.09)), rel


def test_chunked_equals_one_pass():
    d, h = np.loadtxt(PROFILE_1).T
    h = h.copy()
    h[600:640] = np.nan  # a 10 m gap
    h[1500] = np.nan
    one = iri(h, 0.25, segment_m=20.0, start_m=d[0])
    rng = np.random.default_rng(3)
    for _ in range(5):
        meter = IriMeter(0.25, segment_m=20.0, start_m=d[0])
        i = 0
        while i < len(h):
            k = int(rng.integers(1, 120))
            meter.feed(h[i:i + k])
            i += k
        got = meter.finish()
        np.testing.assert_allclose(got.iri_m_per_km, one.iri_m_per_km, rtol=1e-12,
                                   equal_nan=True)
        np.testing.assert_array_equal(got.valid_m, one.valid_m)


def test_gaps_restart_the_filter_and_reduce_the_valid_length():
    d, h = np.loadtxt(PROFILE_1).T
    gap = h.copy()
    gap[100:140] = np.nan  # 478 + 25 m .. 478 + 35 m
    seg = iri(gap, 0.25, segment_m=100.0, start_m=d[0])
    # 40 samples are missing and the one slope before the gap has no partner
    assert seg.valid_m[0] == pytest.approx(100.0 - 40 * 0.25 - 0.25)
    assert seg.valid_m[1] == 100.0
    # After the gap the car starts afresh: equal to the IRI of the profile cut there.
    after = iri(h[140:], 0.25, segment_m=1e6, start_m=d[140])
    meter = IriMeter(0.25, segment_m=1e6, start_m=d[0], keep_rs=True)
    meter.feed(gap)
    meter.finish()
    rs = meter.rectified_slope
    assert np.isnan(rs[99:140]).all()
    assert np.nanmean(rs[140:]) * 1000 == pytest.approx(after.iri_m_per_km[0], rel=1e-12)


def test_units_mri_hri_and_continuous_report():
    d, h = np.loadtxt(PROFILE_1).T
    rng = np.random.default_rng(5)
    right = h + np.cumsum(rng.normal(0, 2e-4, len(h)))
    both = track_iri(h, right, 0.25, start_m=d[0])
    np.testing.assert_allclose(both.mri_m_per_km,
                               0.5 * (both.left.iri_m_per_km + both.right.iri_m_per_km))
    hri = iri(0.5 * (h + right), 0.25, start_m=d[0]).iri_m_per_km
    np.testing.assert_allclose(both.hri_m_per_km, hri)
    assert np.all(both.hri_m_per_km <= both.mri_m_per_km + 1e-9)  # averaging cancels roll
    seg = iri(h, 0.25, start_m=d[0])
    np.testing.assert_allclose(seg.iri_in_per_mi, seg.iri_m_per_km * 63.36)
    assert IN_PER_MI_PER_M_PER_KM == pytest.approx(63360 / 1000)
    cont = continuous_iri(h, 0.25, window_m=7.62)
    assert cont.shape == h.shape and np.isfinite(cont[:-1]).all()
    # its mean over the profile is close to the profile's IRI
    assert np.mean(cont[:-1]) == pytest.approx(iri(h, 0.25, segment_m=1e6).iri_m_per_km[0],
                                               rel=0.02)
    assert cont.max() > 2 * np.median(cont)  # localized roughness stands out


def test_bad_profiles():
    with pytest.raises(InputError, match="increase strictly"):
        resample_profile([0.0, 1.0, 1.0], [0.0, 0.0, 0.0])
    with pytest.raises(InputError, match="no samples"):
        IriMeter(0.25).finish()
    # a gap wider than max_gap_m is not bridged
    start, grid = resample_profile([0.0, 0.25, 3.0, 3.25], [0.0, 0.0, 0.0, 0.0], dx_m=0.25)
    assert np.isnan(grid[2:12]).all() and np.isfinite(grid[[0, 1, 12, 13]]).all()
