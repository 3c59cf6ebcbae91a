"""What the map reads from a run folder, on small hand-written files: the section's
profile and each pass's, the lane's longitudinal profiles thinned to a number of points."""

import numpy as np
import pytest

from roadmetry.serve import runs


def _write(path, header, rows):
    path.write_text(",".join(header) + "\n" + "".join(",".join(map(str, r)) + "\n"
                                                         for r in rows), encoding="utf-8")


def test_transverse_gives_the_sections_profile_and_each_pass(tmp_path):
    head = ["section_m", "lane", "s_start_m", "s_end_m", "t_m", "height_mm"]
    _write(tmp_path / "section_profiles.csv", head,
           [(10, 1, 0.0, 10.0, -1.0, 0.5), (10, 1, 0.0, 10.0, -0.5, -3.0),
            (10, 1, 10.0, 20.0, -1.0, 9.9), (10, 2, 0.0, 10.0, 1.0, 7.7),
            (100, 1, 0.0, 100.0, -1.0, 8.8)])
    _write(tmp_path / "section_profiles_passes.csv",
           ["section_m", "lane", "s_start_m", "s_end_m", "pass", "t_m", "height_mm"],
           [(10, 1, 0.0, 10.0, 1, -1.0, 0.4), (10, 1, 0.0, 10.0, 1, -0.5, -3.2),
            (10, 1, 0.0, 10.0, 2, -1.0, 0.6), (10, 1, 10.0, 20.0, 2, -1.0, 1.0)])
    got = runs.transverse(tmp_path, lane=1, section_m=10.0, s_start_m=0.0)
    assert got["available"]
    assert got["t_m"] == [-1.0, -0.5] and got["height_mm"] == [0.5, -3.0]
    assert got["passes"] == {"1": {"t_m": [-1.0, -0.5], "height_mm": [0.4, -3.2]},
                             "2": {"t_m": [-1.0], "height_mm": [0.6]}}
    none = runs.transverse(tmp_path, lane=3, section_m=10.0, s_start_m=0.0)
    assert not none["available"] and none["passes"] == {}
    assert runs.transverse(None, lane=1, section_m=10.0, s_start_m=0.0)["t_m"] == []


def test_longitudinal_is_thinned_and_about_its_mean(tmp_path):
    s = np.arange(0, 1000, 0.125)
    right = 2.0 + 0.001 * np.sin(s)
    left = 3.0 + 0.002 * np.cos(s)
    rows = [(f"{a:.3f}", 1, -2.6, f"{r:.6f}", -0.9, f"{q:.6f}") for a, r, q in
            zip(s, right, left)] + [(f"{a:.3f}", 2, 1.0, 9.0, 2.6, 9.0) for a in s[:5]]
    _write(tmp_path / "longitudinal_profiles.csv",
           ["s_m", "lane", "right_t_m", "right_z_m", "left_t_m", "left_z_m"], rows)
    got = runs.longitudinal(tmp_path, lane=1, max_points=1000)
    assert got["step"] == 8 and len(got["s_m"]) == 1000
    assert got["s_m"][1] == pytest.approx(1.0)
    z = right[::8]
    assert np.allclose(got["right_mm"], 1000 * (z - z.mean()), atol=0.006)
    assert np.allclose(got["left_mm"], 1000 * (left[::8] - left[::8].mean()), atol=0.006)
    assert runs.longitudinal(tmp_path, lane=3)["available"] is False


def test_only_the_named_rasters_are_listed(tmp_path):
    assert runs.rasters(tmp_path) == []
    (tmp_path / "deviation_map.tif").write_bytes(b"")
    (tmp_path / "deviation.tif").write_bytes(b"")  # the road frame's: not on the map
    assert runs.rasters(tmp_path) == ["deviation"]
