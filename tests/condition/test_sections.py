"""Section measures: the SfM study's Table 5, dH, ranks, MCI per section."""

import numpy as np
import pytest

from roadmetry.condition.sections import dh_m, distress_level_pct, gap_share, rank

# SfM study, Table 5: sections of 1000, 200, 250 and 300 m; the volumes dv (m3) and the
# levels of distress (%) as published; the surface areas follow from the road widths
# (7.9, 8, 8 and 6.67 m)
TABLE_5 = [(1000 * 7.9, 160.80, 0.020, 20.35), (200 * 8.0, 69.02, 0.043, 43.14),
           (250 * 8.0, 64.50, 0.032, 32.25), (300 * 20 / 3, 50.20, 0.025, 25.10)]


@pytest.mark.parametrize("area, dv, dh, level", TABLE_5)
def test_level_of_distress_reproduces_table_5(area, dv, dh, level):
    assert distress_level_pct(dv, area) == pytest.approx(level, abs=0.005)
    assert dv / area == pytest.approx(dh, abs=0.0005)  # dv = dH x area (eq. 4)


def test_dh_sums_deformations_over_all_cells():
    dev = np.array([0.0, -0.002, -0.015, -0.030, 0.012, np.nan])
    # cells beyond 10 mm: 15, 30, 12 mm; over the 5 valid cells
    assert dh_m(dev, 0.010) == pytest.approx((0.015 + 0.030 + 0.012) / 5)
    assert np.isnan(dh_m(np.array([np.nan]), 0.01))
    # the deformed cells given (those in a deformation region: the 12 mm cell was noise)
    region = np.array([False, False, True, True, False, False])
    assert dh_m(dev, 0.010, region) == pytest.approx((0.015 + 0.030) / 5)


def test_gap_share_counts_empty_rows_inside_the_covered_span():
    d = np.full((10, 4), 0.001)
    d[:2] = np.nan  # before the cloud begins: not a gap
    d[4, :] = np.nan  # a row empty across the lane
    d[6, 1:] = np.nan  # a row with one height: not empty
    assert gap_share(d) == pytest.approx(1 / 8)
    assert gap_share(np.full((3, 2), np.nan)) == 0.0


def test_rank_worst_first_nan_last():
    assert rank([3.0, np.nan, 9.0, 1.0]).tolist() == [2, 4, 1, 3]
    assert rank([6.0, 2.5, np.nan, 4.0], worst="min").tolist() == [3, 1, 4, 2]


def _rutted_cells(t, depth_mm, heave_mm, centre=-2.625, width=0.9):
    """A cosine-bell rut with a heave beside it (the simulator's shapes), each 5 cm cell
    the mean of the surface across it (21 samples)."""
    def z(u):
        half = width / 2
        r = np.abs(u - centre) / half
        h = -np.where(r < 1, depth_mm * 0.5 * (1 + np.cos(np.pi * r)), 0.0)
        v = (np.abs(u - centre) - 1.25 * half) / (0.25 * half)
        return (h + np.where(np.abs(v) < 1, heave_mm * 0.5 * (1 + np.cos(np.pi * v)), 0.0)) / 1e3
    return np.mean([z(t + d) for d in np.linspace(-0.025, 0.025, 21)], axis=0), z


def test_rut_profile_keeps_a_heave_where_the_profile_is_quiet():
    from roadmetry.condition.sections import rut_profile
    from roadmetry.config import ProfilesConfig
    from roadmetry.measures.rutting import wire_rut

    t = np.round(np.arange(-3.5, 1e-9, 0.05), 6)
    cells, z = _rutted_cells(t, 40.0, 6.0)
    fine = np.linspace(-3.5, 0.0, 3501)
    truth = wire_rut(fine, z(fine), (-3.5, 0.0)).low.depth_mm  # 46 mm: rut + heave
    assert truth == pytest.approx(46.0, abs=0.01)
    rng = np.random.default_rng(7)
    pc = ProfilesConfig()
    quiet_err, old_err, noisy, raw = [], [], [], []
    for _ in range(20):
        zq = cells + rng.normal(0, 0.1e-3, t.size)   # a 4-pass car-roof profile's noise
        tt, zz, _ = rut_profile(t, zq, -3.5, 0.0, pc)
        quiet_err.append(wire_rut(tt, zz, (-3.5, 0.0)).low.depth_mm - truth)
        tt, zz, _ = rut_profile(t, zq, -3.5, 0.0, pc.model_copy(update={"smooth_noise_mm": 0}))
        old_err.append(wire_rut(tt, zz, (-3.5, 0.0)).low.depth_mm - truth)
        zn = cells + rng.normal(0, 1.5e-3, t.size)   # a drone station's
        tt, zz, _ = rut_profile(t, zn, -3.5, 0.0, pc)
        noisy.append(wire_rut(tt, zz, (-3.5, 0.0)).low.depth_mm - truth)
        raw.append(wire_rut(t, zn, (-3.5, 0.0)).low.depth_mm - truth)
    # quiet: unsmoothed, within the 5 cm cells' own rounding of the 22 cm heave (-0.8 mm);
    # smoothed regardless, the robust quadratic took the heave for an outlier (-2 mm)
    assert -1.0 < np.mean(quiet_err) < -0.5
    assert np.mean(old_err) < -1.5
    # noisy: smoothed, so the noise lifts the wire less than on the raw cells
    assert np.mean(noisy) < np.mean(raw) - 1.0
