# SPDX-License-Identifier: BSD-3-Clause
"""Write a simulated survey and its ground truth into a folder.

Files: ``cloud.laz`` (the survey, LAS 1.4 with GPS time and the pass as point source id;
for the car-roof LiDAR also ``trajectories/pass<k>_true.txt`` and ``_estimated.txt``, TUM,
and with ``raw_scans`` ``scans/pass<k>/NNNNNN.pcd``, one scan a revolution, with
``times.txt``, ``trajectories/pass<k>_gnss.txt``, a GNSS track of the pass, and
``trajectories/pass<k>_imu.txt``, the IMU on the sensor: t wx wy wz ax ay az),
``centreline.csv`` (the true path, x and y every 0.5 m), ``truth/rut.csv`` (per lane and
metre), ``truth/iri.csv`` (per wheel path and 100 m / 20 m segment),
``truth/depressions.gpkg`` (outlines on the map, with area, depth and volume),
``truth/surface.tif`` (the noise-free surface on a 0.25 m x 0.05 m grid in the road
frame, the same layout as a run's grids: columns along s from 0, rows across from the
left), ``truth/objects.csv`` (every obstacle: kind, station, offset, size, pass, map position),
``truth/cracks.csv`` (crack length and cracked 0.5 m cells per lane and 100 m),
``truth/truth.json`` (lanes, markings, carriageway, curbs, patches, cross slope) and
``scenario.json``. With the sensor ``images`` (presets with a flight) rendered drone
photos replace the cloud: ``images/``, ``cameras_true.csv``, ``gps.csv``, ``gcps.csv``,
``gcp_observations.csv``, ``truth/depth``, ``truth/masks`` and ``truth/boxes.csv``
(:mod:`roadmetry.simulate.imagery`).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyogrio.raw
import shapely
from pyproj import CRS

from roadmetry.errors import ConfigError
from roadmetry.export.grid import GridTiffWriter
from roadmetry.io.base import PointChunk
from roadmetry.simulate.imagery import write_images
from roadmetry.simulate.lidar import PoseError, drive
from roadmetry.simulate.objects import place
from roadmetry.simulate.presets import Scenario
from roadmetry.simulate.sensors import cover_m, drone_cloud, mobile_mapping, write_laz
from roadmetry.simulate.truth import crack_truth, depression_truth, iri_truth, rut_truth
from roadmetry.surface.grid import GridSpec, SurfaceGrid

SENSORS = ("mms", "vlp16", "drone", "images")
#: The simulated GNSS fixes' noise (m): horizontal, vertical.
GNSS_SIGMA_M = (0.02, 0.03)


def lidar_passes(scenario: Scenario, folder: Path, *, seed: int, round_trips: int = 2,
                 raw_scans: bool = False, world=None):
    """Car-roof LiDAR passes as in the car-roof study (two round trips: four passes over
    the road, out in one lane and back in the other), each with its own pose error.
    Writes the true and estimated trajectories (TUM) per pass; returns the points."""
    rng = np.random.default_rng([seed, 7])
    model = scenario.lidar
    parts, t0 = [], 0.0
    (folder / "trajectories").mkdir()
    for k in range(2 * round_trips):
        back = k % 2 == 1
        run = drive(scenario.surface, scenario.alignment, model,
                    start_m=scenario.length_m if back else 0.0,
                    end_m=0.0 if back else scenario.length_m, reverse=back,
                    pose_error=PoseError.random(rng, offset_m=scenario.pose_error_m),
                    pass_id=k + 1, seed=seed * 100 + k,
                    time_offset_s=t0, world=world)
        for name, poses in (("true", run.true_poses), ("estimated", run.estimated_poses)):
            np.savetxt(folder / "trajectories" / f"pass{k + 1}_{name}.txt",
                       np.column_stack([run.time_s, poses]), fmt="%.6f",
                       header="t x y z qx qy qz qw")
        if raw_scans:
            run.write_scans(folder / "scans" / f"pass{k + 1}")
            # an RTK GNSS fix a revolution at the sensor: 2 cm across, 3 cm in height
            fix = run.true_poses[:, :3] + np.random.default_rng([seed, 11, k]).normal(
                0, 1, (len(run.time_s), 3)) \
                * np.array([GNSS_SIGMA_M[0], GNSS_SIGMA_M[0], GNSS_SIGMA_M[1]])
            np.savetxt(folder / "trajectories" / f"pass{k + 1}_gnss.txt",
                       np.column_stack([run.time_s, fix]), fmt="%.6f", header="t x y z")
            # and the IMU on the sensor (roadmetry.simulate.lidar.ImuModel)
            np.savetxt(folder / "trajectories" / f"pass{k + 1}_imu.txt", run.imu,
                       fmt="%.6f", header="t wx wy wz ax ay az")
        parts.append(run.points)
        t0 = float(run.time_s[-1]) + 5.0  # turning round at the end
    return PointChunk.concatenate(parts)


def write_survey(scenario: Scenario, folder: Path, *, seed: int, sensor: str | None = None,
                 raw_scans: bool = False) -> dict:
    """Simulate ``scenario`` with ``sensor`` (``mms``, ``vlp16`` or ``drone``; None: the
    scenario's own) and write every file into ``folder`` (which must exist)."""
    sc = scenario
    sensor = sensor or sc.sensor
    if sensor not in SENSORS:
        raise ConfigError(f"sensor {sensor!r}: use mms, vlp16, drone or images")
    if sensor == "images" and sc.flight is None:
        raise ConfigError(f"sensor images: preset {sc.name} has no flight; use photo-street, "
                          "photo-street-short, drone-study-178 or a scenario with a flight")
    truth_dir = folder / "truth"
    truth_dir.mkdir()
    world = place(sc.obstacles, sc.surface, sc.alignment)
    images = None
    if sensor == "images":
        images = write_images(sc, folder, replace(sc.flight, seed=seed))
        points = ()
    else:
        points = _sensor_points(sc, sensor, folder, seed=seed, raw_scans=raw_scans,
                                world=world)
        crs = CRS.from_user_input(sc.crs) if sc.crs else None
        write_laz(points, folder / "cloud.laz", crs=crs,
                  offsets=(np.floor(points.x.min()), np.floor(points.y.min()), 0.0))
    s = np.arange(0.0, sc.length_m + 1e-9, 0.5)
    x, y = sc.alignment.to_world(s, np.zeros_like(s))
    np.savetxt(folder / "centreline.csv", np.column_stack([x, y]), delimiter=",",
               header="x,y", comments="", fmt="%.4f")
    deps = write_truth(sc, truth_dir, world)
    summary = _summary(sc, seed, sensor, len(points), deps)
    if images is not None:
        summary["images"] = images
    (truth_dir / "truth.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    (folder / "scenario.json").write_text(json.dumps({"preset": sc.name, "seed": seed,
                                                      "sensor": sensor}, indent=2),
                                          encoding="utf-8")
    return summary


def _sensor_points(sc: Scenario, sensor: str, folder: Path, *, seed: int, raw_scans: bool,
                   world) -> PointChunk:
    """The cloud ``sensor`` takes of the scenario (the VLP-16's passes write their
    trajectories, and with ``raw_scans`` their scans, into ``folder``)."""
    if sensor == "mms":
        return mobile_mapping(sc.surface, sc.alignment, length_m=sc.length_m,
                              spacing_m=sc.spacing_m, noise_mm=sc.noise_mm, seed=seed,
                              world=world)
    if sensor == "vlp16":
        return lidar_passes(sc, folder, seed=seed, raw_scans=raw_scans,
                            round_trips=sc.round_trips, world=world)
    return drone_cloud(sc.surface, sc.alignment, length_m=sc.length_m,
                       spacing_m=sc.spacing_m, noise_mm=sc.noise_mm, world=world,
                       yellow_centre=sc.yellow_centre, seed=seed)


def write_iri_truth(sc: Scenario, path: Path) -> None:
    """The truth's IRI (:func:`roadmetry.simulate.truth.iri_truth`) per wheel path and
    100 m and 20 m segment into ``path`` (iri.csv); it depends on the scenario's surface
    alone, so a simulation's can be written again without simulating its points."""
    rows = []
    for segment in (100.0, 20.0):
        tr = iri_truth(sc.surface, length_m=sc.length_m, segment_m=segment)
        for (lane, offset), seg in tr["paths"].items():
            for a, b, v, i in zip(seg.start_m, seg.end_m, seg.valid_m, seg.iri_m_per_km):
                rows.append((segment, lane, offset, a, b, v, i))
    np.savetxt(path, np.array(rows), delimiter=",", comments="", fmt="%.4f",
               header="segment_m,lane,offset_m,start_m,end_m,valid_m,iri_m_per_km")


def write_truth(sc: Scenario, truth_dir: Path, world) -> list[dict]:
    """The scenario's truth into ``truth_dir``: surface.tif, rut.csv, iri.csv,
    depressions.gpkg, objects.csv and cracks.csv (those it has); returns the
    depressions' truth."""
    write_surface_truth(sc, truth_dir / "surface.tif")
    ruts = rut_truth(sc.surface, length_m=sc.length_m)
    np.savetxt(truth_dir / "rut.csv", np.column_stack(list(ruts.values())), delimiter=",",
               header=",".join(ruts), comments="", fmt="%.4f")
    write_iri_truth(sc, truth_dir / "iri.csv")
    deps = depression_truth(sc.surface)
    if deps:
        _write_depressions(sc, deps, truth_dir / "depressions.gpkg")
    if sc.obstacles:
        cols = ["kind", "s_m", "t_m", "length_m", "width_m", "height_m", "shape", "pass_id",
                "x", "y", "z_base"]
        with open(truth_dir / "objects.csv", "w", encoding="utf-8") as fh:
            fh.write(",".join(cols) + "\n")
            for ob, row in zip(sc.obstacles, world):
                fh.write(f"{ob.kind},{ob.s_m:.3f},{ob.t_m:.3f},{ob.length_m:.3f},"
                         f"{ob.width_m:.3f},{ob.height_m:.3f},{ob.shape},{ob.pass_id},"
                         f"{row[2]:.3f},{row[3]:.3f},{row[4]:.3f}\n")
    if sc.surface.cracks:
        cracks = crack_truth(sc.surface, length_m=sc.length_m)
        with open(truth_dir / "cracks.csv", "w", encoding="utf-8") as fh:
            fh.write("lane,start_m,end_m,crack_length_m,cracked_cells_pct\n")
            for c in cracks:
                fh.write(f"{c['lane']},{c['start_m']:.1f},{c['end_m']:.1f},"
                         f"{c['crack_length_m']:.3f},{c['cracked_cells_pct']:.3f}\n")
    return deps


def _write_depressions(sc: Scenario, deps: list[dict], path: Path) -> None:
    geoms = []
    for d in deps:
        ring = np.asarray(d["polygon"].exterior.coords)
        wx, wy = sc.alignment.to_world(ring[:, 0], ring[:, 1])
        geoms.append(shapely.to_wkb(shapely.Polygon(np.column_stack([wx, wy]))))
    fields = {"area_m2": np.array([d["area_m2"] for d in deps]),
              "max_depth_mm": np.array([d["max_depth_mm"] for d in deps]),
              "volume_m3": np.array([d["volume_m3"] for d in deps]),
              "kind": np.array([dep.kind for dep in sc.surface.depressions], dtype=object)}
    pyogrio.raw.write(path, np.array(geoms, dtype=object), field_data=list(fields.values()),
                      fields=list(fields), driver="GPKG", geometry_type="Polygon", crs=sc.crs)


def _summary(sc: Scenario, seed: int, sensor: str, n_points: int, deps) -> dict:
    surf = sc.surface
    return {"preset": sc.name, "seed": seed, "sensor": sensor, "points": n_points,
            "length_m": sc.length_m, "lanes": [list(lane) for lane in surf.lanes],
            "markings_m": list(surf.lane_edges_m),
            "marking_mm": surf.marking_mm,
            "carriageway_m": list(surf.carriageway_m) if surf.roadside else None,
            "curb_mm": surf.curb_mm if surf.roadside else 0.0,
            "sidewalk_m": surf.sidewalk_m if surf.roadside else 0.0,
            "patches": [vars(p) for p in surf.patches],
            "obstacles": {k: sum(ob.kind == k for ob in sc.obstacles)
                          for k in sorted({ob.kind for ob in sc.obstacles})},
            "cross_slope_pct": surf.cross_slope_pct,
            "spacing_m": sc.spacing_m, "noise_mm": sc.noise_mm, "crs": sc.crs,
            "depressions": [{k: v for k, v in d.items() if k != "polygon"} for d in deps]}


def write_surface_truth(scenario: Scenario, path: Path, *, cell_s_m: float = 0.25,
                        cell_t_m: float = 0.05) -> None:
    """The noise-free surface sampled at cell centres (band ``z_m``), road frame."""
    lo, hi = cover_m(scenario.surface, None, beyond_m=1.0)
    half = max(abs(lo), abs(hi))
    spec = GridSpec.for_road(0.0, scenario.length_m, half, cell_s_m=cell_s_m,
                             cell_t_m=cell_t_m)
    s = spec.s0_m + (np.arange(spec.n_s) + 0.5) * cell_s_m
    t = spec.t0_m + (np.arange(spec.n_t) + 0.5) * cell_t_m
    with GridTiffWriter(path, spec, ("z_m",)) as w:
        step = max(1, int(4_000_000 // max(1, spec.n_t)))
        for i0 in range(0, spec.n_s, step):
            sub = spec.columns(i0, min(spec.n_s, i0 + step))
            ss = s[i0:i0 + step]
            z = scenario.surface.height(np.repeat(ss, spec.n_t), np.tile(t, len(ss)))
            w.write(SurfaceGrid(sub, {"z_m": z.reshape(len(ss), spec.n_t)}))
