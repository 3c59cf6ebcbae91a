# SPDX-License-Identifier: BSD-3-Clause
"""The crack segmentation network: a small U-Net (Ronneberger et al., 2015) trained from
scratch on rendered pavement (:mod:`roadmetry.simulate.pavement`), in torch
(``pip install 'roadmetry[gpu]'`` or ``'[photo]'``'s torch).

Input: the image resampled to :data:`GSD_M` per pixel, as two channels: the grey level
relative to its local mean (a 5 cm Gaussian), and the relative black top-hat of
:mod:`roadmetry.cracks.ridge` (what is darker than its surroundings and narrow). Output:
each pixel's crack probability. :func:`train` renders its own training patches (seeded)
and writes the weights with how they were made; the package ships one such set
(``weights/crack_unet.pt`` and ``weights/training.json``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from scipy import ndimage

from roadmetry.cracks.ridge import relative_tophat
from roadmetry.errors import InputError, require

#: The pixel size the network works at, m.
GSD_M = 0.002
WEIGHTS = Path(__file__).parent / "weights" / "crack_unet.pt"
#: Textures, lighting and seeds the shipped weights were trained on (the benchmark tests
#: on others).
TRAIN_TEXTURES = ("dense", "coarse", "worn")


def _local_mean(img: np.ndarray, sigma_px: float, step: int = 4) -> np.ndarray:
    """A Gaussian mean of ``sigma_px`` computed on the image shrunk ``step`` times (it is
    smooth at that scale) and brought back to full size."""
    h, w = img.shape
    if min(h, w) < 8 * step:
        return ndimage.gaussian_filter(img, sigma_px)
    hh, ww = -(-h // step) * step, -(-w // step) * step
    padded = np.pad(img, ((0, hh - h), (0, ww - w)), mode="edge")
    small = padded.reshape(hh // step, step, ww // step, step).mean(axis=(1, 3))
    small = ndimage.gaussian_filter(small, sigma_px / step)
    big = ndimage.zoom(small, step, order=1, grid_mode=True, mode="nearest")
    return big[:h, :w]


def features(image: np.ndarray) -> np.ndarray:
    """The network's two input channels (2, h, w) of a grey image at :data:`GSD_M`."""
    img = np.asarray(image, dtype=np.float32)
    local = _local_mean(img, 0.05 / GSD_M) + 1e-3
    rel = img / local - 1.0
    hat = relative_tophat(img, gsd_m=GSD_M, max_width_mm=10.0, eps=1e-3)
    return np.stack([rel / 0.15, hat / 0.15]).astype(np.float32)


def build(width: int = 12):
    """The U-Net: three levels of two 3x3 convolutions (``width``, 2x, 4x channels), batch
    norm and ReLU, max-pool down, transposed convolution up, skips, a 1x1 logit."""
    torch = require("torch", "gpu")
    nn = torch.nn

    def block(a, b):
        return nn.Sequential(nn.Conv2d(a, b, 3, padding=1), nn.BatchNorm2d(b), nn.ReLU(True),
                             nn.Conv2d(b, b, 3, padding=1), nn.BatchNorm2d(b), nn.ReLU(True))

    class UNet(nn.Module):
        def __init__(self):
            super().__init__()
            c = width
            self.e1, self.e2, self.e3 = block(2, c), block(c, 2 * c), block(2 * c, 4 * c)
            self.u2 = nn.ConvTranspose2d(4 * c, 2 * c, 2, stride=2)
            self.d2 = block(4 * c, 2 * c)
            self.u1 = nn.ConvTranspose2d(2 * c, c, 2, stride=2)
            self.d1 = block(2 * c, c)
            self.out = nn.Conv2d(c, 1, 1)

        def forward(self, x):
            a = self.e1(x)
            b = self.e2(nn.functional.max_pool2d(a, 2))
            c = self.e3(nn.functional.max_pool2d(b, 2))
            d = self.d2(torch.cat([self.u2(c), b], 1))
            e = self.d1(torch.cat([self.u1(d), a], 1))
            return self.out(e)

    return UNet()


def load(path: Path | None = None):
    """The network with the weights at ``path`` (default: the shipped ones), for
    inference."""
    torch = require("torch", "gpu")
    path = Path(path) if path is not None else WEIGHTS
    if not path.is_file():
        raise InputError(f"{path}: no crack model weights there; train them with "
                         "`roadmetry train-cracks` or use --method ridge")
    state = torch.load(path, map_location="cpu", weights_only=True)
    net = build(int(state.pop("_width").item()) if "_width" in state else 12)
    net.load_state_dict(state)
    net.eval()
    return net


def probability(image: np.ndarray, *, gsd_m: float, net=None, device: str = "cpu",
                tile: int = 512) -> np.ndarray:
    """Per pixel of a grey image of ``gsd_m`` per pixel, the network's crack probability
    (the image resampled to :data:`GSD_M` and back)."""
    torch = require("torch", "gpu")
    img = np.asarray(image, dtype=np.float32)
    if img.ndim != 2:
        raise InputError("crack detection: give a single-band (grey) image")
    img = np.where(np.isfinite(img), img, np.nanmedian(img))
    zoom = gsd_m / GSD_M
    work = ndimage.zoom(img, zoom, order=1) if abs(zoom - 1) > 1e-3 else img
    feats = features(work)
    net = net if net is not None else load()
    # channels-last: about 1.6 times faster convolutions on the CPU here
    net = net.to(device, memory_format=torch.channels_last)
    h, w = work.shape
    out = np.zeros((h, w), np.float32)
    pad = 32
    with torch.inference_mode():
        for r0 in range(0, h, tile):
            for c0 in range(0, w, tile):
                a0, b0 = max(0, r0 - pad), max(0, c0 - pad)
                a1, b1 = min(h, r0 + tile + pad), min(w, c0 + tile + pad)
                x = feats[:, a0:a1, b0:b1]
                ph, pw = (-x.shape[1]) % 4, (-x.shape[2]) % 4
                x = np.pad(x, ((0, 0), (0, ph), (0, pw)), mode="reflect")
                x = torch.from_numpy(x[None]).to(device, memory_format=torch.channels_last)
                y = torch.sigmoid(net(x))[0, 0]
                y = y.cpu().numpy()[:a1 - a0, :b1 - b0]
                out[r0:min(h, r0 + tile), c0:min(w, c0 + tile)] = \
                    y[r0 - a0:r0 - a0 + min(tile, h - r0), c0 - b0:c0 - b0 + min(tile, w - c0)]
    if work is not img:
        out = ndimage.zoom(out, (img.shape[0] / h, img.shape[1] / w), order=1)
    return np.clip(out, 0, 1)


def training_patch(rng, *, textures=TRAIN_TEXTURES, size_m=(0.6, 0.6), gsd_m: float = GSD_M):
    """One rendered training patch (image, crack mask) with random cracks, texture,
    lighting and distractors, drawn at ``gsd_m`` and brought to :data:`GSD_M` as
    :func:`probability` brings an image (bilinear; the mask by its nearest pixel)."""
    from roadmetry.simulate.pavement import patch_cracks, render_pavement

    s_m, t_m = (0.0, size_m[0]), (0.0, size_m[1])
    cracks = patch_cracks(rng, s_m=s_m, t_m=t_m, longitudinal=int(rng.integers(0, 3)),
                          transverse=int(rng.integers(0, 3)),
                          alligator=int(rng.random() < 0.3))
    marks = [(v, v + rng.uniform(0.1, 0.15)) for v in rng.uniform(0, 0.5, 1)
             if rng.random() < 0.3]
    p = render_pavement(cracks, s_m=s_m, t_m=t_m, gsd_m=gsd_m,
                        seed=int(rng.integers(1 << 31)), texture=str(rng.choice(textures)),
                        light=(float(rng.uniform(0.7, 1.2)), float(rng.uniform(-0.3, 0.3))),
                        markings=marks, stains=int(rng.integers(0, 2)),
                        patches=int(rng.random() < 0.3), joints=int(rng.random() < 0.3),
                        manholes=int(rng.random() < 0.1), shadows=int(rng.integers(0, 2)),
                        darkness=float(rng.uniform(0.3, 0.65)))
    if abs(gsd_m / GSD_M - 1) <= 1e-3:
        return p.image, p.cracks
    zoom = gsd_m / GSD_M
    image = ndimage.zoom(p.image, zoom, order=1)
    mask = ndimage.zoom(p.cracks.astype(np.uint8), zoom, order=0).astype(bool)
    return image, mask


def train(out_dir, *, seed: int = 0, patches: int = 160, steps: int = 1500,
          batch: int = 12, crop: int = 128, width: int = 12, lr: float = 2e-3,
          device: str = "cpu", gsd_range=(GSD_M, GSD_M), log=None) -> dict:
    """Train the U-Net from scratch on ``patches`` rendered patches (seeded) for ``steps``
    steps of ``batch`` random ``crop`` crops; each patch drawn at a pixel from
    ``gsd_range`` (m; uniform) and brought to the model's :data:`GSD_M`, as inference
    brings an image; writes ``crack_unet.pt`` and ``training.json`` into ``out_dir``;
    returns what training.json holds."""
    torch = require("torch", "gpu")
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    lo, hi = (float(v) for v in gsd_range)
    data = [training_patch(rng, gsd_m=float(rng.uniform(lo, hi)) if hi > lo else lo)
            for _ in range(patches)]
    feats = [features(img) for img, _ in data]
    masks = [m.astype(np.float32) for _, m in data]
    t_render = time.perf_counter() - t0
    net = build(width).to(device)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    pos = sum(m.sum() for m in masks) / sum(m.size for m in masks)
    bce = torch.nn.BCEWithLogitsLoss(pos_weight=torch.tensor(min(10.0, 0.5 / max(pos, 1e-4))))
    losses = []
    for step in range(steps):
        xs, ys = [], []
        for _ in range(batch):
            k = int(rng.integers(len(feats)))
            f, m = feats[k], masks[k]
            r = int(rng.integers(0, f.shape[1] - crop + 1))
            c = int(rng.integers(0, f.shape[2] - crop + 1))
            x, y = f[:, r:r + crop, c:c + crop], m[r:r + crop, c:c + crop]
            if rng.random() < 0.5:
                x, y = x[:, :, ::-1], y[:, ::-1]
            if rng.random() < 0.5:
                x, y = x[:, ::-1], y[::-1]
            if rng.random() < 0.5:
                x, y = x.transpose(0, 2, 1), y.T
            xs.append(np.ascontiguousarray(x))
            ys.append(np.ascontiguousarray(y))
        x = torch.from_numpy(np.stack(xs)).to(device)
        y = torch.from_numpy(np.stack(ys)[:, None]).to(device)
        logit = net(x)
        p = torch.sigmoid(logit)
        dice = 1 - (2 * (p * y).sum() + 1) / (p.sum() + y.sum() + 1)
        loss = bce(logit, y) + dice
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(loss.item())
        if log is not None and (step + 1) % 100 == 0:
            log(f"step {step + 1}/{steps}: loss {np.mean(losses[-100:]):.4f}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu() for k, v in net.state_dict().items()}
    state["_width"] = torch.tensor(width)
    torch.save(state, out / "crack_unet.pt")
    info = {"model": f"U-Net, 3 levels, {width}-{2 * width}-{4 * width} channels",
            "input": "grey relative to its 5 cm mean; relative black top-hat (10 mm)",
            "gsd_m": GSD_M, "drawn_at_gsd_m": [lo, hi], "seed": seed, "patches": patches,
            "patch_m": [0.6, 0.6], "textures": list(TRAIN_TEXTURES),
            "lighting": "gain 0.7-1.2, gradient -0.3..0.3", "steps": steps, "batch": batch,
            "crop_px": crop, "optimiser": f"Adam lr {lr}, cosine", "loss": "BCE + Dice",
            "device": device, "render_s": round(t_render, 1),
            "train_s": round(time.perf_counter() - t0 - t_render, 1),
            "final_loss": round(float(np.mean(losses[-100:])), 4),
            "parameters": int(sum(p.numel() for p in net.parameters()))}
    (out / "training.json").write_text(json.dumps(info, indent=2), encoding="utf-8")
    return info
