"""The simulator's scoring of deformation regions against its truth."""
import json

import numpy as np
import pytest
import shapely

from roadmetry.simulate.presets import preset
from roadmetry.simulate.score import _deformation, true_deformations


def test_a_settlement_in_a_rut_scored_by_its_own_region(tmp_path):
    # a settlement in a wheel path lies inside the rut's region as well (the along-road
    # deformation, tens of m2): the region standing for it is its own, not the rut's
    sc = preset("demo", 0)
    al, surf = sc.alignment, sc.surface
    truth = [(d, p) for d, p, counts in true_deformations(surf, 0.010, to_world=al.to_world)
             if counts]
    assert len(truth) == 1  # the demo's settlement (the pothole is under 1 m2)
    dep, outline = truth[0]
    # a strip 1 m wide and 40 m long along the road through the settlement's middle
    s = np.linspace(dep.station_m - 20, dep.station_m + 20, 81)
    x0, y0 = al.to_world(s, np.full_like(s, dep.offset_m - 0.5))
    x1, y1 = al.to_world(s[::-1], np.full_like(s, dep.offset_m + 0.5))
    rut = shapely.Polygon(np.column_stack([np.r_[x0, x1], np.r_[y0, y1]]))
    features = [{"type": "Feature", "geometry": shapely.geometry.mapping(g),
                 "properties": {"kind": kind, "max_depth_mm": depth}}
                for g, kind, depth in ((rut, "rut", dep.depth_mm + 9.0),
                                       (outline, "depression", dep.depth_mm + 1.0))]
    (tmp_path / "deformation_regions.geojson").write_text(json.dumps(
        {"type": "FeatureCollection", "features": features}))
    out = _deformation(sc, tmp_path, 0.010)
    assert out["settlements"] == 1 and out["settlements_found_pct"] == 100.0
    assert out["settlement_iou50_pct"] == 100.0
    assert out["settlement_area_mae_pct"] == pytest.approx(0.0, abs=1e-6)
    assert out["settlement_depth_mae_mm"] == pytest.approx(1.0)
