# SPDX-License-Identifier: BSD-3-Clause
"""Vehicles masked in drone images (the drone study's YOLOv8 step), behind one interface.

A masker is a callable ``(name, image) -> mask or None``: ``image`` H x W x 3 RGB uint8,
the mask H x W bool, True where a vehicle is (its pixels give no height and no SfM
feature). Two makers:

- :class:`FolderMasks`: the user's masks, one PNG per image named as the image (non-zero:
  masked);
- :class:`YoloMasks`: an ultralytics YOLO model file (``--detector yolo:MODEL.pt``): the
  boxes a detection (or segmentation) model finds of the classes in
  ``photo.detector_classes`` above ``photo.detector_confidence``, grown by
  ``photo.detector_margin_px`` (a vehicle's edge and the blur around it). COCO models
  (``yolov8n.pt``: car, truck, bus, motorcycle, bicycle) and the models of
  ``roadmetry train-detector`` (one class, ``vehicle``) both fit.

Whatever masks, fusion drops what stands outside the sweep's band or disagrees across
views (the geometric fallback, always on); masked pixels are filled from the overlapping
views that see the pavement there (the drone study's Fig. 4).

:func:`mask_scores` compares a masker with a rendered survey's truth masks.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.ndimage import binary_dilation, label

from roadmetry.errors import ConfigError, InputError


class FolderMasks:
    """The user's masks: ``folder/<image name>.png`` or ``folder/<image stem>.png``."""

    def __init__(self, folder: Path):
        folder = Path(folder)
        if not folder.is_dir():
            raise InputError(f"{folder}: not a folder; give the folder of mask PNGs (one per "
                             "image, named as the image)")
        self.folder = folder

    def __call__(self, name: str, image: np.ndarray) -> np.ndarray | None:
        from PIL import Image

        for p in (self.folder / f"{name}.png", self.folder / f"{Path(name).stem}.png"):
            if p.exists():
                with Image.open(p) as im:
                    m = np.asarray(im.convert("L")) > 0
                if m.shape != image.shape[:2]:
                    raise InputError(f"{p}: mask is {m.shape[1]} x {m.shape[0]} px, its image "
                                     f"{image.shape[1]} x {image.shape[0]}; masks must match "
                                     "their images")
                return m
        return None


def load_yolo(path: Path):
    """An ultralytics model from ``path``, refused in one line if it is not a detector."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such model file; give an ultralytics YOLO .pt (e.g. "
                         "yolov8n.pt, or detector.pt from roadmetry train-detector)")
    try:
        from ultralytics import YOLO
    except ImportError:
        raise ConfigError("--detector yolo: needs ultralytics; pip install "
                          "'roadmetry[detect]'") from None
    try:
        model = YOLO(str(path))
    except Exception as e:  # ultralytics raises TypeError, AttributeError, pickle errors...
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise InputError(f"{path}: not an ultralytics model ({first}); give a YOLO detection "
                         "or segmentation .pt") from None
    if model.task not in ("detect", "segment"):
        raise InputError(f"{path}: a YOLO {model.task} model, not a detector; give a "
                         "detection or segmentation model (yolov8n.pt, yolov8n-seg.pt, or "
                         "one from roadmetry train-detector)")
    return model


class YoloMasks:
    """Masks from an ultralytics YOLO model (see the module docstring)."""

    def __init__(self, path: Path, *, classes, confidence: float = 0.25,
                 margin_px: int = 8, imgsz: int | None = None, device: str = "cpu"):
        self.path = Path(path)
        self.model = load_yolo(path)
        names = self.model.names
        wanted = set(classes)
        self.class_ids = sorted(int(k) for k, v in names.items() if v in wanted)
        if not self.class_ids:
            shown = ", ".join(list(names.values())[:8])
            raise InputError(f"{path}: detects none of {', '.join(classes)} (its classes: "
                             f"{shown}{', ...' if len(names) > 8 else ''}); set "
                             "photo.detector_classes to the ones to mask")
        self.confidence, self.margin_px = confidence, int(margin_px)
        trained_at = (getattr(self.model, "ckpt", None) or {}).get("train_args", {}).get("imgsz")
        self.imgsz = int(imgsz or trained_at or 640)
        self.device = device

    def _predict(self, image):
        return self.model.predict(np.ascontiguousarray(image[..., ::-1]), imgsz=self.imgsz,
                                  conf=self.confidence, classes=self.class_ids,
                                  device=self.device, verbose=False)[0]

    def __call__(self, name: str, image: np.ndarray) -> np.ndarray:
        r = self._predict(image)
        h, w = image.shape[:2]
        mask = np.zeros((h, w), bool)
        if r.boxes is not None:
            for u0, v0, u1, v1 in r.boxes.xyxy.cpu().numpy():
                mask[max(int(np.floor(v0)), 0):int(np.ceil(v1)),
                     max(int(np.floor(u0)), 0):int(np.ceil(u1))] = True
        return grow(mask, self.margin_px)


def grow(mask: np.ndarray, px: int) -> np.ndarray:
    """``mask`` dilated by a square of ``px`` pixels each side."""
    if px <= 0 or not mask.any():
        return mask
    return binary_dilation(mask, structure=np.ones((2 * px + 1, 2 * px + 1), bool))


def masker(config, *, masks: Path | None = None, detector: str | None = None):
    """The masker the job's options ask for (``None``: no masks, fusion's fallback only)."""
    if masks is not None and detector is not None:
        raise ConfigError("--masks and --detector: give one of them")
    if masks is not None:
        return FolderMasks(masks)
    if detector is None:
        return None
    kind, _, spec = detector.partition(":")
    if kind != "yolo" or not spec:
        raise ConfigError(f"--detector {detector!r}: give yolo:MODEL.pt (an ultralytics "
                          "detection or segmentation model)")
    return yolo_masks(Path(spec), config.photo)


def yolo_masks(path: Path, pc, *, classes=None, device: str | None = None) -> YoloMasks:
    """:class:`YoloMasks` with the settings of ``pc`` (the photo configuration);
    ``classes`` and ``device`` (ultralytics' name) replace its classes and device."""
    return YoloMasks(Path(path), classes=tuple(classes or pc.detector_classes),
                     confidence=pc.detector_confidence, margin_px=pc.detector_margin_px,
                     imgsz=pc.detector_imgsz,
                     device=device or ("0" if pc.device == "cuda" else "cpu"))


def mask_scores(masker, views) -> dict:
    """A masker against the truth: ``views`` yields (name, image, truth mask). Returns
    the share of true vehicle pixels masked (``vehicle_masked_pct``, all images pooled),
    of the other pixels masked (``road_masked_pct``), the vehicles seen (connected true
    regions of at least 1 % of an image) and those at least half masked
    (``vehicles_found``)."""
    hit = veh = over = rest = seen = found = 0
    for name, im, truth in views:
        m = masker(name, im)
        m = np.zeros(truth.shape, bool) if m is None else m
        hit += int((m & truth).sum())
        veh += int(truth.sum())
        over += int((m & ~truth).sum())
        rest += int((~truth).sum())
        lab, n = label(truth)
        for k in range(1, n + 1):
            region = lab == k
            if region.sum() < 0.01 * truth.size:
                continue
            seen += 1
            found += bool(m[region].mean() >= 0.5)
    return {"vehicle_masked_pct": round(100 * hit / max(veh, 1), 2),
            "road_masked_pct": round(100 * over / max(rest, 1), 2),
            "vehicles_seen": seen, "vehicles_found": found}
