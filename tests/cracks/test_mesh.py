"""The cracking ratio by the mesh rule and crack length, on masks drawn by hand."""

import numpy as np
import pytest

from roadmetry.cracks.mesh import mesh_ratio, skeleton

GSD = 0.002  # 2 mm pixels: a 0.5 m cell is 250 px


def test_one_crack_across_a_cell_counts_sixty_percent_of_it():
    m = np.zeros((250, 500), bool)
    m[100:104, :250] = True  # a 4 px (8 mm) wide crack across the first of two cells
    r = mesh_ratio(m, gsd_m=GSD)
    assert (r.one_crack_cells, r.more_crack_cells) == (1, 0)
    assert r.cracked_m2 == pytest.approx(0.6 * 0.25)
    assert r.ratio_pct == pytest.approx(30.0)  # 60 % of one of two cells
    assert r.length_m == pytest.approx(0.5, abs=0.01)  # the centre line, not the width


def test_two_cracks_or_a_branch_make_the_whole_cell():
    two = np.zeros((250, 250), bool)
    two[60, :] = True
    two[190, :] = True
    assert mesh_ratio(two, gsd_m=GSD).ratio_pct == pytest.approx(100.0)
    branch = np.zeros((250, 250), bool)
    branch[125, :] = True
    branch[:125, 125] = True  # a T: three branches at the junction
    r = mesh_ratio(branch, gsd_m=GSD)
    assert r.more_crack_cells == 1 and r.ratio_pct == pytest.approx(100.0)
    assert r.length_m == pytest.approx(0.75, abs=0.01)


def test_a_diagonal_crack_is_as_long_as_it_is():
    m = np.zeros((500, 500), bool)
    idx = np.arange(500)
    m[idx, idx] = True
    m[idx[1:], idx[:-1]] = True  # two pixels wide
    r = mesh_ratio(m, gsd_m=GSD)
    assert r.length_m == pytest.approx(np.sqrt(2) * 1.0, rel=0.02)
    # it crosses the two cells of the diagonal, one crack each (and touches no other)
    assert r.one_crack_cells == 2 and r.more_crack_cells == 0
    assert r.ratio_pct == pytest.approx(100 * 2 * 0.6 / 4)


def test_settings_and_the_area_counted():
    m = np.zeros((250, 250), bool)
    m[125, :] = True
    valid = np.zeros_like(m)
    valid[:, :125] = True  # half the cell is outside the lane
    r = mesh_ratio(m, gsd_m=GSD, valid=valid, one_share=0.5)
    assert r.area_m2 == pytest.approx(0.125)
    assert r.cracked_m2 == pytest.approx(0.5 * 0.125)
    assert r.ratio_pct == pytest.approx(50.0)
    assert mesh_ratio(np.zeros((10, 10), bool), gsd_m=GSD).ratio_pct == 0.0
    # a speck shorter than min_branch_m is no crack
    speck = np.zeros((250, 250), bool)
    speck[100, 100:110] = True
    assert mesh_ratio(speck, gsd_m=GSD).ratio_pct == 0.0


def test_skeleton_is_one_pixel_wide_along_a_thick_line():
    m = np.zeros((40, 200), bool)
    m[15:24, 10:190] = True
    sk = skeleton(m)
    cols = sk[:, 20:180].sum(axis=0)
    assert np.all(cols == 1)
