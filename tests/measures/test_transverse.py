# SPDX-License-Identifier: BSD-3-Clause
"""Transverse profiles: heights relative to the lane edges, and a section's profile."""

import numpy as np

from roadmetry.measures.profiles import relative_rows, section_profile

T = np.round(np.arange(0.025, 3.5, 0.05), 3)  # one 3.5 m lane, 5 cm cells


def test_relative_rows_cancel_each_stations_grade_and_crossfall():
    u = np.clip((T - 0.875) / 0.4, -1, 1)
    rut = -0.005 * (1 + np.cos(np.pi * u))  # 10 mm deep, 0.8 m wide
    z = np.stack([5.0 + 0.1 * i + (0.02 + 0.005 * i) * T + rut for i in range(4)])
    lo, hi = np.zeros(4), np.full(4, 3.5)
    rel = relative_rows(z, T, lo, hi)
    # the edge line goes through the mean of the cells within 15 cm inside each edge,
    # where the rut is nil: what is left is the rut, at every station alike
    np.testing.assert_allclose(rel, np.tile(rut, (4, 1)), atol=1e-12)


def test_relative_rows_never_take_an_edge_from_outside_the_lane():
    # the lane from 0.5 to 3.0 m on a wider grid: a kerb 12 cm up beyond its left edge and
    # a car 1.4 m up beyond its right one, in the cells just outside (a band either
    # side of the edge would take them in): the line still goes through the lane's own edge heights
    z = np.stack([0.02 * T + 0.1 * i for i in range(3)])
    z[:, T > 3.0] += 0.12
    z[:, T < 0.5] += 1.4
    rel = relative_rows(z, T, np.full(3, 0.5), np.full(3, 3.0))
    inside = (T > 0.5) & (T < 3.0)
    np.testing.assert_allclose(rel[:, inside], 0.0, atol=1e-12)


def test_section_profile_median_and_offsets_too_few_stations_see():
    rows = np.tile(np.linspace(0.0, 0.007, len(T)), (10, 1))
    rows[3] += 0.02  # one station 20 mm off: the median ignores it
    rows[:6, 20:40] = np.nan  # a parked van hides these offsets from six of ten stations
    rows[9] = np.nan  # a station with no profile at all does not count
    prof, count = section_profile(rows)
    np.testing.assert_array_equal(count[:20], 9)
    np.testing.assert_array_equal(count[20:40], 3)
    # offsets seen by fewer than half of the nine stations with a profile: NaN
    assert np.isnan(prof[20:40]).all()
    np.testing.assert_allclose(prof[:20], np.linspace(0.0, 0.007, len(T))[:20], atol=1e-15)
    prof_all, _ = section_profile(rows, min_share=0.0)
    assert np.isfinite(prof_all).all()
