"""Section measures: the SfM study's Table 5, dH, ranks, MCI per section."""

import numpy as np
import pytest

from roadmetry.condition.sections import dh_m, distress_level_pct, rank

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


def test_rank_worst_first_nan_last():
    assert rank([3.0, np.nan, 9.0, 1.0]).tolist() == [2, 4, 1, 3]
    assert rank([6.0, 2.5, np.nan, 4.0], worst="min").tolist() == [3, 1, 4, 2]
