# SPDX-License-Identifier: BSD-3-Clause
"""A drone survey's inputs: its images and its ground control."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from roadmetry.errors import InputError

#: What a survey's images are named (case aside).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff")


def list_images(folder: Path) -> list[Path]:
    """The survey's images in a folder, by name; at least two."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder; give the folder of the survey's images")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if len(files) < 2:
        raise InputError(f"{folder}: {len(files)} image(s) (.png, .jpg, .tif); a survey needs "
                         "at least two overlapping images")
    return files


def read_image(path: Path) -> np.ndarray:
    """An image as an (h, w, 3) RGB array."""
    from PIL import Image, UnidentifiedImageError  # the [photo] extra

    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("RGB"))
    except (OSError, UnidentifiedImageError) as e:
        raise InputError(f"{path}: cannot read the image ({e}); replace or remove it") \
            from None


def read_gcps(path: Path) -> dict[str, np.ndarray]:
    """Ground control points: CSV with name, x, y, z (m, the survey's CRS)."""
    path = Path(path)
    try:
        rows = list(csv.DictReader(open(path, newline="", encoding="utf-8")))
    except OSError as e:
        raise InputError(f"{path}: cannot read the ground control ({e.strerror})") from None
    need = ("name", "x", "y", "z")
    if not rows or any(k not in rows[0] for k in need):
        raise InputError(f"{path}: a GCP file needs the columns name, x, y, z")
    out = {}
    for i, r in enumerate(rows, start=2):
        try:
            out[r["name"]] = np.array([float(r["x"]), float(r["y"]), float(r["z"])])
        except ValueError:
            raise InputError(f"{path} line {i}: x, y, z must be numbers") from None
    return out


def is_image_folder(path) -> bool:
    """A folder holding images (two or more): a drone survey."""
    p = Path(path)
    if not p.is_dir():
        return False
    return sum(1 for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES) >= 2

