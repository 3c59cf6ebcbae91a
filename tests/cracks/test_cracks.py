"""Crack images and crack maps: the renderer's truth against the cracks it was given,
centre lines of known masks, the shipped model and the classical detector on rendered
patches they were not trained on, and `roadmetry cracks` on files."""

import csv

import numpy as np
import pyogrio
import pytest
import rasterio
from rasterio.transform import from_origin
from typer.testing import CliRunner

from roadmetry.cli import app
from roadmetry.config import CracksConfig
from roadmetry.cracks.job import centre_lines, find_cracks
from roadmetry.cracks.score import false_area_pct, pixel_scores
from roadmetry.simulate.pavement import PatchCrack, patch_cracks, render_pavement

runner = CliRunner()
GSD = 0.002


def test_rendered_crack_mask_follows_the_crack_given():
    crack = PatchCrack(((0.05, 0.25), (0.45, 0.25)), 6.0)
    p = render_pavement([crack], s_m=(0, 0.5), t_m=(0, 0.5), gsd_m=GSD, seed=3,
                        branches_per_m=0, sealed_share=0)
    rows = np.flatnonzero(p.cracks[:, 125])
    # the centre line at t = 0.25 m: row 125 from the top of a 0.5 m patch, within the
    # crack's meander (a few mm) and its width (1-10 mm, wandering about 6 mm)
    assert abs(rows.mean() - 124.5) < 3
    widths = p.cracks[:, 40:210].sum(axis=0) * GSD * 1000
    assert 1.0 <= widths.min() and widths.max() <= 10.0 + 2 * GSD * 1000
    assert 3.0 < widths.mean() < 9.0
    # nothing beyond its ends, and the crack is darker than the surface
    assert not p.cracks[:, :15].any() and not p.cracks[:, 235:].any()
    assert p.image[p.cracks].mean() < 0.8 * p.image[~p.cracks].mean()
    # the same seed, the same image
    q = render_pavement([crack], s_m=(0, 0.5), t_m=(0, 0.5), gsd_m=GSD, seed=3,
                        branches_per_m=0, sealed_share=0)
    assert np.array_equal(p.image, q.image) and np.array_equal(p.cracks, q.cracks)


def test_centre_lines_of_a_straight_crack():
    m = np.zeros((100, 300), bool)
    m[48:53, 20:270] = True  # 5 px = 10 mm wide, 250 px = 0.5 m long
    lines, length, width = centre_lines(m, gsd_m=GSD)
    assert len(lines) == 1
    assert length[0] == pytest.approx(0.5, abs=0.012)
    assert width[0] == pytest.approx(10.0, abs=2.0)
    assert np.allclose(lines[0][:, 1], 50.5, atol=1.0)


def _held_out(seed):
    rng = np.random.default_rng(seed)
    cracks = patch_cracks(rng, s_m=(0, 0.8), t_m=(0, 0.8), longitudinal=1, transverse=2,
                          alligator=1)
    return render_pavement(cracks, s_m=(0, 0.8), t_m=(0, 0.8), gsd_m=GSD, seed=seed,
                           texture="new", light=(1.25, 0.2), markings=[(0.0, 0.1)],
                           stains=1, shadows=1)


def test_the_shipped_model_finds_cracks_it_was_not_trained_on():
    p = _held_out(4242)  # a texture and a lighting outside its training
    cm = find_cracks(p.image, gsd_m=GSD, cfg=CracksConfig(method="unet"))
    s = pixel_scores(cm.mask, p.cracks, tol_px=2)
    assert s["f1"] >= 0.8, s
    assert false_area_pct(cm.mask, p.cracks, p.distractors) < 2.0


def test_the_classical_detector_sees_an_open_crack():
    crack = PatchCrack(((0.05, 0.2), (0.55, 0.25)), 5.0)
    p = render_pavement([crack], s_m=(0, 0.6), t_m=(0, 0.45), gsd_m=GSD, seed=9,
                        branches_per_m=0, sealed_share=0)
    cm = find_cracks(p.image, gsd_m=GSD, cfg=CracksConfig(method="ridge"))
    s = pixel_scores(cm.mask, p.cracks, tol_px=2)
    assert s["recall"] > 0.7 and s["precision"] > 0.7, s
    assert cm.length_m.sum() == pytest.approx(0.5, rel=0.25)


def test_cracks_command_on_an_orthophoto_and_on_an_image(tmp_path):
    p = _held_out(77)
    ortho = tmp_path / "ortho.tif"
    with rasterio.open(ortho, "w", driver="GTiff", width=p.image.shape[1],
                       height=p.image.shape[0], count=1, dtype="float32", crs="EPSG:28992",
                       transform=from_origin(121000.0, 487000.8, GSD, GSD)) as dst:
        dst.write(p.image, 1)
    out = tmp_path / "out"
    r = runner.invoke(app, ["cracks", str(ortho), "-o", str(out), "--method", "ridge"])
    assert r.exit_code == 0, r.output
    with rasterio.open(out / "ortho_crack_mask.tif") as src:
        assert src.crs.to_epsg() == 28992 and src.transform.a == pytest.approx(GSD)
        mask = src.read(1).astype(bool)
    with open(out / "cracking.csv", encoding="utf-8") as fh:
        row = next(csv.DictReader(fh))
    cm = find_cracks(p.image, gsd_m=GSD, cfg=CracksConfig(method="ridge"))
    assert np.array_equal(mask, cm.mask)
    assert float(row["crack_ratio_pct"]) == pytest.approx(cm.cracking.ratio_pct, abs=0.01)
    info = pyogrio.read_info(out / "ortho_cracks.gpkg")
    assert info["features"] == len(cm.lines) and "length_m" in list(info["fields"])
    _, _, geom, fields = pyogrio.raw.read(out / "ortho_cracks.gpkg")
    assert float(fields[0].sum()) == pytest.approx(cm.length_m.sum(), rel=1e-6)
    # outside the orthophoto's box: nothing
    import shapely

    b = shapely.bounds(shapely.from_wkb(geom))
    assert b[:, 0].min() >= 121000 and b[:, 2].max() <= 121000 + 0.8
    # refused: overwrite, an image without a pixel size, one too coarse
    r = runner.invoke(app, ["cracks", str(ortho), "-o", str(out), "--method", "ridge"])
    assert r.exit_code == 2 and "--overwrite" in r.stderr
    import matplotlib.image

    png = tmp_path / "photo.png"
    matplotlib.image.imsave(png, p.image, cmap="gray")
    r = runner.invoke(app, ["cracks", str(png), "-o", str(tmp_path / "o2")])
    assert r.exit_code == 2 and "--gsd" in r.stderr
    r = runner.invoke(app, ["cracks", str(png), "-o", str(tmp_path / "o2"), "--gsd", "0.05"])
    assert r.exit_code == 2 and "50.0 mm" in r.stderr and "cracks.max_gsd_m" in r.stderr
    r = runner.invoke(app, ["cracks", str(png), "-o", str(tmp_path / "o3"), "--gsd", "0.002",
                            "--method", "ridge"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "o3" / "photo_crack_mask.png").is_file()


def test_train_cracks_writes_weights_the_cracks_command_takes(tmp_path):
    import json

    out = tmp_path / "model"
    r = runner.invoke(app, ["train-cracks", "-o", str(out), "--steps", "3", "--patches", "2",
                            "--width", "4", "--seed", "5"])
    assert r.exit_code == 0, r.output
    info = json.loads((out / "training.json").read_text())
    assert info["steps"] == 3 and info["patches"] == 2 and info["seed"] == 5
    assert info["model"].startswith("U-Net, 3 levels, 4-8-16")
    r = runner.invoke(app, ["train-cracks", "-o", str(out), "--steps", "3"])
    assert r.exit_code == 2 and "--overwrite" in r.stderr
    p = _held_out(3)
    import matplotlib.image

    png = tmp_path / "p.png"
    matplotlib.image.imsave(png, p.image, cmap="gray")
    r = runner.invoke(app, ["cracks", str(png), "--gsd", "0.002", "-o", str(tmp_path / "c"),
                            "--set", f"cracks.weights={out / 'crack_unet.pt'}"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["cracks", str(png), "--gsd", "0.002", "-o", str(tmp_path / "d"),
                            "--set", f"cracks.weights={tmp_path / 'none.pt'}"])
    assert r.exit_code == 2 and "no crack model weights" in r.stderr


def test_a_sawn_joint_cut_by_cracks_is_told_from_a_wandering_crack():
    from roadmetry.cracks.job import joint_lines

    g = 0.002
    mask = np.zeros((700, 400), bool)
    mask[:, 99:102] = True                         # a joint 1.4 m long, 6 mm wide ...
    for r in (150, 330, 520):
        mask[r:r + 4, 60:140] = True               # ... crossed by three cracks
    rows = np.arange(700)
    wander = (300 + 12 * np.sin(rows / 40.0) + 6 * np.sin(rows / 9.0)).astype(int)
    for d in (-1, 0, 1):
        mask[rows, wander + d] = True              # a crack wandering 2-4 cm
    lines, lengths, _ = centre_lines(mask, gsd_m=g)
    joints = joint_lines(lines, lengths, gsd_m=g)
    cols = [np.mean(lines[k][:, 0]) for k in joints]
    assert joints and all(95 < c < 106 for c in cols)
    assert sum(lengths[k] for k in joints) > 1.0   # the joint's pieces, most of its 1.4 m
    # a joint shorter than a metre stays (it may be a straight crack)
    short = mask[:400]
    lines, lengths, _ = centre_lines(short, gsd_m=g)
    assert joint_lines(lines, lengths, gsd_m=g) == []

