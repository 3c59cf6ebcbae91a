"""Markings, curbs and lanes found in synthetic grids with known answers."""

import numpy as np
import pytest

from roadmetry.surface.lanes import (
    contrast,
    curbs,
    find_lanes,
    fit_offset,
    lanes_from_markings,
    observations,
)

S = np.arange(0.5, 300.0, 1.0)  # 1 m stations
T = np.round(np.arange(-7.975, 8.0, 0.05), 3)  # 5 cm across


def paint(bright, centre_of_s, *, dashed=False, value=6.0, width=0.15):
    for i, s in enumerate(S):
        if dashed and np.mod(s, 9.0) >= 3.0:
            continue
        bright[i, np.abs(T - centre_of_s(s)) <= width / 2 + 1e-9] = value


def test_markings_that_follow_a_lane_change_and_a_solid_dashed_split():
    rng = np.random.default_rng(0)
    # asphalt brightness drifting across the road (a range effect): no global threshold
    bright = 1.0 + 0.08 * (T[None, :] + 8) + rng.normal(0, 0.05, (len(S), len(T)))
    shift = lambda s: 0.6 * np.clip((s - 100) / 80, 0, 1)  # noqa: E731  a lane change
    paint(bright, lambda s: -3.5 + shift(s), value=4.0)
    paint(bright, lambda s: 0.0 + shift(s), dashed=True, value=4.5)
    paint(bright, lambda s: 3.5 + shift(s), value=5.0)
    z = np.zeros_like(bright)
    lay = find_lanes({"intensity_mean": bright, "z_median_m": z}, S, T)
    assert [m.kind for m in lay.markings] == ["solid", "dashed", "solid"]
    truth = np.array([[-3.5, 0.0, 3.5]]) + shift(S)[:, None]
    np.testing.assert_allclose(lay.edges_m, truth, atol=0.03)  # follows the 0.6 m shift
    assert lay.n_lanes == 2 and lay.source == "markings"
    wp = lay.wheel_paths()
    np.testing.assert_allclose(wp[0, 0], [-3.5 + 0.875, -3.5 + 2.625], atol=0.03)


def test_a_bright_curb_is_not_a_marking():
    bright = np.ones((len(S), len(T)))
    paint(bright, lambda s: -3.5, value=5.0)
    paint(bright, lambda s: 3.5, value=5.0)
    z = np.where(T[None, :] > 3.8, 0.15, 0.0) * np.ones((len(S), 1))  # a curb at 3.8 m
    bright[:, (T > 3.8) & (T < 4.0)] = 5.0  # its stone as bright as paint
    lay = find_lanes({"intensity_mean": bright, "z_median_m": z}, S, T)
    assert [round(m.mean_t_m, 2) for m in lay.markings] == [-3.5, 3.5]
    assert lay.curbs_m[10].tolist() == pytest.approx([3.8], abs=0.05)
    steps = curbs(z[:2], T)
    assert steps[0][0][1] == 1.0  # the high side is to the left


def test_bright_things_off_the_pavement_are_not_markings():
    bright = np.ones((len(S), len(T)))
    paint(bright, lambda s: -3.5, value=5.0)
    paint(bright, lambda s: 0.0, value=5.0)
    paint(bright, lambda s: 3.5, value=5.0)
    z = np.zeros_like(bright)
    face = np.abs(T - 7.4) <= 0.1  # a bright wall face 3.9 m beyond the edge line
    bright[:, face] = 6.0
    z[:, face] = 1.5  # the median height of a cell on a vertical face
    lay = find_lanes({"intensity_mean": bright, "z_median_m": z}, S, T)
    assert [round(m.mean_t_m, 2) for m in lay.markings] == [-3.5, 0.0, 3.5]
    assert lay.n_lanes == 2


def test_contrast_is_relative_to_the_local_pavement():
    bright = np.tile(np.linspace(1.0, 10.0, len(T)), (3, 1))
    bright[:, 100] *= 3
    c = contrast(bright, 0.05)
    assert np.nanmax(np.abs(np.delete(c, 100, axis=1))) < 0.1
    assert c[0, 100] == pytest.approx(2.0, rel=0.05)


def test_observations_skip_wide_bright_areas_and_fit_is_robust():
    cand = np.zeros((2, len(T)), dtype=bool)
    cand[0, 10:13] = True  # 15 cm: a marking
    cand[1, 50:70] = True  # 1 m: a bright patch, not a marking
    rows, ts = observations(cand, np.ones(cand.shape), T)
    assert rows.tolist() == [0] and ts[0] == pytest.approx(T[11])
    rng = np.random.default_rng(1)
    s_obs = np.sort(rng.uniform(0, 100, 300))
    t_obs = 1.0 + 0.002 * s_obs + rng.normal(0, 0.01, 300)
    t_obs[::25] += 0.5  # stray observations
    fitted = fit_offset(s_obs, t_obs, np.array([10.0, 50.0, 90.0, 150.0]))
    np.testing.assert_allclose(fitted[:3], 1.0 + 0.002 * np.array([10, 50, 90]), atol=0.01)
    assert np.isnan(fitted[3])  # beyond the observations


def test_lanes_between_markings_a_lane_apart_and_fixed_lanes():
    class M:
        def __init__(self, t):
            self.t_m = np.full(len(S), t)

    # a double centre line (0.0 and 0.2) and an edge line 0.4 m from the outer one
    marks = [M(-3.5), M(0.0), M(0.2), M(3.7), M(4.1)]
    edges = lanes_from_markings(marks, S)
    np.testing.assert_allclose(edges[0], [-3.5, 0.0, 3.7])
    lay = find_lanes({"z_median_m": np.zeros((len(S), len(T)))}, S, T,
                     fixed_edges=[-3.0, 0.5, 4.0])
    assert lay.source == "fixed" and lay.n_lanes == 2


def test_lanes_assumed_over_the_paved_extent_between_curbs():
    from roadmetry.surface.lanes import paved_lanes

    count = np.zeros((len(S), len(T)), dtype=int)
    count[:, (T > -3.6) & (T < 4.2)] = 5  # pavement with data from -3.6 to 4.2 m
    count[::2, (T > -5.0) & (T < -3.6)] = 5  # a sidewalk behind a curb, half covered
    curbs_at = [[-3.62] for _ in S]  # a curb step found at -3.62 m on every station
    edges = paved_lanes(count, None, S, T, curbs_at)
    # the run from the curb to the last covered offset, 7.8 m: two lanes of 3.9 m
    np.testing.assert_allclose(edges[0], [-3.5, 0.4, 4.2], atol=0.06)
    z = np.where(T[None, :] < -3.62, 0.15, 0.0) * np.ones((len(S), 1))  # the curb itself
    lay = find_lanes({"count": count, "z_median_m": z}, S, T)
    assert lay.source == "assumed" and lay.n_lanes == 2
    np.testing.assert_allclose(lay.edges_m[0], [-3.5, 0.4, 4.2], atol=0.11)


def test_unmarked_street_lanes_between_kerbs_and_parking_strips():
    # a 6 m carriageway, 2.2 m parking strips either side up to 12 cm kerbs at +-5.2 m,
    # sidewalks beyond; cars parked on the left strip over a third of the street, on the
    # right over 6 % of it (two cars in 150 m): the carriageway is the object-free run that
    # holds the path (t = 0), split into round(6 / 3.5) = 2 lanes, none across a kerb
    from roadmetry.surface.lanes import paved_lanes

    s = S[:150]
    count = np.full((len(s), len(T)), 5)
    z = np.where(np.abs(T) > 5.2, 0.12, -0.025 * np.abs(T))[None, :] * np.ones((len(s), 1))
    cars = np.zeros(z.shape, dtype=bool)
    for s0 in range(0, 150, 15):  # left strip: a 4.5 m car every 15 m
        cars[(s >= s0) & (s < s0 + 4.5)] |= \
            (T > 3.1) & (T < 4.9)
    cars[(s >= 40) & (s < 45)] |= (T < -3.1) & (T > -4.9)  # right strip: two cars
    cars[(s >= 100) & (s < 104.5)] |= (T < -3.1) & (T > -4.9)
    z = np.where(cars, z + 1.5, z)
    lay = find_lanes({"count": count, "z_median_m": z}, s, T)
    assert lay.source == "assumed" and lay.n_lanes == 2
    np.testing.assert_allclose(lay.edges_m[0], [-3.1, 0.0, 3.1], atol=0.11)
    # without the cars the strips are carriageway too: 10.4 m between the kerbs, 3 lanes
    plain = np.where(np.abs(T) > 5.2, 0.12, -0.025 * np.abs(T))[None, :] * np.ones((len(s), 1))
    lay = find_lanes({"count": count, "z_median_m": plain}, s, T)
    assert lay.n_lanes == 3
    assert lay.edges_m[0, 0] >= -5.25 and lay.edges_m[0, -1] <= 5.25  # not across a kerb
    # the path beside the widest run: the run that holds it is taken
    edges = paved_lanes(count, None, s, T, [[] for _ in s], path_t_m=-6.0,
                        objects=np.broadcast_to((np.abs(T) > 3.0) & (np.abs(T) < 3.2), z.shape))
    assert edges[0, 0] == pytest.approx(-7.975 - 0.025) and edges[0, -1] == pytest.approx(-3.2)


def test_assumed_lanes_follow_kerbs_the_path_is_not_parallel_to():
    # a 6.5 m street whose kerbs drift 1.5 m across the path over 150 m (the vehicle
    # changed its place in the street): the carriageway's edges follow the kerbs at every
    # station, within 20 cm inside them (a running median over 20 m), two lanes between
    # them; one pair of edges for
    # the whole street would take in a sidewalk at one end
    s = S[:150]
    shift = 0.01 * s[:, None]
    right, left = -3.5 + shift, 3.0 + shift
    z = np.where((T[None, :] < right) | (T[None, :] > left), 0.12, 0.0)
    count = np.full(z.shape, 5)
    lay = find_lanes({"count": count, "z_median_m": z}, s, T)
    assert lay.source == "assumed" and lay.n_lanes == 2
    inner = slice(10, -10)  # the running median's ends hold their last values
    np.testing.assert_allclose(lay.edges_m[inner, 0], right[inner, 0] + 0.1, atol=0.1)
    np.testing.assert_allclose(lay.edges_m[inner, 2], left[inner, 0] - 0.1, atol=0.1)
    np.testing.assert_allclose(lay.edges_m[:, 1], (right + left)[:, 0] / 2, atol=0.12)
