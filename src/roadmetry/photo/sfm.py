# SPDX-License-Identifier: BSD-3-Clause
"""Structure from motion with pycolmap (COLMAP's CPU pipeline), georeferenced.

1. SIFT features of every image, one camera shared by all: a ``PINHOLE`` camera whose
   focal length (``photo.focal_px``, a calibration, else the EXIF's) is held fixed in the
   bundle adjustment, which takes out most of the smooth height bowl that parallel nadir
   strips leave in a self-calibrated model; with ``photo.refine_focal`` a
   ``SIMPLE_RADIAL`` camera refined from it (or from the image size).
2. Pairs: every pair up to ``photo.max_exhaustive`` images; beyond, sequential pairs
   (the ten exposures either side in the order of the files) plus spatial pairs from the
   images' GPS positions (``gps.csv`` beside the image folder: image, x, y, z; else
   the EXIF GPS), never exhaustive.
3. Incremental mapping; the largest model is kept.
4. Georeferencing, a similarity (scale, rotation, shift: Umeyama) from the model's frame
   to the world: onto the ground control points when three or more are observed
   (``gcp_observations.csv`` beside ``gcps.csv``: image, name, u, v; without it the
   painted targets are found in the images, :mod:`roadmetry.photo.targets`; each point
   triangulated in the model from its observations), else onto the images' GPS positions.
5. With the ground control (``photo.gcp_bundle``): a bundle adjustment of the placed
   model in which the GCPs are fixed points with their image observations, so that
   they, not the similarity alone, hold a long survey where its model has drifted.

The poses are returned as :class:`roadmetry.photo.camera.Camera` (COLMAP's convention,
world = the GCPs' or GPS's CRS).
"""

from __future__ import annotations

import csv
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from roadmetry.errors import InputError, require
from roadmetry.geometry import similarity, umeyama
from roadmetry.photo import exif
from roadmetry.photo.camera import Camera, triangulate
from roadmetry.photo.images import read_image
from roadmetry.photo.mvs import grey
from roadmetry.photo.targets import observe


def read_gps(path: Path, images=()) -> dict[str, np.ndarray]:
    """Image positions (image, x, y, z) keyed by the image file's name: a row may name its
    image with or without the extension (``IMG_0001`` for ``IMG_0001.png``); rows naming no
    image of ``images`` (when given) are left out."""
    rows = list(csv.DictReader(open(path, newline="", encoding="utf-8")))
    if not rows or any(k not in rows[0] for k in ("image", "x", "y", "z")):
        raise InputError(f"{path}: an image position file needs the columns image, x, y, z")
    names = set(images)
    stems = {Path(n).stem: n for n in images}
    out = {}
    try:
        for r in rows:
            name = r["image"] if not names or r["image"] in names \
                else stems.get(Path(r["image"]).stem)
            if name is not None:
                out[name] = np.array([float(r["x"]), float(r["y"]), float(r["z"])])
    except ValueError:
        raise InputError(f"{path}: x, y, z must be numbers") from None
    return out


def read_observations(path: Path, images, gcps) -> list[tuple[str, str, float, float]]:
    """GCP observations (image, name, u, v), checked against the images and GCPs."""
    rows = list(csv.DictReader(open(path, newline="", encoding="utf-8")))
    if not rows or any(k not in rows[0] for k in ("image", "name", "u", "v")):
        raise InputError(f"{path}: GCP observations need the columns image, name, u, v")
    stems = {Path(n).stem: n for n in images}
    out = []
    for i, r in enumerate(rows, start=2):
        img = r["image"] if r["image"] in images else stems.get(Path(r["image"]).stem)
        if img is None:
            raise InputError(f"{path} line {i}: image {r['image']!r} is not in the image "
                             "folder; the observations must name the survey's images")
        if r["name"] not in gcps:
            raise InputError(f"{path} line {i}: GCP {r['name']!r} is not in the GCP file; "
                             "the observations must name its points")
        out.append((img, r["name"], float(r["u"]), float(r["v"])))
    return out


def _triangulated(cams, obs) -> dict[str, np.ndarray]:
    """Each ground control point triangulated from its observations ``obs`` (image,
    name, u, v) in the cameras ``cams`` (by image name) that see it, where two or more
    do."""
    by_gcp: dict[str, list] = {}
    for img, name, u, v in obs:
        if img in cams:
            by_gcp.setdefault(name, []).append((cams[img], (u, v)))
    return {n: triangulate([c for c, _ in o], [p for _, p in o]) for n, o in by_gcp.items()
            if len(o) >= 2}


def camera_and_positions(files, config, *, gps=None, crs=None, need_crs=False):
    """(focal length in pixels or None, where it came from, image positions, where they
    came from, the positions' CRS or None) of a survey, from ``photo.focal_px`` or the
    EXIF (:mod:`roadmetry.photo.exif`), and from ``gps`` (gps.csv, default: beside the
    images' folder; in the survey's CRS) or the EXIF GPS in ``crs`` (the UTM zone when
    None; not used when None and ``need_crs``: ground control in a CRS not given). Refuses
    images of mixed cameras and, unless ``photo.refine_focal``, a survey with no focal
    length."""
    files = [Path(f) for f in files]
    names = [f.name for f in files]
    pc = config.photo
    exifs = [exif.read_exif(f) for f in files]
    exif.one_camera(exifs, files)
    focal, focal_src = pc.focal_px, "photo.focal_px"
    if not focal:
        focal, focal_src = exifs[0].focal_px(), "EXIF"
    if not focal and not pc.refine_focal:
        raise InputError(f"{files[0]}: no focal length in its EXIF (FocalLength with "
                         "FocalPlaneXResolution, or FocalLengthIn35mmFilm); give the "
                         "camera's calibrated --focal-px, or set photo.refine_focal=true "
                         "to self-calibrate (oblique strips needed)")
    gps_path = Path(gps) if gps else files[0].parent.parent / "gps.csv"
    if gps_path.exists():
        return focal, focal_src, read_gps(gps_path, names), f"{gps_path.name}", crs
    if not any(e.has_gps for e in exifs):
        return focal, focal_src, {}, None, crs
    if crs is None and need_crs:  # the ground control's CRS is not known
        return focal, focal_src, {}, "EXIF GPS not used: no --crs", None
    where = exif.survey_crs(exifs, crs)
    return focal, focal_src, exif.positions(exifs, where), "EXIF GPS", where


def write_masks(folder: Path, names, masks) -> None:
    """COLMAP's feature masks: ``NAME.png`` beside each image's name, 0 where no
    feature may be taken (every image gets one: COLMAP skips an image whose mask is
    missing)."""
    from PIL import Image

    folder.mkdir()
    shape = next(m.shape for m in masks if m is not None)
    for name, m in zip(names, masks):
        keep = np.ones(shape, bool) if m is None else ~m
        Image.fromarray(np.where(keep, 255, 0).astype(np.uint8)).save(folder / f"{name}.png")


def reconstruct(files, config, *, gcps=None, observations=None, gps=None, work=None,
                crs=None, masks=None):
    """(cameras in the world, info) of the images ``files``. ``gcps``: name -> xyz;
    ``observations``: path of gcp_observations.csv (without one the targets are found in
    the images, :mod:`roadmetry.photo.targets`);
    ``gps``: path of gps.csv (default: beside the images' folder; else the EXIF GPS);
    ``crs``: the survey's CRS (the EXIF GPS goes into it); ``masks``: per image (in the
    order of ``files``) a bool mask, True on vehicles (no feature is taken there), or
    None."""
    pycolmap = require("pycolmap", "photo")

    files = [Path(f) for f in files]
    folder = files[0].parent
    names = [f.name for f in files]
    pc = config.photo
    obs = read_observations(Path(observations), names, gcps) if gcps and observations else []
    focal, focal_src, positions, positions_src, where = camera_and_positions(
        files, config, gps=gps, crs=crs, need_crs=bool(gcps))
    if gcps and not obs and pc.detect_targets and not positions:
        hint = "give --crs (the ground control's CRS) for the images' EXIF GPS" \
            if positions_src else "add a gps.csv beside the image folder (image, x, y, z)"
        raise InputError(f"{folder}: ground control without gcp_observations.csv beside the "
                         "GCP file: the targets found in the images are told apart by the "
                         f"image GPS, and there is none to use; {hint}, or give the "
                         "observations")
    recs, pairing, seconds = _sparse_models(pycolmap, files, pc, focal=focal,
                                            positions=positions, masks=masks, work=work)
    if not recs:
        raise InputError(f"{folder}: no two images could be matched; the images need "
                         "overlap (75 % forward, 60 % side) and texture")
    rec = max(recs.values(), key=lambda r: r.num_reg_images())
    cams = model_cameras(rec)
    registered = len(cams)
    if registered < max(2, 0.5 * len(files)):
        raise InputError(f"{folder}: only {registered} of {len(files)} images registered; "
                         "the survey needs more overlap or texture (or split it where it "
                         "breaks)")
    # georeferencing
    info = {"registered": registered, "images": len(files), "pairing": pairing,
            "seconds": {k: round(v, 1) for k, v in seconds.items()},
            "points3D": int(rec.num_points3D()), "focal_px": float(next(iter(cams.values())).fx),
            "focal_from": focal_src if focal else "self-calibrated",
            "focal_refined": bool(pc.refine_focal or not focal),
            "positions_from": positions_src,
            "crs": where.to_string() if where is not None and not isinstance(where, str)
            else where}
    if gcps and not obs and pc.detect_targets:
        obs = _found_targets(cams, files, gcps, positions, pc, info)
    tri = _triangulated(cams, obs)
    src, dst = _control(cams, tri, gcps, positions, info, folder)
    s, R, t = similarity(src, dst)
    res = dst - (s * src @ R.T + t)
    info["georef_rmse_m"] = float(np.sqrt(np.mean(np.sum(res ** 2, axis=1))))
    info["scale"] = float(s)
    if len(tri) >= 3 and pc.gcp_bundle:
        world = adjust_on_gcps(pycolmap, rec, obs, {n: gcps[n] for n in tri}, (s, R, t),
                                refine=bool(pc.refine_focal or not focal), info=info)
    else:
        world = {n: c.with_pose(c.R @ R.T, s * R @ c.C + t) for n, c in cams.items()}
    out = [world[f.name] for f in files if f.name in world]
    info["unregistered"] = [f.name for f in files if f.name not in cams]
    return out, info


def _control(cams, tri, gcps, positions, info, folder):
    """The model's points and their world positions the model is placed by: the ground
    control triangulated in the model (three or more), else the images' GPS."""
    if len(tri) >= 3:
        info["georeferenced_by"] = f"{len(tri)} ground control points"
        return np.array(list(tri.values())), np.array([gcps[n] for n in tri])
    common = [n for n in cams if n in positions]
    if len(common) < 3:
        raise InputError(f"{folder}: the model cannot be placed in the world: give three "
                         "or more ground control points seen in two images each "
                         "(--gcp, with gcp_observations.csv or targets found in the "
                         "images) or image GPS (EXIF or gps.csv)")
    info["georeferenced_by"] = f"GPS of {len(common)} images"
    return np.array([cams[n].C for n in common]), np.array([positions[n] for n in common])


def _sparse_models(pycolmap, files, pc, *, focal, positions, masks, work):
    """pycolmap's SIFT features, matching (exhaustive up to ``pc.max_exhaustive`` images,
    else sequential, and spatial with GPS priors) and incremental mapping of ``files``, in
    a scratch folder: (the models, the pairing, seconds per stage)."""
    folder = files[0].parent
    names = [f.name for f in files]
    with tempfile.TemporaryDirectory(dir=work) as tmp:
        tmp = Path(tmp)
        db = tmp / "database.db"
        reader = _reader_options(pycolmap, files[0], focal, refine_focal=pc.refine_focal)
        if masks is not None and any(m is not None for m in masks):
            write_masks(tmp / "masks", names, masks)
            reader.mask_path = str(tmp / "masks")
        tick = time.perf_counter()
        ext = pycolmap.FeatureExtractionOptions()
        ext.num_threads = 2
        ext.use_gpu = False
        ext.sift.max_num_features = 8192
        pycolmap.extract_features(db, folder, image_names=names,
                                  camera_mode=pycolmap.CameraMode.SINGLE,
                                  reader_options=reader, extraction_options=ext,
                                  device=pycolmap.Device.cpu)
        seconds = {"features": time.perf_counter() - tick}
        tick = time.perf_counter()
        if positions:
            _write_priors(pycolmap, db, positions)
        pairing = _match(pycolmap, db, len(files), pc.max_exhaustive, gps=bool(positions))
        seconds["matching"] = time.perf_counter() - tick
        tick = time.perf_counter()
        opts = pycolmap.IncrementalPipelineOptions()
        opts.num_threads = 2
        opts.random_seed = 0
        opts.multiple_models = False
        if focal and not pc.refine_focal:
            opts.ba_refine_focal_length = False
            opts.ba_refine_principal_point = False
            opts.ba_refine_extra_params = False
        (tmp / "sparse").mkdir()
        recs = pycolmap.incremental_mapping(db, folder, tmp / "sparse", opts)
        seconds["mapping"] = time.perf_counter() - tick
    return recs, pairing, seconds


def _reader_options(pycolmap, first_file, focal, *, refine_focal: bool):
    """The camera model: a pinhole of the known focal length, or a simple radial one
    (self-calibrated, or refined from the known focal length)."""
    reader = pycolmap.ImageReaderOptions()
    first = _size(first_file)
    if focal and not refine_focal:
        reader.camera_model = "PINHOLE"
        reader.camera_params = f"{focal},{focal},{first[0] / 2},{first[1] / 2}"
    else:
        reader.camera_model = "SIMPLE_RADIAL"
        if focal:
            reader.camera_params = f"{focal},{first[0] / 2},{first[1] / 2},0"
    return reader


def _match(pycolmap, db, n_images: int, max_exhaustive: int, *, gps: bool) -> str:
    """Match the features in ``db``; returns how the pairs were chosen."""
    match = pycolmap.FeatureMatchingOptions()
    match.num_threads = 2
    match.use_gpu = False
    if n_images <= max_exhaustive:
        pycolmap.match_exhaustive(db, matching_options=match, device=pycolmap.Device.cpu)
        return "exhaustive"
    seq = pycolmap.SequentialPairingOptions()
    seq.overlap = 10
    pycolmap.match_sequential(db, matching_options=match, pairing_options=seq,
                              device=pycolmap.Device.cpu)
    if not gps:
        return "sequential"
    sp = pycolmap.SpatialPairingOptions()
    sp.max_num_neighbors = 20
    pycolmap.match_spatial(db, matching_options=match, pairing_options=sp,
                           device=pycolmap.Device.cpu)
    return "sequential + spatial (GPS)"


def model_cameras(rec, offset=(0.0, 0.0, 0.0)):
    """:class:`Camera` by image name of a pycolmap model's registered images, their
    centres shifted by ``offset``."""
    cams = {}
    for im in rec.images.values():
        if not im.has_pose:
            continue
        cfw = im.cam_from_world() if callable(im.cam_from_world) else im.cam_from_world
        R = cfw.rotation.matrix()
        C = -R.T @ np.asarray(cfw.translation) + np.asarray(offset, float)
        cam = rec.cameras[im.camera_id]
        p = np.asarray(cam.params)
        if cam.model_name == "PINHOLE":
            fx, fy, cx, cy, k1 = p[0], p[1], p[2], p[3], 0.0
        else:  # SIMPLE_RADIAL: f, cx, cy, k
            fx = fy = p[0]
            cx, cy, k1 = p[1], p[2], p[3]
        cams[im.name] = Camera(cam.width, cam.height, fx, fy, cx, cy, R, C, k1, 0.0, im.name)
    return cams


def adjust_on_gcps(pycolmap, rec, obs, gcps, sim, *, refine: bool, info: dict):
    """Cameras in the world (by image name) from a bundle adjustment of the model, placed
    by the similarity ``sim`` (s, R, t), with the ground control as fixed points observed
    in the images (``obs``: image, name, u, v): a similarity moves the model as a whole,
    the fixed GCPs also hold it where it has drifted out of shape between them (a long
    survey). The observations must be sound: the adjustment pulls the model onto a wrong
    one (found targets are checked, :func:`roadmetry.photo.targets.consistent_point`; clicked
    ones are taken as they are). Computed about the GCPs' mean (the
    world's large coordinates out of the solver); the GCP points are removed from the
    model after. ``info`` gets the GCPs' residual (triangulated from the adjusted
    cameras) and how the solver ended."""
    s, R, t = sim
    origin = np.mean(list(gcps.values()), axis=0)
    rec.transform(pycolmap.Sim3d(float(s), pycolmap.Rotation3d(np.asarray(R, float)),
                                 np.asarray(t, float) - origin))
    images = {im.name: im for im in rec.images.values() if im.has_pose}
    added = []
    for name, xyz in gcps.items():
        seen = [(images[i], u, v) for i, n, u, v in obs if n == name and i in images]
        if len(seen) < 2:
            continue
        pid = rec.add_point3D(np.asarray(xyz, float) - origin, pycolmap.Track())
        for im, u, v in seen:
            im.points2D.append(pycolmap.Point2D(np.array([u, v], float)))  # in place
            rec.add_observation(pid, pycolmap.TrackElement(im.image_id,
                                                           im.num_points2D() - 1))
        added.append(pid)
    config = pycolmap.BundleAdjustmentConfig()
    for im in images.values():
        config.add_image(im.image_id)
    for pid in added:
        config.add_constant_point(pid)
    opts = pycolmap.BundleAdjustmentOptions()
    opts.print_summary = False
    opts.refine_focal_length = opts.refine_extra_params = refine
    opts.refine_principal_point = False
    opts.ceres.solver_options.num_threads = 2
    summary = pycolmap.create_default_bundle_adjuster(opts, config, rec).solve()
    for pid in added:
        rec.delete_point3D(pid)
    world = model_cameras(rec, origin)
    tri = {n: X for n, X in _triangulated(world, obs).items() if n in gcps}
    res = np.array([tri[n] - gcps[n] for n in tri])
    info["gcp_bundle"] = {"points": len(added),
                          "gcp_rmse_m": float(np.sqrt(np.mean(np.sum(res ** 2, axis=1)))),
                          "residuals": int(summary.num_residuals),
                          "termination": str(summary.termination_type).split(".")[-1]}
    return world


def level_on_gps(cams, xyz):
    """(s, R, t) placing a model of nadir images roughly on their GPS positions ``xyz``:
    levelled so that the cameras' mean optical axis points down, then turned, scaled and
    shifted in plan onto the GPS (a 2D similarity) and lifted to its mean height. Metres
    of GPS noise over a short survey make a full 3D fit tilt by tens of degrees and
    scale by tens of percent; the plan fit over the strips' width does not."""
    down = np.mean([c.R[2] for c in cams], axis=0)
    down /= np.linalg.norm(down)
    Rl = Rotation.align_vectors([[0.0, 0.0, -1.0]], [down])[0].as_matrix()
    C = np.array([c.C for c in cams]) @ Rl.T
    g = np.asarray(xyz, float)
    s2, R2, t2 = umeyama(C[:, :2], g[:, :2], scale=True)
    R = np.eye(3)
    R[:2, :2] = R2
    R = R @ Rl
    t = np.r_[t2, np.mean(g[:, 2]) - s2 * np.mean(C[:, 2])]
    return float(s2), R, t


def _found_targets(cams, files, gcps, positions, pc, info):
    """Observations of the ground control found in the images
    (:func:`roadmetry.photo.targets.observe`) through the model placed on the images'
    GPS; none without GPS (nothing then tells which target is which)."""
    common = [n for n in cams if n in positions]
    if len(common) < 3:
        info["targets"] = "not searched: no image GPS to tell the targets apart"
        return []
    s, R, t = level_on_gps([cams[n] for n in common], [positions[n] for n in common])
    order = [f for f in files if f.name in cams]
    rough = [cams[f.name].with_pose(cams[f.name].R @ R.T, s * R @ cams[f.name].C + t)
             for f in order]
    found, _ = observe(rough, [grey(read_image(f)) for f in order], gcps,
                       size_m=pc.target_size_m, search_m=pc.target_search_m)
    info["targets"] = f"{len({n for _, n, _, _ in found})} of {len(gcps)} found in the " \
        f"images ({len(found)} observations)"
    return found


def _size(path):
    from PIL import Image

    with Image.open(path) as im:
        return im.size


def _write_priors(pycolmap, db_path, positions):
    db = pycolmap.Database.open(str(db_path))
    try:
        db.clear_pose_priors()  # pycolmap's own, from the EXIF GPS: ours, in the survey's CRS
        for image in db.read_all_images():
            xyz = positions.get(image.name)
            if xyz is None:
                continue
            prior = pycolmap.PosePrior()
            prior.position = np.asarray(xyz, float)
            prior.coordinate_system = pycolmap.PosePriorCoordinateSystem.CARTESIAN
            prior.corr_data_id = image.data_id
            db.write_pose_prior(prior)
    finally:
        db.close()
