# SPDX-License-Identifier: BSD-3-Clause
"""The plane sweep of :mod:`roadmetry.photo.mvs` in torch, batched over surfaces: the same
maths on a GPU (``device="cuda"``) or, for checking, on the CPU.

Per batch of ``chunk`` surfaces every reference ray is cut by them (float64), projected
into each neighbour, the neighbour read bilinearly (``grid_sample``, corners aligned:
pixel centres at whole coordinates, as the CPU backend reads them; zero outside), the
NCC of each window from box filters (``avg_pool2d`` without the padding counted: the
windows clipped at the borders, as :func:`roadmetry.photo.mvs.window_means`), -1 where
the pixel's own sample lies within ``window // 2 + 1`` pixels of the neighbour's border;
the ``best_of`` best neighbours averaged (``topk``), aggregated by one more box filter, and
the running winner kept with the scores either side of it (the first of equal scores wins,
as on the CPU). Memory: a batch holds ``chunk`` x pixels x (3 doubles + a few floats) per
neighbour; the volume is never held whole.
"""

from __future__ import annotations

import numpy as np

from roadmetry.errors import ConfigError, require
from roadmetry.photo.planes import winner


def device_of(name: str):
    """The torch device ``name`` (``cpu`` or ``cuda``), refused where it is not there."""
    torch = require("torch", "gpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("--device cuda: torch sees no CUDA device (torch.cuda.is_available() "
                          "is False); use --device cpu, or install a CUDA build of torch")
    if name not in ("cpu", "cuda"):
        raise ConfigError(f"--device {name!r}: use cpu or cuda")
    return torch.device(name)


def sweep_volume(ref_cam, ref, rays, cams, nimg, base, deltas, window, aggregate, best_of, *,
                 device: str = "cpu", chunk: int = 8):
    """(z, confidence, sharpness, texture) as :func:`roadmetry.photo.mvs.sweep_planes` gives
    them, computed with torch on ``device``."""
    torch = require("torch", "gpu")
    import torch.nn.functional as F

    dev = device_of(device)
    h, w = ref.shape
    r = window // 2

    def box(x, k):  # (n, h, w): the mean over k x k windows clipped at the borders
        return F.avg_pool2d(x[:, None], k, stride=1, padding=k // 2,
                            count_include_pad=False)[:, 0]

    def f32(a):
        return torch.as_tensor(np.ascontiguousarray(a, dtype=np.float32), device=dev)

    def f64(a):
        return torch.as_tensor(np.ascontiguousarray(a, dtype=np.float64), device=dev)

    with torch.no_grad():
        R = f32(ref)[None]
        mi = box(R, window)
        vi = box(R * R, window) - mi * mi
        rays_t = f64(rays)
        C = f64(ref_cam.C)
        base_t = f64(base)
        imgs = [f32(im)[None, None] for im in nimg]
        k_best = min(best_of, len(cams))
        best = torch.full((h, w), -np.inf, device=dev)
        best_k = torch.full((h, w), -1, dtype=torch.long, device=dev)
        minus = torch.full((h, w), np.nan, device=dev)
        plus = torch.full((h, w), np.nan, device=dev)
        prev = torch.full((h, w), np.nan, device=dev)
        nan = torch.full((1, h, w), np.nan, device=dev)
        d_all = f64(deltas)
        for k0 in range(0, len(deltas), chunk):
            d = d_all[k0:k0 + chunk]
            b = len(d)
            lam = (base_t[None] + d[:, None, None] - C[2]) / rays_t[None, ..., 2]
            X = C + lam[..., None] * rays_t[None]  # (b, h, w, 3)
            scores = []
            for cam, img in zip(cams, imgs):
                nh, nw = img.shape[-2:]
                xc = X @ f64(cam.R).T + f64(cam.t)
                zc = xc[..., 2]
                x, y = xc[..., 0] / zc, xc[..., 1] / zc
                if cam.k1 != 0.0 or cam.k2 != 0.0:
                    r2 = x * x + y * y
                    fac = 1 + cam.k1 * r2 + cam.k2 * r2 * r2
                    x, y = x * fac, y * fac
                u = cam.fx * x + cam.cx - 0.5
                v = cam.fy * y + cam.cy - 0.5
                ok = (zc > 0) & (u >= 0) & (v >= 0) & (u <= nw - 1.001) & (v <= nh - 1.001)
                inside = (zc > 0) & (u >= r + 1) & (v >= r + 1) & (u <= nw - 2 - r) \
                    & (v <= nh - 2 - r)
                grid = torch.stack([2 * u / (nw - 1) - 1, 2 * v / (nh - 1) - 1], -1).float()
                val = F.grid_sample(img.expand(b, -1, -1, -1), grid, mode="bilinear",
                                    padding_mode="zeros", align_corners=True)[:, 0]
                val = torch.where(ok, val, torch.zeros((), device=dev))
                mw = box(val, window)
                vw = box(val * val, window) - mw * mw
                cov = box(val * R, window) - mi * mw
                den = vi * vw
                ncc = torch.where(den > 1e-6, cov / torch.sqrt(den.clamp_min(1e-12)),
                                  torch.full((), -1.0, device=dev))
                scores.append(torch.where(inside, ncc, torch.full((), -1.0, device=dev)))
            comb = torch.stack(scores).topk(k_best, dim=0).values.mean(0)
            agg = box(comb, aggregate) if aggregate > 1 else comb
            # the running winner: a surface's score beats the best only when greater
            plus = torch.where(best_k == k0 - 1, agg[0], plus)
            cb, ci = agg.max(0)
            ext = torch.cat([prev[None], agg, nan])  # plane j of this batch at j + 1
            upd = cb > best
            best = torch.where(upd, cb, best)
            best_k = torch.where(upd, ci + k0, best_k)
            minus = torch.where(upd, ext.gather(0, ci[None])[0], minus)
            plus = torch.where(upd, ext.gather(0, (ci + 2)[None])[0], plus)
            prev = agg[-1]
        out = [t.cpu().numpy() for t in (best, best_k, minus, plus, vi[0])]
    best, best_k, minus, plus, vi = out
    return winner(best, best_k, minus, plus, np.asarray(deltas), base, vi)
