# SPDX-License-Identifier: BSD-3-Clause
"""Pinhole cameras and their poses, in COLMAP's convention.

A world point X (metres, the survey's CRS) is seen at camera coordinates
``x_c = R X + t`` with ``t = -R C`` (C the projection centre): the camera looks along its
+z axis, x points right in the image and y down. Pixel coordinates are
``u = fx * x / z + cx``, ``v = fy * y / z + cy`` after the radial distortion
``1 + k1 r^2 + k2 r^4`` of the normalised coordinates; the centre of the top-left
pixel is (0.5, 0.5), so the image spans [0, width] x [0, height].

``cameras.csv`` holds one row per image: ``image, width, height, fx, fy, cx, cy, k1, k2,
qw, qx, qy, qz, cx_m, cy_m, cz_m`` with the quaternion of R (world to camera) and the
centre C in the world.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from roadmetry.errors import InputError

COLUMNS = ("image", "width", "height", "fx", "fy", "cx", "cy", "k1", "k2", "qw", "qx", "qy",
           "qz", "cx_m", "cy_m", "cz_m")


@dataclass
class Camera:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    R: np.ndarray = field(default_factory=lambda: np.eye(3))  # world -> camera
    C: np.ndarray = field(default_factory=lambda: np.zeros(3))  # centre in the world
    k1: float = 0.0
    k2: float = 0.0
    name: str = ""

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @property
    def t(self) -> np.ndarray:
        return -self.R @ self.C

    def with_pose(self, R, C, name=None) -> Camera:
        return replace(self, R=np.asarray(R, float), C=np.asarray(C, float),
                       name=self.name if name is None else name)

    def project(self, X):
        """(uv (n, 2), depth along the optical axis (n,)) of world points (n, 3)."""
        xc = (np.asarray(X, float) - self.C) @ self.R.T
        z = xc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x, y = xc[:, 0] / z, xc[:, 1] / z
        if self.k1 or self.k2:
            r2 = x * x + y * y
            f = 1 + self.k1 * r2 + self.k2 * r2 * r2
            x, y = x * f, y * f
        return np.column_stack([self.fx * x + self.cx, self.fy * y + self.cy]), z

    def undistort_normalised(self, x, y, iterations: int = 8):
        """Normalised coordinates without the radial distortion (fixed point)."""
        if not (self.k1 or self.k2):
            return x, y
        xu, yu = x.copy(), y.copy()
        for _ in range(iterations):
            r2 = xu * xu + yu * yu
            f = 1 + self.k1 * r2 + self.k2 * r2 * r2
            xu, yu = x / f, y / f
        return xu, yu

    def rays(self, uv):
        """Unit directions in the world of the rays through pixel positions (n, 2)."""
        uv = np.asarray(uv, float)
        x = (uv[:, 0] - self.cx) / self.fx
        y = (uv[:, 1] - self.cy) / self.fy
        x, y = self.undistort_normalised(x, y)
        d = np.column_stack([x, y, np.ones_like(x)]) @ self.R  # R^T d_c
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def ground_points(self, uv, z_m: float):
        """Where the rays through ``uv`` meet the level plane z = ``z_m``."""
        d = self.rays(uv)
        lam = (z_m - self.C[2]) / d[:, 2]
        return self.C + lam[:, None] * d

    def gsd_mm(self, z_m: float) -> float:
        """Ground sampling distance (mm) at the image centre on the plane z = ``z_m``."""
        d = self.rays(np.array([[self.cx, self.cy]]))[0]
        dist = (z_m - self.C[2]) / d[2]
        return 1000.0 * abs(dist) / self.fx

    def row(self) -> dict:
        q = quaternion_of(self.R)
        return dict(zip(COLUMNS, [self.name, self.width, self.height, self.fx, self.fy, self.cx,
                                  self.cy, self.k1, self.k2, *q, *self.C]))


def look_down(heading_rad: float, tilt_rad: float = 0.0) -> np.ndarray:
    """R (world to camera) of a camera looking straight down with the image's x axis at
    ``heading_rad`` (from the world x axis, anticlockwise), tilted forward (towards the
    image's -y side) by ``tilt_rad`` for an oblique view."""
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    x_axis = np.array([c, s, 0.0])
    y_axis = np.array([s, -c, 0.0])  # image down = to the right of the heading
    z_axis = np.array([0.0, 0.0, -1.0])
    R = np.vstack([x_axis, y_axis, z_axis])
    if tilt_rad:
        ct, st = np.cos(tilt_rad), np.sin(tilt_rad)
        tilt = np.array([[1, 0, 0], [0, ct, st], [0, -st, ct]])
        R = tilt @ R
    return R


def quaternion_of(R) -> tuple[float, float, float, float]:
    """(qw, qx, qy, qz) of a rotation matrix, qw >= 0."""
    x, y, z, w = Rotation.from_matrix(np.asarray(R, float)).as_quat()
    q = np.array([w, x, y, z])
    return tuple(float(v) for v in (q if q[0] >= 0 else -q))


def rotation_of(qw, qx, qy, qz) -> np.ndarray:
    return Rotation.from_quat([qx, qy, qz, qw]).as_matrix()


def write_cameras(cameras, path: Path) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for c in cameras:
            # 1e-6 m on the centres: a millimetre on a 1 m baseline from 15 m is a height
            # error of 15 mm; 15 digits on the rest
            w.writerow({k: (f"{v:.6f}" if k in ("cx_m", "cy_m", "cz_m") else
                            f"{v:.15g}" if isinstance(v, float) else v)
                        for k, v in c.row().items()})


def read_cameras(path: Path) -> list[Camera]:
    path = Path(path)
    try:
        rows = list(csv.DictReader(open(path, newline="")))
    except OSError as e:
        raise InputError(f"{path}: cannot read camera poses ({e.strerror})") from None
    if not rows or any(c not in rows[0] for c in COLUMNS):
        raise InputError(f"{path}: a camera pose file needs the columns {', '.join(COLUMNS)}")
    out = []
    for i, r in enumerate(rows, start=2):
        try:
            v = {k: float(r[k]) for k in COLUMNS[1:]}
        except ValueError:
            raise InputError(f"{path} line {i}: a value is not a number") from None
        out.append(Camera(int(v["width"]), int(v["height"]), v["fx"], v["fy"], v["cx"],
                          v["cy"], rotation_of(v["qw"], v["qx"], v["qy"], v["qz"]),
                          np.array([v["cx_m"], v["cy_m"], v["cz_m"]]), v["k1"], v["k2"],
                          r["image"]))
    return out


def triangulate(cams, uv) -> np.ndarray:
    """A point from two or more (camera, pixel) observations by linear least squares (the
    midpoint of the rays in the least-squares sense)."""
    A = np.zeros((3, 3))
    b = np.zeros(3)
    for cam, p in zip(cams, uv):
        d = cam.rays(np.asarray(p, float)[None])[0]
        M = np.eye(3) - np.outer(d, d)
        A += M
        b += M @ cam.C
    return np.linalg.solve(A, b)
