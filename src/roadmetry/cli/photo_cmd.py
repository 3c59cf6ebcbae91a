# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry photo`` (drone images to a dense cloud) and ``roadmetry plan-flight``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from roadmetry.cli.options import (
    ConfigFile,
    Crs,
    Detector,
    Masks,
    Overwrite,
    Scheduler,
    Set,
    Workers,
    build_config,
    reported_errors,
)


def photo(images: Annotated[Path, typer.Argument(help="folder of the survey's images (.jpg, "
                                                 ".png, .tif)", show_default=False)],
          output: Annotated[Path, typer.Option("--output", "-o", help="output folder")],
          poses: Annotated[Optional[Path], typer.Option(
              "--poses", help="camera poses and intrinsics (cameras.csv, COLMAP convention); "
              "without it the poses come from SfM (pycolmap)", show_default=False)] = None,
          gcp: Annotated[Optional[Path], typer.Option(
              "--gcp", help="ground control: CSV name, x, y, z (with gcp_observations.csv "
              "beside it, or the targets are found in the images)", show_default=False)] = None,
          masks: Masks = None, detector: Detector = None,
          focal_px: Annotated[Optional[float], typer.Option(
              "--focal-px", help="SfM: the camera's calibrated focal length in pixels, held "
              "fixed (default: the EXIF's; nadir strips leave the focal length and the "
              "heights ambiguous)",
              show_default=False)] = None,
          resolution_cm: Annotated[Optional[float], typer.Option(
              "--resolution-cm", help="cloud resolution, cm (default 1.5)",
              show_default=False)] = None,
          depth_scale: Annotated[Optional[int], typer.Option(
              "--depth-scale", min=1, max=8, help="depth maps on the images shrunk this many "
              "times each way (default 1; 2: about 4x faster, depth pixels of twice the GSD)",
              show_default=False)] = None,
          device: Annotated[Optional[str], typer.Option(
              "--device", help="where the depth maps are computed: cpu (numba) or cuda "
              "(torch on the GPU; pip install 'roadmetry[gpu]')", show_default=False)] = None,
          crs: Crs = None, config: ConfigFile = None, set_: Set = None,
          overwrite: Overwrite = False, workers: Workers = None,
          scheduler: Scheduler = None):
    """Drone images to a dense, metric, vehicle-free road cloud: plane-sweep stereo over
    road-parallel surfaces per image, fused across views.

    Writes OUTPUT/cloud.laz, cameras.csv, path.csv, quality.csv, photo_summary.json and
    config.yaml; then `roadmetry run OUTPUT/cloud.laz --path OUTPUT/path.csv -o RUN`.

    Example: roadmetry photo flight/images --poses flight/cameras.csv --gcp gcps.csv -o out/photo
    """
    from rich.console import Console
    from rich.progress import Progress

    from roadmetry.photo.job import run_photo

    with reported_errors():
        cfg = build_config(config, set_, **{
            "photo.resolution_m": None if resolution_cm is None else resolution_cm / 100.0,
            "photo.focal_px": focal_px, "photo.device": device,
            "photo.depth_scale": depth_scale, "run.workers": workers,
            "run.scheduler": scheduler})
        with Progress(transient=True) as bar:
            task = bar.add_task("depth maps", total=None)
            summary = run_photo(images, output, cfg, poses=poses, gcps=gcp, masks=masks,
                                detector=detector, crs=crs, overwrite=overwrite,
                                progress=lambda i, n: bar.update(task, completed=i, total=n))
    Console().print(f"{summary['images']} images -> {summary['points']:,} points "
                    f"({summary['points_per_cm2']:.2f} per cm2, GSD "
                    f"{summary['gsd_mm_median']:.1f} mm, forward overlap "
                    f"{summary['forward_overlap']:.0%}) -> {output}")


def plan_flight(sensor_mm: Annotated[tuple[float, float], typer.Option(
                    "--sensor-mm", help="sensor width and height, mm")],
                image_px: Annotated[tuple[int, int], typer.Option(
                    "--image-px", help="image width and height, pixels")],
                focal_mm: Annotated[float, typer.Option("--focal-mm", help="focal length, mm "
                                                        "(the real one, not 35 mm equivalent)")],
                gsd_mm: Annotated[Optional[float], typer.Option(
                    "--gsd-mm", help="ground sampling distance wanted, mm per pixel",
                    show_default=False)] = None,
                height_m: Annotated[Optional[float], typer.Option(
                    "--height-m", help="or the height above the pavement, m",
                    show_default=False)] = None,
                overlap: Annotated[float, typer.Option("--overlap", help="forward overlap, "
                                                       "%")] = 75.0,
                sidelap: Annotated[float, typer.Option("--sidelap", help="side overlap, "
                                                       "%")] = 60.0,
                road_width_m: Annotated[float, typer.Option("--road-width-m",
                                                            help="width to cover, m")] = 7.0,
                speed_m_s: Annotated[float, typer.Option("--speed-m-s",
                                                         help="flight speed, m/s")] = 2.0,
                long_side: Annotated[str, typer.Option(
                    "--long-side", help="image's long side across or along the road")]
                = "across",
                check: Annotated[Optional[Path], typer.Option(
                    "--check", help="also check a flown survey: its cameras.csv",
                    show_default=False)] = None,
                ground_z_m: Annotated[Optional[float], typer.Option(
                    "--ground-z-m", help="with --check: the pavement's height (default: "
                    "camera height less --height-m or the planned height)",
                    show_default=False)] = None):
    """Plan a drone flight over a road (the SfM study's eqs. 1-2): height for a GSD,
    footprint, trigger spacing and interval, strips, images and minutes per km.

    Example: roadmetry plan-flight --sensor-mm 13.2 8.8 --image-px 5472 3648 --focal-mm 8.8
    --gsd-mm 4 --overlap 75 --sidelap 75 --road-width-m 12
    """
    from rich.console import Console
    from rich.table import Table

    from roadmetry.photo.flight import check_survey
    from roadmetry.photo.flight import plan_flight as plan

    with reported_errors():
        p = plan(sensor_mm=sensor_mm, image_px=image_px, focal_mm=focal_mm, gsd=gsd_mm,
                 height_m=height_m, overlap=overlap / 100.0, sidelap=sidelap / 100.0,
                 road_width_m=road_width_m, speed_m_s=speed_m_s, long_side=long_side)
        checked = None
        if check is not None:
            import numpy as np

            from roadmetry.photo.camera import read_cameras
            from roadmetry.photo.job import strips_of

            cams = read_cameras(check)
            z = ground_z_m if ground_z_m is not None else \
                float(np.median([c.C[2] for c in cams])) - p.height_m
            checked = check_survey(cams, z, strips=strips_of(cams))
    table = Table(title="flight plan")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for label, v in (("height above the pavement, m", f"{p.height_m:.2f}"),
                     ("GSD, mm/px", f"{p.gsd_mm:.2f}"),
                     ("footprint across x along, m",
                      f"{p.footprint_across_m:.2f} x {p.footprint_along_m:.2f}"),
                     ("exposure spacing, m", f"{p.spacing_m:.2f}"),
                     ("trigger interval, s", f"{p.interval_s:.2f}"),
                     ("strips", str(p.strips)), ("strip spacing, m", f"{p.strip_spacing_m:.2f}"),
                     ("images per km", f"{p.images_per_km:,}"),
                     ("minutes per km", f"{p.minutes_per_km:.1f}")):
        table.add_row(label, v)
    Console().print(table)
    if checked:
        t = Table(title=f"survey check: {check}")
        t.add_column("quantity")
        t.add_column("value", justify="right")
        for k, v in checked.items():
            t.add_row(k, f"{v:.3f}" if isinstance(v, float) else str(v))
        Console().print(t)


def train_detector(
        surveys: Annotated[Optional[list[Path]], typer.Argument(
            help="rendered surveys (roadmetry simulate output folders with images/ and "
            "truth/boxes.csv)", show_default=False)] = None,
        output: Annotated[Path, typer.Option("--output", "-o", help="output folder")] = ...,
        val: Annotated[Optional[list[Path]], typer.Option(
            "--val", help="rendered survey(s) to validate on (default: the last fifth of "
            "each survey's images)", show_default=False)] = None,
        data: Annotated[Optional[Path], typer.Option(
            "--data", help="or a YOLO dataset's data.yaml (your own labelled images)",
            show_default=False)] = None,
        model: Annotated[str, typer.Option(
            "--model", help="ultralytics model configuration to train from scratch, or "
            "weights (.pt) to fine-tune")] = "yolov8n.yaml",
        epochs: Annotated[int, typer.Option("--epochs", min=1)] = 100,
        imgsz: Annotated[int, typer.Option("--imgsz", min=32, help="training image size, "
                                           "px")] = 640,
        batch: Annotated[int, typer.Option("--batch", min=1)] = 16,
        seed: Annotated[int, typer.Option("--seed")] = 0,
        device: Annotated[str, typer.Option("--device", help="cpu, or a CUDA device (0)")]
        = "cpu",
        overwrite: Overwrite = False):
    """Train a YOLOv8 vehicle detector from scratch on rendered drone surveys, for
    `roadmetry photo --detector yolo:OUTPUT/detector.pt`.

    Good for masking the simulator's vehicles, not real ones: for real photographs use a
    model trained on real images (e.g. COCO's yolov8n.pt) or fine-tune one with --model
    and --data.

    Writes OUTPUT/detector.pt, results.csv, training.json and train_config.yaml.

    Example: roadmetry train-detector sim-a sim-b --val sim-c -o out/detector --epochs 60
    """
    from rich.console import Console

    from roadmetry.photo.train import train_detector as train

    with reported_errors():
        summary = train(list(surveys or ()), output, val=list(val or ()) or None, data=data,
                        model=model, epochs=epochs, imgsz=imgsz, batch=batch, seed=seed,
                        device=device, overwrite=overwrite)
    v = summary["validation"]
    Console().print(f"detector: precision {v['precision']:.3f}, recall {v['recall']:.3f}, "
                    f"mAP50 {v['map50']:.3f} -> {output / 'detector.pt'}")


def register(app: typer.Typer) -> None:
    app.command("photo")(photo)
    app.command("train-detector")(train_detector)
    app.command("plan-flight")(plan_flight)
