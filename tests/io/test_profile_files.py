"""Profile files: ERD (LTPP layout) and CSV read and written, IRI unchanged through them."""


import numpy as np
import pytest
from conftest import DATA

from roadmetry.errors import InputError
from roadmetry.io.profile import (
    Profile,
    read_erd,
    read_profile,
    wheel_paths,
    write_erd,
    write_profile_csv,
)
from roadmetry.measures.iri import iri

PROFILE_1 = DATA / "profiles" / "profile_1.txt"

LTPP_LAYOUT = """ERDFILEV2.00
      3,      6,     -1,      1,      5,       0.0250,     -1,
TITLE   LTPP SPS Section 06B410SF: Run 1
SHORTNAMLeft    Centre  Right
UNITSNAMmm      mm      in
XUNITS  m
DATE    11/Apr/1997

END
 0.0 1.0 0.0
 0.5 1.5 0.1
 1.0 2.0 0.2
 1.5 2.5 0.3
 2.0 3.0 0.4
 2.5 3.5 0.5
"""


def test_read_an_ltpp_layout_erd(tmp_path):
    path = tmp_path / "run1.erd"
    path.write_text(LTPP_LAYOUT)
    p = read_profile(path)  # found by its first line, whatever the suffix
    np.testing.assert_allclose(p.distance_m, [0.0, 0.025, 0.05, 0.075, 0.1, 0.125])
    assert p.names == ("Left", "Centre", "Right")
    np.testing.assert_allclose(p.tracks[0], [0, 0.0005, 0.001, 0.0015, 0.002, 0.0025])
    np.testing.assert_allclose(p.tracks[2], np.arange(6) * 0.1 * 0.0254)  # inches
    assert p.regular and p.dx_m == pytest.approx(0.025)


def test_erd_round_trip_keeps_the_real_profile_and_its_iri(tmp_path):
    d, h = np.loadtxt(PROFILE_1).T
    prof = Profile(d, (h, h[::-1].copy()), ("left", "right"))
    path = tmp_path / "profile_1.erd"
    write_erd(path, prof)
    lines = path.read_text().splitlines()
    assert lines[0] == "ERDFILEV2.00"
    assert [v.strip() for v in lines[1].split(",")][:2] == ["2", str(len(d))]
    back = read_erd(path)
    np.testing.assert_allclose(back.distance_m, d, atol=1e-9)
    for a, b in zip(back.tracks, prof.tracks):
        np.testing.assert_allclose(a, b, atol=5e-8)  # written to 0.0001 mm
    np.testing.assert_allclose(iri(back.tracks[0], back.dx_m, start_m=back.distance_m[0])
                               .iri_m_per_km,
                               iri(h, 0.25, start_m=d[0]).iri_m_per_km, rtol=1e-6)
    csv = tmp_path / "profile_1.csv"
    write_profile_csv(csv, back)
    again = read_profile(csv)
    assert again.names == ("left_m", "right_m")
    np.testing.assert_allclose(again.tracks[1], prof.tracks[1], atol=1e-6)


@pytest.mark.parametrize("names, left_first", [
    (("left", "right"), True), (("right", "left"), False), (("R", "L"), False),
    (("LElev", "RElev"), True), (("Right WP", "Left WP"), False), (("a", "b"), True)])
def test_wheel_paths_by_the_tracks_names_else_left_first(tmp_path, names, left_first):
    d = np.arange(40) * 0.25
    one, two = np.sin(d), np.cos(d)
    path = tmp_path / "two.erd"
    write_erd(path, Profile(d, (one, two), names))
    left, right = wheel_paths(read_profile(path))
    np.testing.assert_allclose(left, one if left_first else two, atol=1e-7)
    np.testing.assert_allclose(right, two if left_first else one, atol=1e-7)


def test_erd_gaps_are_written_as_nan(tmp_path):
    h = np.linspace(0, 0.01, 20)
    h[5:8] = np.nan
    path = tmp_path / "gap.erd"
    write_erd(path, Profile(np.arange(20) * 0.25 + 10.0, (h,), ("left",)))
    back = read_erd(path)
    assert np.isnan(back.tracks[0][5:8]).all() and back.distance_m[0] == 10.0


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace("\nEND\n", "\n"), "no END line"),
    (lambda s: s.split("END\n")[0] + "END\n", "binary ERD"),
    (lambda s: s.replace(" 2.5 3.5 0.5\n", ""), "promises 3 channels x 6 samples"),
    (lambda s: s.replace("XUNITS  m", "XUNITS  furlong"), "unknown ERD unit 'furlong'"),
    (lambda s: s.replace("       0.0250,     -1,", ""), "lacks the channel count"),
    (lambda s: s.replace("      3,      6,", "      3,"), "3 channels, -1 samples"),
])
def test_bad_erd_files(tmp_path, edit, message):
    path = tmp_path / "bad.erd"
    path.write_text(edit(LTPP_LAYOUT))
    with pytest.raises(InputError, match=message):
        read_profile(path)


def test_irregular_profiles_are_not_written_as_erd(tmp_path):
    with pytest.raises(InputError, match="regularly spaced"):
        write_erd(tmp_path / "x.erd", Profile(np.array([0.0, 0.2, 0.5]),
                                              (np.zeros(3),), ("left",)))
