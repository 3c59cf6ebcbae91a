# SPDX-License-Identifier: BSD-3-Clause
"""The ``roadmetry photo`` job: drone images in, a dense metric road cloud out.

Stages (each timed in ``photo_summary.json``): masks (the user's, or a YOLO detector's:
:mod:`roadmetry.photo.detect`; masked pixels give SfM no feature and the depth map no
height; with or without, fusion drops vehicles: they stand outside the sweep's band and
do not agree across views), poses (a camera file, or SfM with
:mod:`roadmetry.photo.sfm`), depth maps
(:func:`roadmetry.photo.mvs.sweep` per image against its best neighbours, on the images
shrunk ``photo.depth_scale`` times each way; the pavement's
base plane from the ground control points under the image where three or more are,
else from a coarse sweep), fusion (:mod:`roadmetry.photo.fusion`).

Writes into the output folder: ``cloud.laz`` (LAS 1.4 point format 7: RGB, grey as
intensity, 0.1 mm scale, classification 11 road surface, point source id 1; the number
of pixels behind each point in the extra dimension ``views``), ``cameras.csv`` (the poses
used),
``path.csv`` (the road's path from the flight line: the middle strip's camera centres,
or the mean of the two middle strips, every metre, carried on half a footprint past the
first and last exposures; x, y),
``quality.csv`` (per image: pixels matched, median confidence, neighbours, base plane
source, pixels masked), ``orthophoto.tif`` (with ``photo.orthophoto``, the default: a
true orthophoto of the pavement at the images' ground sampling distance, vehicles left
out where other views see the road: :mod:`roadmetry.photo.ortho`), ``photo_summary.json`` (images, GSD and overlaps achieved, points, density,
seconds per stage) and ``config.yaml``.
"""

from __future__ import annotations

import csv
import json
import os
import time
from pathlib import Path

import laspy
import numpy as np
import shapely
from scipy.spatial import cKDTree

from roadmetry.cluster import cluster_client, ordered_results
from roadmetry.config import RoadmetryConfig, dump_config
from roadmetry.errors import InputError
from roadmetry.export import atomic_dir, check_output
from roadmetry.photo import detect, fusion, mvs
from roadmetry.photo.camera import read_cameras, write_cameras
from roadmetry.photo.exif import user_crs
from roadmetry.photo.flight import check_survey, footprint
from roadmetry.photo.images import list_images, read_gcps, read_image
from roadmetry.photo.mvs_torch import device_of
from roadmetry.photo.ortho import write_orthophoto
from roadmetry.photo.sfm import reconstruct


def road_path(cameras, strips, extend_m: float = 0.0) -> np.ndarray:
    """The road's path (x, y every metre) from the flight line: the middle strip's
    camera centres (the mean of the two middle strips' for an even count), carried on
    straight by ``extend_m`` past the first and last exposures (half a footprint: the
    road the images see beyond them)."""
    strips = np.asarray(strips)
    ks = np.unique(strips)
    mids = [ks[len(ks) // 2]] if len(ks) % 2 else [ks[len(ks) // 2 - 1], ks[len(ks) // 2]]
    lines = []
    for k in mids:
        c = np.array([cam.C[:2] for cam, s in zip(cameras, strips) if s == k])
        if len(lines) and np.dot(c[-1] - c[0], lines[0][-1] - lines[0][0]) < 0:
            c = c[::-1]  # flown the other way
        lines.append(c)
    if len(lines) == 2:  # matched point by point to the first
        a, b = lines
        _, j = cKDTree(b).query(a)
        line = 0.5 * (a + b[j])
    else:
        line = lines[0]
    if len(line) >= 2 and extend_m > 0:
        u0 = (line[0] - line[1]) / (np.linalg.norm(line[0] - line[1]) + 1e-12)
        u1 = (line[-1] - line[-2]) / (np.linalg.norm(line[-1] - line[-2]) + 1e-12)
        line = np.vstack([line[0] + extend_m * u0, line, line[-1] + extend_m * u1])
    d = np.r_[0.0, np.cumsum(np.hypot(*np.diff(line, axis=0).T))]
    keep = np.r_[True, np.diff(d) > 1e-6]
    line, d = line[keep], d[keep]
    u = np.r_[np.arange(0.0, d[-1], 1.0), d[-1]]
    return np.column_stack([np.interp(u, d, line[:, 0]), np.interp(u, d, line[:, 1])])


def strips_of(cameras) -> np.ndarray:
    """Strip of each camera, in the order flown: a new strip begins where the step from
    one exposure to the next turns by more than 45 degrees from the strip's direction
    (the sideways move to the next strip, or a reversal), or is more than five typical
    steps long."""
    C = np.array([c.C[:2] for c in cameras])
    out = np.zeros(len(C), int)
    if len(C) < 3:
        return out
    step = np.diff(C, axis=0)
    length = np.hypot(*step.T)
    typical = np.median(length) + 1e-9
    strip, heading = 0, None
    for i in range(1, len(C)):
        u = step[i - 1] / (length[i - 1] + 1e-12)
        if length[i - 1] > 5 * typical or (heading is not None and
                                           float(np.dot(u, heading)) < np.cos(np.pi / 4)):
            strip += 1
            heading = None  # the step into a strip says nothing of its direction
        elif heading is None:
            heading = u
        else:
            heading = heading + u
            heading = heading / np.linalg.norm(heading)
        out[i] = strip
    return out


def run_photo(images: Path, out_dir: Path, config: RoadmetryConfig, *, poses=None, gcps=None,
              masks=None, detector=None, crs=None, overwrite: bool = False,
              progress=None, client=None) -> dict:
    """Reconstruct ``images`` into ``out_dir`` (see the module docstring). ``masks``: a
    folder of the user's masks, or ``detector``: ``yolo:MODEL.pt``
    (:func:`roadmetry.photo.detect.masker`). ``client``: a :class:`distributed.Client`
    whose workers compute the depth maps (else ``run.workers`` / ``run.scheduler``, else
    this process; :func:`roadmetry.cluster.cluster_client`)."""
    timers = {}
    t0 = time.perf_counter()
    out_dir = check_output(out_dir, overwrite=overwrite, inputs=[images])
    files = list_images(images)
    pc = config.photo
    if crs is not None:
        user_crs(crs)
    gcp = read_gcps(gcps) if gcps else {}
    backend = pc.backend or ("torch" if pc.device == "cuda" else "numba")
    if backend == "torch":  # refused now, not after the SfM
        device_of(pc.device)
    masker = detect.masker(config, masks=masks, detector=detector)  # refused now too
    imgs = [read_image(f) for f in files]
    tick = time.perf_counter()
    vehicle = [masker(f.name, im) if masker else None for f, im in zip(files, imgs)]
    timers["masks"] = time.perf_counter() - tick
    tick = time.perf_counter()
    cams, source, sfm_info, crs = camera_poses(files, config, poses=poses, gcp=gcp,
                                               gcps=gcps, crs=crs, masks=vehicle)
    timers["poses"] = time.perf_counter() - tick
    for f, im, c in zip(files, imgs, cams):
        if im.shape[:2] != (c.height, c.width):
            raise InputError(f"{f}: {im.shape[1]} x {im.shape[0]} px but its camera says "
                             f"{c.width} x {c.height}; images of mixed cameras or sizes cannot "
                             "share one reconstruction")
    strips = strips_of(cams)
    gcp_pts = np.array(list(gcp.values())) if gcp else np.zeros((0, 3))
    z_ground = float(np.median(gcp_pts[:, 2])) if len(gcp_pts) else None

    tick = time.perf_counter()
    with cluster_client(workers=config.run.workers, scheduler=config.run.scheduler,
                        client=client) as dask_client:
        maps, dimgs, rows = depth_maps(files, cams, imgs, vehicle, pc, strips=strips,
                                       gcp_pts=gcp_pts, z_ground=z_ground, backend=backend,
                                       progress=progress, client=dask_client)
    timers["depth_maps"] = time.perf_counter() - tick

    tick = time.perf_counter()
    xyz, rgb, count, kept, total = fuse(maps, dimgs, rows, pc)
    timers["fusion"] = time.perf_counter() - tick
    if len(xyz) == 0:
        raise InputError(f"{images}: no pavement point agreed across views; check the poses "
                         "and the overlap")

    ground_z = z_ground if z_ground is not None else float(np.median(xyz[:, 2]))
    check = check_survey(cams, ground_z, strips=strips)
    area = len(xyz) * pc.resolution_m ** 2
    summary = {"images": len(files), "poses": source, "points": int(len(xyz)),
               "sweep": f"{backend} on {pc.device}",
               "masks": "none (fusion's checks only)" if masker is None else
               f"folder {masks}" if masks is not None else f"detector {detector}",
               "sfm": sfm_info if poses is None else None,
               "pixels_kept_pct": round(100 * kept / max(total, 1), 2),
               "resolution_m": pc.resolution_m, "covered_m2": round(area, 2),
               "points_per_cm2": round(len(xyz) / (area * 1e4), 4), **check,
               "seconds": {k: round(v, 2) for k, v in timers.items()}}
    with atomic_dir(out_dir, overwrite=overwrite) as tmp:
        write_cloud(tmp / "cloud.laz", xyz, rgb, count, crs=crs)
        if pc.orthophoto:
            tick = time.perf_counter()
            gsd = pc.ortho_gsd_m or check["gsd_mm_median"] / 1000.0
            summary |= write_orthophoto(tmp / "orthophoto.tif", xyz, cams, imgs, vehicle,
                                        gsd_m=gsd, cell_m=pc.ortho_cell_m,
                                        fill_m=3 * pc.ortho_cell_m,
                                        crs=None if crs is None else user_crs(crs).to_wkt())
            summary["seconds"]["orthophoto"] = round(time.perf_counter() - tick, 2)
        write_cameras(cams, tmp / "cameras.csv")
        c0 = cams[0]
        along = min(c0.width, c0.height) * c0.gsd_mm(ground_z) / 1000.0
        line = road_path(cams, strips, extend_m=0.5 * along)
        np.savetxt(tmp / "path.csv", line, delimiter=",", header="x,y", comments="",
                   fmt="%.4f")
        with open(tmp / "quality.csv", "w", newline="") as fh:
            keys = list(rows[0])
            w = csv.DictWriter(fh, fieldnames=keys)
            w.writeheader()
            w.writerows(rows)
        summary["seconds"]["total"] = round(time.perf_counter() - t0, 2)
        (tmp / "photo_summary.json").write_text(json.dumps(summary, indent=2),
                                                encoding="utf-8")
        (tmp / "config.yaml").write_text(dump_config(config), encoding="utf-8")
    return summary


def camera_poses(files, config: RoadmetryConfig, *, poses=None, gcp=None, gcps=None,
                 crs=None, masks=None):
    """Every image's camera: from the camera file ``poses``, else by SfM georeferenced by
    the ground control ``gcp`` (read from ``gcps``, with its gcp_observations.csv beside
    it where there is one) or the images' GPS. Returns (cameras in the images' order,
    where they came from, the SfM's summary or None, the CRS: the SfM's UTM zone where
    none was given and the GPS gave one)."""
    if poses is not None:
        cams = read_cameras(poses)
        by_name = {c.name: c for c in cams}
        known = {Path(n).stem: c for n, c in by_name.items()}
        missing = [f.name for f in files if f.name not in by_name and f.stem not in known]
        if missing:
            raise InputError(f"{poses}: no pose for {len(missing)} image(s), e.g. {missing[0]}; "
                             "the camera file must name every image")
        return [by_name.get(f.name) or known[f.stem] for f in files], "camera file", None, crs
    obs = Path(gcps).parent / "gcp_observations.csv" if gcps else None
    cams, sfm_info = reconstruct(files, config, gcps=gcp or {},
                                 observations=obs if obs and obs.exists() else None,
                                 crs=crs, masks=masks)
    if crs is None and sfm_info.get("crs"):
        crs = sfm_info["crs"]  # the UTM zone the EXIF GPS was put into
    source = f"SfM ({sfm_info['pairing']}), georeferenced by {sfm_info['georeferenced_by']}"
    return cams, source, sfm_info, crs


def _estimate(pc, backend, cam, im, ncams, nimgs, *, base, guess):
    """One image's depth map against its neighbours (the settings ``pc``)."""
    estimate = mvs.ESTIMATORS[pc.estimator]
    return estimate(cam, im, ncams, nimgs, base=base, z_guess=guess, band_m=pc.band_m,
                    planes=pc.planes, window=pc.window, aggregate=pc.aggregate,
                    best_of=pc.best_of, min_confidence=pc.min_confidence,
                    min_texture=pc.min_texture, guide=pc.guide,
                    guide_band_m=pc.guide_band_m, backend=backend, device=pc.device)


def depth_map_task(files, i: int, nb, dcams, pc, backend, *, base, guess, mask=None,
                   threads: int = 1):
    """A Dask task: image ``i``'s depth map against its neighbours ``nb``, the images
    read from ``files`` by the worker itself (shrunk as :func:`depth_maps` shrinks them);
    ``mask`` (shrunk) takes out the vehicles."""
    import numba

    numba.set_num_threads(min(max(1, threads), numba.config.NUMBA_NUM_THREADS))
    f = pc.depth_scale

    def load(k):
        im = read_image(files[k])
        return mvs.shrink_image(im, f) if f > 1 else im

    dm = _estimate(pc, backend, dcams[i], load(i), [dcams[k] for k in nb],
                   [load(k) for k in nb], base=base, guess=guess)
    if mask is not None:
        dm.z[mask] = np.nan
    return dm


def depth_maps(files, cams, imgs, vehicle, pc, *, strips, gcp_pts, z_ground, backend,
               progress=None, client=None):
    """A depth map of every image against its neighbours (``pc``: the photo settings), on
    the images shrunk ``pc.depth_scale`` times; vehicles masked out. With ``client`` (a
    :class:`distributed.Client`) each map is a task (:func:`depth_map_task`) whose worker
    reads its images from ``files`` (a folder every worker sees). Returns the maps with
    their neighbours, the images they were taken on, and a quality row per image."""
    f = pc.depth_scale  # depth maps on images shrunk f times each way, their cameras scaled
    dcams = [mvs.scaled(c, f) for c in cams] if f > 1 else cams
    dimgs = [mvs.shrink_image(im, f) for im in imgs] if f > 1 else imgs
    dveh = [None if m is None else mvs.shrink_mask(m, f) for m in vehicle]
    plan = []
    for i, cam in enumerate(dcams):
        guess = z_ground if z_ground is not None else cam.C[2] - pc.height_m
        nb = mvs.neighbours(dcams, i, count=pc.neighbours, ground_z=guess,
                            min_overlap=pc.min_overlap)
        if not nb:
            raise InputError(f"{files[i]}: no other image overlaps it by "
                             f"{pc.min_overlap:.0%}; fly with 75 % forward and 60 % side "
                             "overlap, or remove it")
        plan.append((nb, guess) + _ground_plane(cam, guess, gcp_pts))
    if client is not None:
        token = os.urandom(4).hex()
        names = [str(x) for x in files]
        futures = ordered_results([
            client.submit(depth_map_task, names, i, nb, dcams, pc, backend, base=base,
                          guess=guess, mask=dveh[i], key=f"roadmetry-depth-map-{i}-{token}",
                          pure=False)
            for i, (nb, guess, base, _) in enumerate(plan)])
    maps, rows = [], []
    for i, (cam, im) in enumerate(zip(dcams, dimgs)):
        nb, guess, base, base_src = plan[i]
        if client is not None:
            dm = next(futures)
        else:
            dm = _estimate(pc, backend, cam, im, [dcams[k] for k in nb],
                           [dimgs[k] for k in nb], base=base, guess=guess)
            if dveh[i] is not None:
                dm.z[dveh[i]] = np.nan
        maps.append((dm, nb))
        good = np.isfinite(dm.z)
        rows.append({"image": files[i].name, "strip": int(strips[i]),
                     "matched_pct": round(100 * float(good.mean()), 2),
                     "median_confidence": round(float(np.median(dm.confidence[good])), 3)
                     if good.any() else "", "neighbours": " ".join(files[k].name for k in nb),
                     "base": base_src, "masked_pct": round(100 * float(vehicle[i].mean()), 2)
                     if vehicle[i] is not None else ""})
        if progress:
            progress(i + 1, len(cams))
    return maps, dimgs, rows


def _ground_plane(cam, guess: float, gcp_pts):
    """The plane of the ground control under the image's footprint (three points or more
    within 2 m of it) as the sweep's base, else None: (base, where it came from)."""
    if len(gcp_pts) < 3:
        return None, "coarse sweep"
    foot = footprint(cam, guess).buffer(2.0)
    under = [p for p in gcp_pts if foot.contains(shapely.Point(p[0], p[1]))]
    if len(under) >= 3:
        return mvs.base_plane(np.array(under)), "ground control"
    return None, "coarse sweep"


def fuse(maps, dimgs, rows, pc):
    """The depth maps' points kept where enough other views agree, pooled into cells of
    ``pc.resolution_m``: (xyz, rgb, views per point, pixels kept, pixels). Each image's
    quality row gets its consistent share."""
    pool = fusion.CellPool(pc.resolution_m)
    kept = total = 0
    for i, (dm, nb) in enumerate(maps):
        X, _, rgb, weight = fusion.map_points(dm, dimgs[i])
        cnt, seen = fusion.consistent(X, [maps[k][0] for k in nb],
                                      tolerance_m=pc.tolerance_m)
        ok = (cnt >= np.minimum(pc.min_views, seen)) & (cnt >= 1)
        kept += int(ok.sum())
        total += len(ok)
        rows[i]["consistent_pct"] = round(100 * float(ok.mean()), 2) if len(ok) else 0.0
        pool.add(X[ok], rgb[ok], weight[ok])
    xyz, rgb, count = pool.points()
    return xyz, rgb, count, kept, total


def write_cloud(path: Path, xyz, rgb, count, *, crs=None) -> None:
    """The fused cloud as LAS 1.4 point format 7 at 0.1 mm."""
    header = laspy.LasHeader(point_format=7, version="1.4")
    header.add_extra_dims([laspy.ExtraBytesParams("views", np.uint16, description="pixels "
                                                  "pooled into the point")])
    header.scales = np.array([1e-4, 1e-4, 1e-4])
    header.offsets = np.floor(xyz.min(axis=0))
    if crs is not None:
        header.add_crs(user_crs(crs))
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    rgb16 = rgb.astype(np.uint16) * 257
    las.red, las.green, las.blue = rgb16[:, 0], rgb16[:, 1], rgb16[:, 2]
    las.intensity = (rgb.astype(float) @ [0.299, 0.587, 0.114] * 257).astype(np.uint16)
    las.classification = np.full(len(xyz), 11, np.uint8)
    las.point_source_id = np.ones(len(xyz), np.uint16)
    las.views = np.minimum(count, 65535).astype(np.uint16)
    las.write(str(path))
