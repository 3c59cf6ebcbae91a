"""The index library against the simulator's truth, which computes the same indices by
the brute force of their definitions (rut depths) and by the quarter car's equations
integrated as a linear system (IRI), sharing no code with roadmetry.measures."""

import numpy as np
import pytest

from roadmetry.measures.iri import iri
from roadmetry.measures.rutting import cross_slope_pct, five_point_rut, straightedge_rut, wire_rut
from roadmetry.simulate.surface import ISO8608_GD0, Depression, RoadSurface, Rut
from roadmetry.simulate.truth import quarter_car_iri, rut_truth, straightedge_gaps, wire_gaps

SURFACE = RoadSurface(
    lane_edges_m=(-3.5, 0.0, 3.5), length_m=40.0, seed=11, roughness_gd0=ISO8608_GD0["C"],
    ruts=(Rut(-2.6, (0.0, 40.0), (4.0, 14.0), 0.8, heave_mm=3.0),
          Rut(-0.9, (0.0, 40.0), (9.0, 2.0), 0.7), Rut(0.9, (0.0, 40.0), (1.0, 6.0), 0.9)),
    depressions=(Depression(20.0, 1.2, 0.8, 15.0),))


def test_rut_depths_and_cross_slope_match_their_brute_force():
    truth = rut_truth(SURFACE, length_m=40.0, ds_m=2.0)
    assert truth["wire_mm"].max() > 10.0  # deep ruts and a settlement among them
    for i, s in enumerate(truth["s_m"]):
        t0, t1 = SURFACE.lanes[int(truth["lane"][i])]
        t = np.linspace(t0, t1, int(round((t1 - t0) / 0.01)) + 1)
        z = SURFACE.height(np.full_like(t, s), t)
        wire = wire_rut(t, z, (t0, t1))
        assert wire.low.depth_mm == pytest.approx(truth["wire_low_mm"][i], abs=1e-6)
        assert wire.high.depth_mm == pytest.approx(truth["wire_high_mm"][i], abs=1e-6)
        assert straightedge_rut(t, z, (t0, t1)).depth_mm == pytest.approx(
            truth["straightedge_mm"][i], abs=1e-6)
        # the bar reads the profile at its sensors; the truth reads the surface there
        assert five_point_rut(t, z, (t0, t1)).depth_mm == pytest.approx(
            truth["r48_mm"][i], abs=0.02)
        assert cross_slope_pct(t, z, (t0, t1)) == pytest.approx(truth["cross_slope_pct"][i],
                                                                abs=1e-9)


def test_brute_force_rut_definitions_on_an_analytic_profile():
    # a 12 mm parabolic rut 0.8 m wide on a flat lane: 12 mm for the wire and a 1.8 m
    # straightedge
    t = np.linspace(0.0, 3.5, 351)
    z = np.where(np.abs(t - 0.9) < 0.4, -0.012 * (1 - ((t - 0.9) / 0.4) ** 2), 0.0)
    assert wire_gaps(t, z).max() == pytest.approx(0.012, abs=1e-12)
    np.testing.assert_allclose(straightedge_gaps(t, z, 1.8, 1.75), [0.012, 0.0], atol=1e-12)
    # with a 4 mm bump either side the wire rests on their crests, 16 mm above the bottom;
    # right of the second crest it runs down to the lane's edge, 3.5 mm above the lane's
    # middle
    for crest in (0.3, 1.5):
        z = z + np.where(np.abs(t - crest) < 0.1, 0.004 * (1 - ((t - crest) / 0.1) ** 2), 0.0)
    gap = wire_gaps(t, z)
    assert gap[t <= 1.75].max() == pytest.approx(0.016, abs=1e-12)
    assert gap[t >= 1.75].max() == pytest.approx(0.004 * 1.75 / 2.0, abs=1e-12)


@pytest.mark.parametrize("dx_m", [0.25, 0.1, 0.05])
def test_iri_matches_the_quarter_car_equations(dx_m):
    rough = RoadSurface(length_m=400.0, seed=5, roughness_gd0=ISO8608_GD0["B"])
    s = np.arange(0.0, 400.0 + 1e-9, dx_m)
    for t in (-2.6, 0.9):
        h = rough.height(s, np.full_like(s, t))
        ours = iri(h, dx_m, segment_m=100.0)
        ref = quarter_car_iri(h, dx_m, segment_m=100.0)
        assert np.all(ref.iri_m_per_km > 0.5)
        np.testing.assert_allclose(ours.iri_m_per_km, ref.iri_m_per_km, rtol=1e-9)
        np.testing.assert_allclose(ours.valid_m, ref.valid_m)
