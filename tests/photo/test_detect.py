# SPDX-License-Identifier: BSD-3-Clause
"""Vehicle masks: the YOLO dataset written from a rendered survey against its truth
masks, ultralytics models loaded (and refused when they are not detectors), the masks
of a model scored against the renderer's truth, and `roadmetry train-detector`.

The survey: the photo-street preset at 15 mm GSD in 480 x 320 px images (3 strips over
stations 8-22 m), rendered once for the module."""

import json
from dataclasses import replace

import numpy as np
import pytest
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.errors import ConfigError, InputError
from roadmetry.simulate.presets import photo_street
from roadmetry.simulate.run import write_survey

PIL = pytest.importorskip("PIL.Image")
ultralytics = pytest.importorskip("ultralytics")


@pytest.fixture(scope="module")
def small_survey(tmp_path_factory):
    sc = photo_street(0)
    sc.flight = replace(sc.flight, image_px=(480, 320), gsd_mm=15.0)
    folder = tmp_path_factory.mktemp("detect") / "sim"
    folder.mkdir()
    write_survey(sc, folder, seed=0)
    return folder


def _truth(folder, name):
    return np.asarray(PIL.open(folder / "truth" / "masks" / f"{name}.png")) > 0


def test_dataset_labels_are_the_rendered_vehicles(small_survey, tmp_path):
    from roadmetry.photo.train import write_dataset

    info = write_dataset([small_survey], tmp_path / "ds")
    n = len(list((small_survey / "images").glob("*.png")))
    assert info["train_images"] + info["val_images"] == n
    assert info["val_images"] == round(0.2 * n)
    assert info["train_boxes"] + info["val_boxes"] > 10
    with_vehicle = 0
    for split in ("train", "val"):
        for lab in sorted((tmp_path / "ds" / "labels" / split).glob("*.txt")):
            name = lab.stem.split("_", 1)[1]
            truth = _truth(small_survey, name)
            h, w = truth.shape
            covered = np.zeros_like(truth)
            for line in lab.read_text().splitlines():
                c, x, y, bw, bh = (float(v) for v in line.split())
                assert c == 0
                u0, u1 = round((x - bw / 2) * w), round((x + bw / 2) * w)
                v0, v1 = round((y - bh / 2) * h), round((y + bh / 2) * h)
                box = truth[v0:v1, u0:u1]
                # tight: every edge row and column of the box holds vehicle pixels
                assert box[0].any() and box[-1].any() and box[:, 0].any() and box[:, -1].any()
                covered[v0:v1, u0:u1] = True
            # and every vehicle pixel is in a box
            assert not (truth & ~covered).any()
            with_vehicle += truth.any()
    assert with_vehicle >= 5
    data = (tmp_path / "ds" / "data.yaml").read_text()
    assert "vehicle" in data and "images/val" in data


def test_models_that_are_not_vehicle_detectors_are_refused(tmp_path):
    from ultralytics import YOLO

    from roadmetry.config import RoadmetryConfig
    from roadmetry.photo.detect import YoloMasks, masker

    cfg = RoadmetryConfig()
    with pytest.raises(InputError, match="no such model file"):
        masker(cfg, detector=f"yolo:{tmp_path / 'missing.pt'}")
    bad = tmp_path / "picture.pt"
    PIL.new("RGB", (8, 8)).save(bad, format="PNG")
    with pytest.raises(InputError, match="not an ultralytics model"):
        masker(cfg, detector=f"yolo:{bad}")
    YOLO("yolov8n-cls.yaml").save(tmp_path / "cls.pt")
    with pytest.raises(InputError, match="a YOLO classify model, not a detector"):
        masker(cfg, detector=f"yolo:{tmp_path / 'cls.pt'}")
    YOLO("yolov8n.yaml").save(tmp_path / "digits.pt")  # 80 classes named 0 ... 79
    with pytest.raises(InputError, match="detects none of car"):
        masker(cfg, detector=f"yolo:{tmp_path / 'digits.pt'}")
    with pytest.raises(ConfigError, match="give yolo:MODEL.pt"):
        masker(cfg, detector="detectron:model.pth")
    with pytest.raises(ConfigError, match="give one of them"):
        masker(cfg, masks=tmp_path, detector=f"yolo:{tmp_path / 'digits.pt'}")
    # a detector whose classes are named is taken, by its class ids
    m = YoloMasks(tmp_path / "digits.pt", classes=("3", "7"))
    assert m.class_ids == [3, 7]


def test_photo_command_refuses_a_classifier_in_one_line(small_survey, tmp_path):
    from ultralytics import YOLO

    YOLO("yolov8n-cls.yaml").save(tmp_path / "cls.pt")
    out = tmp_path / "photo"
    r = CliRunner().invoke(app, ["photo", str(small_survey / "images"), "--poses",
                                 str(small_survey / "cameras_true.csv"), "-o", str(out),
                                 "--detector", f"yolo:{tmp_path / 'cls.pt'}"])
    assert r.exit_code == 2
    assert "classify model, not a detector" in r.output
    assert len(r.output.strip().splitlines()) == 1
    assert not out.exists()


def test_mask_scores_against_the_truth(small_survey):
    from roadmetry.photo.detect import grow
    from roadmetry.photo.train import survey_mask_scores

    def perfect(name, image):
        return _truth(small_survey, name.removesuffix(".png"))

    s = survey_mask_scores(perfect, [small_survey])
    assert s["vehicle_masked_pct"] == 100.0 and s["road_masked_pct"] == 0.0
    assert s["vehicles_found"] == s["vehicles_seen"] > 5

    def grown(name, image):  # 3 px more on every side: the road share grows, not the hits
        return grow(perfect(name, image), 3)

    g = survey_mask_scores(grown, [small_survey])
    assert g["vehicle_masked_pct"] == 100.0 and 0 < g["road_masked_pct"] < 5
    assert survey_mask_scores(lambda n, im: None, [small_survey])["vehicles_found"] == 0


def test_grow_is_a_square_dilation():
    from roadmetry.photo.detect import grow

    m = np.zeros((20, 20), bool)
    m[10, 10] = True
    g = grow(m, 2)
    assert g.sum() == 25 and g[8:13, 8:13].all()
    assert grow(m, 0) is m


def test_train_detector_writes_a_vehicle_detector(small_survey, tmp_path, monkeypatch):
    import csv

    from roadmetry.photo.detect import YoloMasks

    monkeypatch.chdir(tmp_path)
    out = tmp_path / "det"
    args = ["train-detector", str(small_survey), "-o", "det", "--epochs", "1", "--imgsz",
            "96", "--batch", "8"]  # a relative output, as typed
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    assert {p.name for p in out.iterdir()} == {"detector.pt", "results.csv", "training.json",
                                               "train_config.yaml"}
    assert not (tmp_path / "runs").exists()  # nothing left beside it
    info = json.loads((out / "training.json").read_text())
    n = len(list((small_survey / "images").glob("*.png")))
    boxes = list(csv.DictReader(open(small_survey / "truth" / "boxes.csv")))
    d = info["dataset"]
    assert d["train_images"] + d["val_images"] == n
    assert d["train_boxes"] + d["val_boxes"] == len(boxes)
    assert info["settings"]["epochs"] == 1 and not info["settings"]["pretrained"]
    m = YoloMasks(out / "detector.pt", classes=("vehicle",))
    assert m.class_ids == [0] and m.imgsz == 96  # the size it was trained at
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 2 and "--overwrite" in r.output
    r = CliRunner().invoke(app, ["train-detector", str(tmp_path), "-o", str(tmp_path / "x")])
    assert r.exit_code == 2 and "not a rendered survey" in r.output
    r = CliRunner().invoke(app, ["train-detector", str(small_survey), "-o",
                                 str(tmp_path / "y"), "--model", str(tmp_path / "none.pt")])
    assert r.exit_code == 2 and "no such weights file" in r.output
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
