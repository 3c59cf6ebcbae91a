# SPDX-License-Identifier: BSD-3-Clause
"""Rendered drone surveys: images ray-cast from the simulated road, with their truth.

Cameras (:class:`roadmetry.photo.camera.Camera`, COLMAP's convention) fly strips along
the road at ``height_m`` above it, the strips side by side with ``sidelap`` and the
exposures along each with ``overlap`` (:func:`roadmetry.photo.flight.plan_flight`, or
``strip_offsets_m`` given), nadir or tilted by ``tilt_deg`` (oblique), the long image side
across the road.

Each pixel's ray is followed to the pavement exactly: the surface (``RoadSurface.height``)
is sampled on a road-frame grid of one GSD over the image's footprint and the ray's
intersection found by fixed-point iteration on that grid (bilinear), the world-to-road
mapping by nearest station and projection on the tangent, refined on a 0.5 m grid; the
obstacles of ``roadmetry.simulate.objects`` (parked and moving vehicles, poles, walls,
vegetation) are hit exactly by their own ray caster and stand in front of the pavement.

Appearance: the material's colour (``sensors.RGB``: asphalt, white markings, patches,
curbs, verges; each vehicle its own colour, tops lighter than sides) times an asphalt
grain of five octaves of value noise from 2 to 100 GSD (so that features exist at every
scale the matcher looks at) with sparse bright aggregate (a quarter of it on paint:
markings and targets), the surface's cracks dark over their width (``CRACK_DARKNESS``;
their polylines and widths are the truth's ``cracks.csv``), shadows of what stands
between the ground and the sun (dimmed to 45 %), vignetting (``vignetting`` at the
corners), sensor noise (``noise_dn``), optional radial distortion (``k1``) and motion
blur along the flight line (``blur_px``). Moving vehicles drive at ``traffic_m_s`` and are
somewhere else in every image; parked ones stay.

Ground control points: black-and-white quartered squares (``gcp_size_m``) painted on the
pavement every ``gcp_every_m`` along alternate sides of the road; their centres are the
true coordinates.

Per image the truth is written too: ``truth/depth/NAME.npy`` (float32, depth along the
optical axis, m), ``truth/masks/NAME.png`` (255 on vehicles), ``truth/boxes.csv`` (one
row per vehicle seen: image, kind parked/moving, pixel box); and ``cameras_true.csv``
(poses and intrinsics), ``gps.csv`` (the image positions as a drone's GPS records them,
with ``gps_sigma_m`` noise; the same positions, as latitude, longitude and altitude, and
the camera's focal length, in each image's EXIF), ``gcps.csv`` (name, x, y, z) and
``gcp_observations.csv`` (image, name, u, v: where each target's centre is seen, for
tests and for surveys whose operator clicked them).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, replace
from pathlib import Path

import numba
import numpy as np
from pyproj import CRS, Transformer
from scipy.ndimage import uniform_filter1d

from roadmetry.errors import ConfigError
from roadmetry.photo.camera import Camera, look_down, write_cameras
from roadmetry.photo.exif import exif_of
from roadmetry.photo.flight import plan_flight
from roadmetry.simulate.objects import KINDS, cast, place
from roadmetry.simulate.sensors import RGB, station_of
from roadmetry.simulate.surface import MARKING

GCP_KIND = 250  # material code of a target's black quarters (white: MARKING)
#: The share of the surface's brightness an open crack takes (as the crack images of
#: ``roadmetry.simulate.pavement`` draw them).
CRACK_DARKNESS = 0.55


@dataclass(frozen=True)
class Flight:
    """A rendered drone survey. ``gsd_mm`` sets the focal length for ``image_px``."""

    height_m: float = 15.0
    image_px: tuple[int, int] = (1000, 750)
    gsd_mm: float = 5.0
    overlap: float = 0.75
    sidelap: float = 0.60
    start_m: float = 0.0
    end_m: float | None = None
    strip_offsets_m: tuple[float, ...] | None = None
    tilt_deg: float = 0.0
    gps_sigma_m: tuple[float, float] = (1.0, 2.0)
    k1: float = 0.0
    blur_px: float = 0.0
    noise_dn: float = 2.0
    vignetting: float = 0.25
    sun_azimuth_deg: float = 135.0
    sun_elevation_deg: float = 50.0
    gcp_every_m: float = 20.0
    gcp_size_m: float = 0.5
    traffic_m_s: float = 12.0
    supersample: int = 2
    seed: int = 0

    @property
    def focal_px(self) -> float:
        return self.height_m * 1000.0 / self.gsd_mm


def plan_cameras(scenario, flight: Flight) -> tuple[list[Camera], np.ndarray, np.ndarray]:
    """(cameras, strip of each, exposure time of each in s) of ``flight`` over the road."""
    w, h = flight.image_px
    if min(w, h) < 64:
        raise ConfigError(f"image size {w} x {h}: at least 64 pixels each way")
    surf, al = scenario.surface, scenario.alignment
    end = scenario.length_m if flight.end_m is None else flight.end_m
    lo, hi = surf.carriageway_m if surf.roadside else (surf.lane_edges_m[0],
                                                      surf.lane_edges_m[-1])
    f_mm = 10.0  # any: the plan depends only on the GSD
    plan = plan_flight(sensor_mm=(w * f_mm / flight.focal_px, h * f_mm / flight.focal_px),
                       image_px=(w, h), focal_mm=f_mm, gsd=flight.gsd_mm,
                       overlap=flight.overlap, sidelap=flight.sidelap,
                       road_width_m=hi - lo + 1.0)
    if flight.strip_offsets_m is not None:
        offsets = np.asarray(flight.strip_offsets_m, float)
    else:
        n = plan.strips
        mid = 0.5 * (lo + hi)
        offsets = mid + (np.arange(n) - (n - 1) / 2) * plan.strip_spacing_m
    stations = np.arange(flight.start_m, end + 1e-9, plan.spacing_m)
    if len(stations) < 2:
        raise ConfigError(f"stations {flight.start_m:g}-{end:g} m: too short for two images "
                          f"{plan.spacing_m:.2f} m apart")
    cams, strips, times = [], [], []
    fx = flight.focal_px
    base = Camera(w, h, fx, fx, w / 2, h / 2, k1=flight.k1)
    tilt = np.deg2rad(flight.tilt_deg)
    clock = 0.0
    for k, off in enumerate(offsets):
        order = stations if k % 2 == 0 else stations[::-1]  # a lawnmower pattern
        for s in order:
            x, y, heading = al.point(np.array([s]))
            cx, cy = al.to_world(np.array([s]), np.array([off]))
            z = float(surf.height(np.array([s]), np.array([off]))[0]) + flight.height_m
            # the image's x axis (its long side) across the road: heading + 90 degrees
            R = look_down(float(heading[0]) + np.pi / 2, tilt)
            cams.append(base.with_pose(R, np.array([cx[0], cy[0], z]),
                                       name=f"IMG_{len(cams) + 1:04d}"))
            strips.append(k)
            times.append(clock)
            clock += plan.interval_s
        clock += 10.0  # the turn between strips
    return cams, np.array(strips), np.array(times)


def gcp_targets(scenario, flight: Flight) -> list[tuple[str, float, float]]:
    """(name, station, offset) of the painted targets."""
    surf = scenario.surface
    end = scenario.length_m if flight.end_m is None else flight.end_m
    lo, hi = surf.lane_edges_m[0], surf.lane_edges_m[-1]
    out = []
    if flight.gcp_every_m <= 0:
        return out
    for k, s in enumerate(np.arange(flight.start_m + 1.0, end - 1.0 + 1e-9,
                                    flight.gcp_every_m)):
        t = lo + 0.8 if k % 2 == 0 else hi - 0.8
        out.append((f"GCP{k + 1:02d}", float(s), float(t)))
    return out


def world_to_frame(alignment, length_m, x, y):
    """(s, t) of world points: nearest station on a 0.25 m table, then two projections
    on the alignment's tangent there."""
    s = station_of(alignment, x, y, length_m, beyond_m=20.0)
    for _ in range(2):
        qx, qy, h = alignment.point(s)
        dx, dy = x - qx, y - qy
        s = s + dx * np.cos(h) + dy * np.sin(h)
    qx, qy, h = alignment.point(s)
    t = -(x - qx) * np.sin(h) + (y - qy) * np.cos(h)
    return s, t


@numba.njit(cache=True)
def _bilinear(grid, x0, dx, y0, dy, x, y):
    fx = (x - x0) / dx
    fy = (y - y0) / dy
    i = int(np.floor(fx))
    j = int(np.floor(fy))
    n, m = grid.shape
    if i < 0:
        i = 0
    if j < 0:
        j = 0
    if i > n - 2:
        i = n - 2
    if j > m - 2:
        j = m - 2
    a = fx - i
    b = fy - j
    return ((1 - a) * (1 - b) * grid[i, j] + a * (1 - b) * grid[i + 1, j]
            + (1 - a) * b * grid[i, j + 1] + a * b * grid[i + 1, j + 1])


@numba.njit(parallel=True, cache=True)
def _intersect(C, d, smap, tmap, gx0, gdx, gy0, gdy, zgrid, s0, ds, t0, dt, z_start):
    """Ray-pavement intersection: for each ray the distance along it, with (s, t)."""
    n = d.shape[0]
    lam = np.empty(n)
    s_out = np.empty(n)
    t_out = np.empty(n)
    for i in numba.prange(n):
        z = z_start
        s = 0.0
        t = 0.0
        la = 0.0
        for _ in range(12):
            la = (z - C[2]) / d[i, 2]
            x = C[0] + la * d[i, 0]
            y = C[1] + la * d[i, 1]
            s = _bilinear(smap, gx0, gdx, gy0, gdy, x, y)
            t = _bilinear(tmap, gx0, gdx, gy0, gdy, x, y)
            znew = _bilinear(zgrid, s0, ds, t0, dt, s, t)
            if abs(znew - z) < 1e-7:
                z = znew
                break
            z = znew
        lam[i] = (z - C[2]) / d[i, 2]
        s_out[i] = s
        t_out[i] = t
    return lam, s_out, t_out


@numba.njit(cache=True)
def _hash(ix, iy, seed):
    h = (ix * 374761393 + iy * 668265263 + seed * 982451653) & 0xFFFFFFFF
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
    return ((h ^ (h >> 16)) & 0xFFFFFF) / 16777216.0


@numba.njit(cache=True)
def _value_noise(s, t, scale, seed):
    u, v = s / scale, t / scale
    i, j = np.floor(u), np.floor(v)
    a, b = u - i, v - j
    a = a * a * (3 - 2 * a)
    b = b * b * (3 - 2 * b)
    ii, jj = np.int64(i), np.int64(j)
    return ((1 - a) * (1 - b) * _hash(ii, jj, seed) + a * (1 - b) * _hash(ii + 1, jj, seed)
            + (1 - a) * b * _hash(ii, jj + 1, seed) + a * b * _hash(ii + 1, jj + 1, seed))


@numba.njit(parallel=True, cache=True)
def grain(s, t, gsd_m, seed):
    """Asphalt grain: multiplicative brightness about 1 at (s, t) (see module doc)."""
    n = s.shape[0]
    out = np.empty(n)
    scales = (2.0, 5.0, 12.0, 30.0, 100.0)
    amps = (0.35, 0.30, 0.20, 0.12, 0.10)
    for i in numba.prange(n):
        g = 0.0
        for k in range(5):
            g += amps[k] * (_value_noise(s[i], t[i], scales[k] * gsd_m, seed + 17 * k) - 0.5)
        # sparse bright aggregate, a few GSD across
        if _value_noise(s[i], t[i], 3.0 * gsd_m, seed + 101) > 0.8:
            g += 0.45
        out[i] = 1.0 + g
    return out


def grained(rgb, paint, s, t, gsd_m: float, seed: int) -> np.ndarray:
    """Colours ``rgb`` (n, 3) at road-frame points ``s``, ``t`` with the asphalt's grain
    (:func:`grain`); ``paint`` (markings, targets) takes a quarter of it: smoother and
    brighter."""
    g = grain(s, t, gsd_m, seed)
    return rgb * (1.0 + np.where(paint, 0.25, 1.0) * (g - 1.0))[:, None]


def moving_world(scenario, obstacles, time_s, speed):
    """The obstacles at ``time_s``: moving vehicles (pass_id > 0) driven along their lane
    (with the road's direction right of the centre, against it left), on the road's
    length cyclically; all on pass 0 so the caster sees them."""
    L = scenario.length_m
    moved = []
    for ob in obstacles:
        if ob.pass_id > 0:
            sign = 1.0 if ob.t_m < 0 else -1.0
            s = (ob.s_m + sign * speed * time_s) % L
            moved.append(replace(ob, s_m=float(s), pass_id=0))
        else:
            moved.append(ob)
    return place(moved, scenario.surface, scenario.alignment)


def render(scenario, camera: Camera, flight: Flight, world, colours, gcps, rng):
    """(image uint8 (h, w, 3), depth float32 (h, w), vehicle rows (h, w), -1 elsewhere)."""
    surf, al = scenario.surface, scenario.alignment
    w, h = camera.width, camera.height
    q = max(1, int(flight.supersample))
    # q x q samples a pixel, averaged: the pixel's area, not its centre
    uu, vv = np.meshgrid(np.arange(w * q) / q + 0.5 / q, np.arange(h * q) / q + 0.5 / q)
    uv = np.column_stack([uu.ravel(), vv.ravel()])
    d = camera.rays(uv)
    # footprint on the pavement's rough level, grown by 1 m for the relief
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h], [w / 2, h / 2]], float)
    s_c, t_c = world_to_frame(al, scenario.length_m, camera.C[:1], camera.C[1:2])
    z_mid = float(surf.height(s_c, t_c)[0])
    foot = camera.ground_points(corners, z_mid)
    gx = np.arange(foot[:, 0].min() - 1.0, foot[:, 0].max() + 1.0, 0.5)
    gy = np.arange(foot[:, 1].min() - 1.0, foot[:, 1].max() + 1.0, 0.5)
    GX, GY = np.meshgrid(gx, gy, indexing="ij")
    smap, tmap = world_to_frame(al, scenario.length_m, GX.ravel(), GY.ravel())
    smap, tmap = smap.reshape(GX.shape), tmap.reshape(GX.shape)
    step = flight.gsd_mm / 1000.0
    ss = np.arange(smap.min() - 0.2, smap.max() + 0.2, step)
    tt = np.arange(tmap.min() - 0.2, tmap.max() + 0.2, step)
    zg = surf.height(np.repeat(ss, len(tt)), np.tile(tt, len(ss))).reshape(len(ss), len(tt))
    lam, s, t = _intersect(camera.C, np.ascontiguousarray(d), smap, tmap, gx[0], 0.5, gy[0],
                           0.5, zg, ss[0], step, tt[0], step, z_mid)
    X = camera.C + lam[:, None] * d
    # obstacles in front of the pavement
    dist_ground = lam  # d is a unit vector: lam is the distance
    r_ob, row = cast(world, np.full(len(d), camera.C[0]), np.full(len(d), camera.C[1]),
                     np.full(len(d), camera.C[2]), d[:, 0], d[:, 1], d[:, 2], 0,
                     max_m=dist_ground)
    on_ob = (row >= 0) & (r_ob < dist_ground)
    dist = np.where(on_ob, r_ob, dist_ground)
    # colour
    mat = surf.material(s, t)
    quarters = []
    for _, gs, gt in gcps:
        ds_, dt_ = s - gs, t - gt
        half = flight.gcp_size_m / 2
        inside = (np.abs(ds_) <= half) & (np.abs(dt_) <= half)
        black = inside & ((ds_ > 0) == (dt_ > 0))
        mat = np.where(inside, np.where(black, GCP_KIND, MARKING), mat)
        # the black share of each sample's footprint (a box of GSD / supersample): the
        # quarters' edges where they fall within a sample, not snapped to the samples
        a = step / flight.supersample
        fs = np.clip(ds_[inside] / a + 0.5, 0.0, 1.0)
        ft = np.clip(dt_[inside] / a + 0.5, 0.0, 1.0)
        quarters.append((inside, fs * ft + (1 - fs) * (1 - ft)))
    rgb = np.empty((len(d), 3))
    for code in np.unique(mat):
        m = mat == code
        rgb[m] = (25, 25, 25) if code == GCP_KIND else RGB[int(code)]
    for inside, share in quarters:
        rgb[inside] = share[:, None] * (25, 25, 25) + (1 - share[:, None]) * RGB[MARKING]
    # asphalt takes the full grain; paint (markings, targets) is smoother and brighter
    paint = (mat == MARKING) | (mat == GCP_KIND)
    rgb = grained(rgb, paint, s, t, flight.gsd_mm / 1000.0, flight.seed)
    if surf.cracks:
        # the surface's cracks are dark over their width (a crack narrower than a pixel
        # darkens it by the share of its samples on the crack)
        rgb[surf.cracks_m(s, t) < 0] *= 1.0 - CRACK_DARKNESS
    if on_ob.any():
        k = row[on_ob]
        hit = camera.C + r_ob[on_ob, None] * d[on_ob]
        top = hit[:, 2] >= world[k, 4] + 0.97 * (world[k, 7] + world[k, 9])
        base = colours[k].astype(float)
        kinds = world[k, 1]
        for kind_name, col in (("pole", RGB[KINDS["pole"]]), ("wall", RGB[KINDS["wall"]]),
                               ("vegetation", RGB[KINDS["vegetation"]]),
                               ("pedestrian", RGB[KINDS["pedestrian"]]),
                               ("debris", RGB[KINDS["debris"]])):
            base[kinds == KINDS[kind_name]] = col
        shade = np.where(top, 1.1, 0.7)[:, None]
        rgb[on_ob] = base * shade * (1 + 0.05 * rng.normal(size=(on_ob.sum(), 1)))
    # shadows on the pavement
    sun = np.array([np.cos(np.deg2rad(flight.sun_elevation_deg))
                    * np.cos(np.deg2rad(flight.sun_azimuth_deg)),
                    np.cos(np.deg2rad(flight.sun_elevation_deg))
                    * np.sin(np.deg2rad(flight.sun_azimuth_deg)),
                    np.sin(np.deg2rad(flight.sun_elevation_deg))])
    g = ~on_ob
    if len(world) and g.any():
        _, srow = cast(world, X[g, 0], X[g, 1], X[g, 2] + 1e-3, sun[0], sun[1], sun[2], 0,
                       max_m=40.0)
        dim = np.ones(g.sum())
        dim[srow >= 0] = 0.45
        rgb[g] *= dim[:, None]
    img = rgb.reshape(h, q, w, q, 3).mean(axis=(1, 3))
    uu, vv = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    if flight.blur_px > 0:
        img = uniform_filter1d(img, max(1, int(round(flight.blur_px))), axis=0)
    r2 = ((uu - w / 2) ** 2 + (vv - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
    img = img * (1 - flight.vignetting * r2)[..., None]
    img = img + rng.normal(0, flight.noise_dn, img.shape)
    depth = ((dist[:, None] * d) @ camera.R[2]).reshape(h, q, w, q).mean(axis=(1, 3))
    vehicle = np.where(on_ob & (world[np.maximum(row, 0), 1] == KINDS["vehicle"]), row, -1) \
        if len(world) else np.full(len(d), -1)
    vehicle = vehicle.reshape(h, q, w, q).max(axis=(1, 3))  # a pixel touched by a vehicle
    return (np.clip(img, 0, 255).round().astype(np.uint8), depth.astype(np.float32), vehicle)


#: The rendered camera's pixel pitch (the drone study's camera: 2.4 um), for its EXIF.
PIXEL_MM = 0.0024


def _exifs(crs, cams, gps):
    """Each image's EXIF: the camera (focal length for ``PIXEL_MM`` pixels) and, where the
    scenario has a CRS, the noisy GPS position as latitude, longitude and altitude."""
    lonlat = [(0.0, 0.0)] * len(cams)
    if crs:
        tr = Transformer.from_crs(CRS.from_user_input(crs), CRS.from_epsg(4326),
                                  always_xy=True)
        lon, lat = tr.transform([g[0] for g in gps], [g[1] for g in gps])
        lonlat = list(zip(lon, lat))
    out = []
    for cam, g, (lon, lat) in zip(cams, gps, lonlat):
        ex = exif_of("roadmetry", "rendered nadir camera", cam.fx * PIXEL_MM, PIXEL_MM, lat,
                     lon, float(g[2]))
        if not crs:
            del ex[0x8825]
        out.append(ex)
    return out


def write_images(scenario, folder: Path, flight: Flight) -> dict:
    """Render ``flight`` over ``scenario`` into ``folder`` (see the module docstring)."""
    from PIL import Image


    rng = np.random.default_rng([flight.seed, 41])
    cams, strips, times = plan_cameras(scenario, flight)
    gcps = gcp_targets(scenario, flight)
    (folder / "images").mkdir(parents=True)
    truth = folder / "truth"
    (truth / "depth").mkdir(parents=True, exist_ok=True)
    (truth / "masks").mkdir(parents=True, exist_ok=True)
    static = place(scenario.obstacles, scenario.surface, scenario.alignment)
    colours = np.random.default_rng([flight.seed, 3]).integers(20, 235, (len(static), 3))
    boxes = []
    sig_h, sig_v = flight.gps_sigma_m
    gps_rng = np.random.default_rng([flight.seed, 43])
    gps = [cam.C + gps_rng.normal(0, 1, 3) * (sig_h, sig_h, sig_v) for cam in cams]
    exifs = _exifs(scenario.crs, cams, gps)
    for cam, when, exif in zip(cams, times, exifs):
        world = moving_world(scenario, scenario.obstacles, when, flight.traffic_m_s) \
            if scenario.obstacles else np.zeros((0, 12))
        img, depth, vehicle = render(scenario, cam, flight, world, colours, gcps, rng)
        Image.fromarray(img).save(folder / "images" / f"{cam.name}.png", exif=exif)
        np.save(truth / "depth" / f"{cam.name}.npy", depth)
        Image.fromarray(np.where(vehicle >= 0, 255, 0).astype(np.uint8)).save(
            truth / "masks" / f"{cam.name}.png")
        for k in np.unique(vehicle[vehicle >= 0]):
            vv, uu = np.nonzero(vehicle == k)
            moving = scenario.obstacles[k].pass_id > 0
            boxes.append((cam.name, "moving" if moving else "parked", int(uu.min()),
                          int(vv.min()), int(uu.max()) + 1, int(vv.max()) + 1))
    write_cameras(cams, folder / "cameras_true.csv")
    with open(folder / "gps.csv", "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["image", "x", "y", "z", "strip", "time_s"])
        for cam, k, when, g in zip(cams, strips, times, gps):
            wr.writerow([cam.name, *(f"{v:.3f}" for v in g), int(k), f"{when:.2f}"])
    with open(truth / "boxes.csv", "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["image", "kind", "u0", "v0", "u1", "v1"])
        wr.writerows(boxes)
    pts = []
    with open(folder / "gcps.csv", "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["name", "x", "y", "z"])
        for name, s, t in gcps:
            x, y = scenario.alignment.to_world(np.array([s]), np.array([t]))
            z = float(scenario.surface.height(np.array([s]), np.array([t]))[0])
            pts.append((name, np.array([x[0], y[0], z])))
            wr.writerow([name, f"{x[0]:.4f}", f"{y[0]:.4f}", f"{z:.4f}"])
    with open(folder / "gcp_observations.csv", "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["image", "name", "u", "v"])
        for cam in cams:
            for name, X in pts:
                uv, z = cam.project(X[None])
                u, v = uv[0]
                if z[0] > 0 and 0 <= u < cam.width and 0 <= v < cam.height:
                    wr.writerow([cam.name, name, f"{u:.3f}", f"{v:.3f}"])
    return {"images": len(cams), "strips": int(strips.max() + 1), "gcps": len(gcps),
            "vehicle_boxes": len(boxes), "gsd_mm": flight.gsd_mm, "height_m": flight.height_m}
