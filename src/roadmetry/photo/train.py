# SPDX-License-Identifier: BSD-3-Clause
"""``roadmetry train-detector``: a YOLOv8 vehicle detector trained from scratch on
rendered drone surveys.

No pretrained weights can be fetched on an offline machine, so the network starts from
random weights (``yolov8n.yaml``, or another ultralytics model configuration) and learns
the one class ``vehicle`` from the renderer's boxes (``truth/boxes.csv`` of
``roadmetry simulate`` surveys: parked and moving, cut at the image edge as seen).

What such a model is good for: masking the vehicles of rendered surveys (the simulator's
boxes of plain colours, their lighter tops and shadows), i.e. testing and measuring the
photo chain with a learned detector in it. What it is not: a detector for real
photographs; its vehicles never had wheels, windows, reflections or the variety of real
traffic. For real surveys use a model trained on real images (COCO's ``yolov8n.pt`` masks
car, truck, bus, motorcycle and bicycle), or fine-tune one with ``--model MODEL.pt`` on
labelled images of your own (any YOLO dataset: ``--data data.yaml``).

Writes ``detector.pt`` (the weights of the best epoch by the validation's fitness),
``results.csv`` (ultralytics' losses and metrics per epoch), ``training.json`` (data,
settings, seconds, the final validation's precision, recall, mAP50 and mAP50-95, and, for
rendered validation surveys, the pixel masking scores of
:func:`roadmetry.photo.detect.mask_scores`) and ``train_config.yaml``.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import yaml

from roadmetry.config import RoadmetryConfig
from roadmetry.errors import ConfigError, InputError
from roadmetry.export import atomic_dir, check_output
from roadmetry.photo.detect import mask_scores, yolo_masks

CLASS = "vehicle"


def survey_boxes(survey: Path) -> tuple[list[Path], dict[str, list[tuple]]]:
    """The images of a rendered survey and its true vehicle boxes (image stem ->
    [(u0, v0, u1, v1), ...], pixels, u1/v1 exclusive)."""
    survey = Path(survey)
    images = sorted((survey / "images").glob("*.png"))
    table = survey / "truth" / "boxes.csv"
    if not images or not table.exists():
        raise InputError(f"{survey}: not a rendered survey (images/ and truth/boxes.csv); "
                         "make one with roadmetry simulate PRESET with an images sensor, "
                         "or give your own YOLO dataset with --data")
    boxes: dict[str, list[tuple]] = {}
    with open(table, newline="", encoding="utf-8") as f:
        for r in csv.DictReader(f):
            boxes.setdefault(r["image"], []).append(
                tuple(float(r[k]) for k in ("u0", "v0", "u1", "v1")))
    return images, boxes


def yolo_label(box, width: int, height: int) -> str:
    """One YOLO label line (class 0, centre and size as shares of the image).

    >>> yolo_label((100, 50, 300, 150), 1000, 500)
    '0 0.200000 0.200000 0.200000 0.200000'
    """
    u0, v0, u1, v1 = box
    return (f"0 {(u0 + u1) / 2 / width:.6f} {(v0 + v1) / 2 / height:.6f} "
            f"{(u1 - u0) / width:.6f} {(v1 - v0) / height:.6f}")


def _place(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def write_dataset(surveys, out: Path, *, val=None, val_share: float = 0.2) -> dict:
    """A YOLO dataset in ``out`` (images/, labels/ and data.yaml) from rendered surveys.
    Validation: the surveys ``val`` when given, else the last ``val_share`` of each
    survey's images in the order flown (a block, not every k-th image: neighbours
    overlap by 75 % and would be seen in training)."""
    from PIL import Image

    out = Path(out)
    counts = {"train": [0, 0], "val": [0, 0]}
    plan = []
    for sv in surveys:
        images, boxes = survey_boxes(sv)
        cut = len(images) if val else int(round(len(images) * (1 - val_share)))
        plan += [(p, boxes, "train" if i < cut else "val") for i, p in enumerate(images)]
    for sv in val or ():
        images, boxes = survey_boxes(sv)
        plan += [(p, boxes, "val") for p in images]
    if not any(split == "val" for *_, split in plan):
        raise InputError(f"{surveys[0]}: too few images to keep {val_share:.0%} for "
                         "validation; give a validation survey with --val")
    for split in counts:
        (out / "images" / split).mkdir(parents=True, exist_ok=True)
        (out / "labels" / split).mkdir(parents=True, exist_ok=True)
    for k, (p, boxes, split) in enumerate(plan):
        name = f"{k:05d}_{p.name}"  # unique across surveys
        with Image.open(p) as im:
            w, h = im.size
        _place(p, out / "images" / split / name)
        lines = [yolo_label(b, w, h) for b in boxes.get(p.stem, [])]
        (out / "labels" / split / f"{Path(name).stem}.txt").write_text(
            "".join(f"{line}\n" for line in lines), encoding="utf-8")
        counts[split][0] += 1
        counts[split][1] += len(lines)
    (out / "data.yaml").write_text(yaml.safe_dump(
        {"path": str(out.resolve()), "train": "images/train", "val": "images/val",
         "names": {0: CLASS}}, sort_keys=False), encoding="utf-8")
    return {"train_images": counts["train"][0], "train_boxes": counts["train"][1],
            "val_images": counts["val"][0], "val_boxes": counts["val"][1]}


def train_detector(surveys, out_dir: Path, *, val=None, data: Path | None = None,
                   model: str = "yolov8n.yaml", epochs: int = 100, imgsz: int = 640,
                   batch: int = 16, seed: int = 0, device: str = "cpu", patience: int = 50,
                   overwrite: bool = False) -> dict:
    """Train a detector into ``out_dir`` (see the module docstring). ``surveys``: rendered
    surveys (or ``data``: an existing YOLO data.yaml); ``model``: an ultralytics model
    configuration (from scratch) or a .pt to start from."""
    out_dir = check_output(out_dir, overwrite=overwrite, inputs=[*surveys, *(val or ())])
    try:
        from ultralytics import YOLO
    except ImportError:
        raise ConfigError("train-detector needs ultralytics; pip install "
                          "'roadmetry[detect]'") from None
    if not surveys and data is None:
        raise ConfigError("train-detector: give rendered surveys, or --data data.yaml")
    start = Path(model)
    if start.suffix == ".pt" and not start.is_file():
        raise InputError(f"{model}: no such weights file; give a .pt to start from, or a "
                         "model configuration such as yolov8n.yaml to train from scratch")
    if start.suffix not in (".pt", ".yaml"):
        raise ConfigError(f"--model {model}: give a model configuration (yolov8n.yaml) or "
                          "weights (.pt)")
    if data is not None and not Path(data).is_file():
        raise InputError(f"{data}: no such dataset file; give a YOLO data.yaml")
    t0 = time.perf_counter()
    settings = {"surveys": [str(s) for s in surveys], "val": [str(s) for s in val or ()],
                "data": str(data) if data else None, "model": model, "epochs": epochs,
                "imgsz": imgsz, "batch": batch, "seed": seed, "device": device,
                "patience": patience, "pretrained": start.suffix == ".pt"}
    with atomic_dir(out_dir, overwrite=overwrite) as tmp:
        info = {}
        if data is None:
            info = write_dataset(surveys, tmp / "dataset", val=val)
            data = tmp / "dataset" / "data.yaml"
        # absolute: ultralytics puts a relative project under ./runs/detect/ instead
        runs = (tmp / "runs").resolve()
        net = YOLO(str(start) if start.suffix == ".pt" else model)
        metrics = net.train(data=str(data), epochs=epochs, imgsz=imgsz, batch=batch, seed=seed,
                            deterministic=True, workers=0, device=device,
                            pretrained=start.suffix == ".pt", plots=False, amp=False,
                            patience=patience, flipud=0.5, verbose=False,
                            project=str(runs), name="train", exist_ok=True)
        run = runs / "train"
        best = run / "weights" / "best.pt"
        if not best.exists():
            raise InputError(f"{data}: training wrote no weights; check the dataset's images "
                             "and labels")
        shutil.copy2(best, tmp / "detector.pt")
        if (run / "results.csv").exists():
            shutil.copy2(run / "results.csv", tmp / "results.csv")
        # the trainer's last validation is of the best weights, the ones kept
        p, r, map50, map5095 = (float(v) for v in metrics.box.mean_results())
        summary = {"settings": settings, "dataset": info,
                   "validation": {"precision": round(p, 4), "recall": round(r, 4),
                                  "map50": round(map50, 4), "map50_95": round(map5095, 4)}}
        if val and surveys:
            masker = yolo_masks(tmp / "detector.pt", RoadmetryConfig().photo, classes=(CLASS,),
                                device=device)
            summary["masking"] = survey_mask_scores(masker, val)
        shutil.rmtree(runs, ignore_errors=True)
        if info:
            shutil.rmtree(tmp / "dataset", ignore_errors=True)  # links to the surveys' images
        summary["seconds"] = round(time.perf_counter() - t0, 1)
        (tmp / "training.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
        (tmp / "train_config.yaml").write_text(yaml.safe_dump(settings, sort_keys=False),
                                               encoding="utf-8")
    return summary


def survey_mask_scores(masker, surveys) -> dict:
    """:func:`roadmetry.photo.detect.mask_scores` over rendered surveys' images."""
    from PIL import Image


    def views():
        for sv in surveys:
            for p in sorted((Path(sv) / "images").glob("*.png")):
                with Image.open(p) as im, \
                        Image.open(Path(sv) / "truth" / "masks" / p.name) as truth:
                    yield p.name, np.asarray(im.convert("RGB")), \
                        np.asarray(truth.convert("L")) > 0

    return mask_scores(masker, views())
