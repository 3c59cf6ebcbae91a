# SPDX-License-Identifier: BSD-3-Clause
"""Quartered ground control targets found in images: drawn ones with exact sub-pixel
centres beside what is not a target (a marking's line, a dash's end, an edge)."""

import numpy as np
import pytest

from roadmetry.photo.targets import candidates


def _scene(centre, side_px, angle_rad, shape=(300, 400), k=8, seed=0):
    """Grey image: asphalt (60) with a quartered target (25 / 230) of ``side_px`` centred
    at ``centre`` (u, v; pixel centres at .5) turned by ``angle_rad``, a 14 px marking
    line across the image, a dash's end and a vignetting, each pixel the mean of k x k
    samples (the share of each paint it covers), 2 levels of noise."""
    h, w = shape
    rng = np.random.default_rng(seed)
    vv, uu = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    # stratified jittered samples: an edge's position is not snapped to the samples
    o = np.arange(k) / k
    su = uu[..., None, None] + o[None, None, None, :] + rng.uniform(0, 1 / k, (h, w, k, k))
    sv = vv[..., None, None] + o[None, None, :, None] + rng.uniform(0, 1 / k, (h, w, k, k))
    img = np.full(su.shape, 60.0)
    line = np.abs(su - 330) < 7
    img[line] = 230
    dash = (np.abs(sv - 60) < 7) & (su > 40) & (su < 140)
    img[dash] = 230
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    x = (su - centre[0]) * c + (sv - centre[1]) * s
    y = -(su - centre[0]) * s + (sv - centre[1]) * c
    inside = (np.abs(x) <= side_px / 2) & (np.abs(y) <= side_px / 2)
    img[inside] = np.where((x[inside] > 0) == (y[inside] > 0), 25.0, 230.0)
    img = img.mean(axis=(2, 3))
    img *= 1.0 - 0.25 * ((uu - w / 2) ** 2 + (vv - h / 2) ** 2) / (w * w / 4 + h * h / 4)
    return img + rng.normal(0, 2.0, img.shape)


@pytest.mark.parametrize("centre,angle", [((180.37, 170.81), 0.0), ((201.62, 149.29), 0.5),
                                          ((150.05, 190.5), 1.2)])
def test_target_centre_to_hundredths_of_a_pixel(centre, angle):
    img = _scene(centre, 80, angle)
    found = candidates(img, 80)
    assert len(found) == 1  # the marking, the dash's end, the edges are not targets
    u, v, strength = found[0]
    assert np.hypot(u - centre[0], v - centre[1]) < 0.02
    # the second harmonic of a square wave of +-102.5 levels: 4/pi x 102.5 = 130, less
    # the vignetting's dimming
    assert 90 < strength < 135


def test_no_target_no_candidate():
    img = _scene((1000.0, 1000.0), 80, 0.0)  # the target outside the image
    assert len(candidates(img, 80)) == 0


def test_an_observation_off_by_pixels_is_dropped_before_it_moves_the_point():
    # four nadir views 15 m up (f 3000 px: 5 mm a pixel, the drone-study-178 survey's
    # geometry) of one target, one of them found 4.7 px off (a target half hidden): the
    # point from all four moves by centimetres in height, yet reprojects within 3 px of
    # each; judged against the other three, the bad one is 4.7 px off and goes
    from roadmetry.photo.camera import Camera, look_down, triangulate
    from roadmetry.photo.targets import consistent_point

    base = Camera(1280, 860, 3000.0, 3000.0, 640.0, 430.0)
    cams = [base.with_pose(look_down(0.0), [x, y, 15.0]) for x, y in
            ((0.0, 0.0), (1.07, 0.0), (2.14, 0.0), (1.07, 1.6))]
    X = np.array([1.2, 0.5, 0.0])
    obs = [(k, "GCP03", *c.project(X[None])[0][0]) for k, c in enumerate(cams)]
    obs[3] = (3, "GCP03", obs[3][2] + 3.3, obs[3][3] - 3.35)  # 4.7 px off
    P = triangulate(cams, [(o[2], o[3]) for o in obs])
    assert abs(P[2] - X[2]) > 0.01  # m: what the bad observation does to the point
    assert max(np.hypot(*(cams[o[0]].project(P[None])[0][0] - (o[2], o[3]))) for o in obs) < 3
    got, kept = consistent_point(cams, obs)
    assert [o[0] for o in kept] == [0, 1, 2]
    np.testing.assert_allclose(got, X, atol=1e-6)
    # four good ones stay
    good = [(k, "GCP03", *c.project(X[None])[0][0]) for k, c in enumerate(cams)]
    assert len(consistent_point(cams, good)[1]) == 4
