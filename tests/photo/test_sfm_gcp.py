# SPDX-License-Identifier: BSD-3-Clause
"""The bundle adjustment on ground control (roadmetry.photo.sfm.adjust_on_gcps) on a
model built from exact observations: placed in the world by a wrong similarity, the
fixed GCPs bring its cameras back to the true poses."""

import numpy as np
import pytest

from roadmetry.photo.camera import Camera, look_down
from roadmetry.photo.sfm import adjust_on_gcps, model_cameras

pycolmap = pytest.importorskip("pycolmap")


def _survey():
    """Two strips of 8 nadir cameras (1000 x 750 px, f 1000 px) 15 m over a rough plane,
    600 tie points, and four ground control points near the corners."""
    rng = np.random.default_rng(0)
    base = Camera(1000, 750, 1000.0, 1000.0, 500.0, 375.0)
    cams = [base.with_pose(look_down(0.0), [x, y, 15.0], name=f"IMG_{k:02d}.png")
            for k, (x, y) in enumerate((x, y) for y in (-2.0, 2.0)
                                       for x in np.arange(0.0, 16.0, 2.0))]
    xy = rng.uniform([-4.0, -6.0], [20.0, 6.0], (600, 2))
    tie = np.column_stack([xy, 0.05 * rng.standard_normal(600)])
    gcps = {"A": np.array([-2.0, -4.0, 0.01]), "B": np.array([18.0, -4.0, -0.02]),
            "C": np.array([18.0, 4.0, 0.0]), "D": np.array([-2.0, 4.0, 0.03])}
    return cams, tie, gcps


def _seen(cam, X):
    uv, depth = cam.project(X)
    return (depth > 0) & (uv[:, 0] > 0) & (uv[:, 0] < cam.width) & (uv[:, 1] > 0) & \
        (uv[:, 1] < cam.height), uv


def _model(cams, tie):
    rec = pycolmap.Reconstruction()
    c0 = cams[0]
    rec.add_camera_with_trivial_rig(pycolmap.Camera(
        model="PINHOLE", width=c0.width, height=c0.height,
        params=[c0.fx, c0.fy, c0.cx, c0.cy], camera_id=1))
    tracks = [pycolmap.Track() for _ in tie]
    for k, c in enumerate(cams):
        ok, uv = _seen(c, tie)
        idx = np.flatnonzero(ok)
        image = pycolmap.Image(c.name, keypoints=uv[idx], camera_id=1, image_id=k + 1)
        rec.add_image_with_trivial_frame(image, pycolmap.Rigid3d(
            pycolmap.Rotation3d(c.R), c.t))
        for p2, j in enumerate(idx):
            tracks[j].add_element(k + 1, p2)
    for X, tr in zip(tie, tracks):
        if tr.length() >= 2:
            rec.add_point3D(X, tr)
    return rec


def test_fixed_ground_control_pulls_a_misplaced_model_onto_the_truth():
    cams, tie, gcps = _survey()
    rec = _model(cams, tie)
    obs = []
    for c in cams:
        for name, X in gcps.items():
            ok, uv = _seen(c, X[None])
            if ok[0]:
                obs.append((c.name, name, float(uv[0, 0]), float(uv[0, 1])))
    assert {n for _, n, _, _ in obs} == set(gcps)
    # the model as it came out of the mapping, in the world already: placed by a wrong
    # similarity (0.2 % scale, 2 mrad about z and x, 5 cm off), as a bent model's best
    # similarity would be
    a = 2e-3
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]) @ \
        np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    t = np.array([0.05, -0.03, 0.02])
    placed = np.array([1.002 * R @ c.C + t - c.C for c in cams])
    assert np.abs(placed).max() > 0.05  # where the similarity alone leaves the cameras
    ties = rec.num_points3D()
    info = {}
    world = adjust_on_gcps(pycolmap, rec, obs, gcps, (1.002, R, t), refine=False,
                            info=info)
    err = np.array([world[c.name].C - c.C for c in cams])
    assert np.abs(err).max() < 1e-4  # m: from 5-10 cm off to the true centres
    assert max(np.abs(world[c.name].R - c.R).max() for c in cams) < 1e-5
    assert info["gcp_bundle"]["points"] == 4
    assert info["gcp_bundle"]["gcp_rmse_m"] < 1e-4
    assert rec.num_points3D() == ties  # the GCP points are out of the model again
    # the cameras read back from the model (about the GCPs' mean) are the same ones
    back = model_cameras(rec, np.mean(list(gcps.values()), axis=0))
    assert np.allclose(back[cams[3].name].C, world[cams[3].name].C)
