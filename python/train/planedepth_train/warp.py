"""Per-plane disparity-shift warping between rectified stereo views (official `disp_warp`).

For plane i the target (right-view) pixel (x_t, y_t) samples the source (left view) at
x_s = x_t + d_i(x_t, y_t), y_s = y_t: exact for fronto-parallel planes and for ground planes
(their disparity depends on the row only, and rectified stereo keeps rows). Sampling is
`grid_sample(..., padding_mode="zeros", align_corners=True)` with x/(W-1), y/(H-1) normalisation,
as in the official code.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F


def shift_sample(src: torch.Tensor, disp: torch.Tensor, direction: float = 1.0) -> torch.Tensor:
    """Sample src [B,N,C,H,W] at x + direction * disp [B,N,H,W] (per plane), zeros outside."""
    b, n, c, h, w = src.shape
    xs = torch.arange(w, dtype=disp.dtype, device=disp.device).view(1, 1, 1, w)
    ys = torch.arange(h, dtype=disp.dtype, device=disp.device).view(1, 1, h, 1)
    gx = (xs + direction * disp) / (w - 1) * 2.0 - 1.0
    gy = (ys / (h - 1) * 2.0 - 1.0).expand_as(gx)
    grid = torch.stack([gx, gy], dim=-1).reshape(b * n, h, w, 2)
    out = F.grid_sample(
        src.reshape(b * n, c, h, w), grid, mode="bilinear", padding_mode="zeros", align_corners=True
    )
    return out.view(b, n, c, h, w)


@dataclass
class Reconstruction:
    """The right view rebuilt from the left: per-plane images and warped mixture parameters."""

    rgb_planes: torch.Tensor  # [B,N,3,H,W] left RGB warped by each plane (masked)
    pi: torch.Tensor  # [B,N,H,W] softmax of the warped logits
    sigma: torch.Tensor  # [B,N,H,W] warped sigma clamped to [0.01, 1]
    weights: torch.Tensor  # [B,N,H,W] normalised pi / sigma
    rgb: torch.Tensor  # [B,3,H,W] composite sum_i w_i RGB_i


def reconstruct_right(
    image_l: torch.Tensor,
    logits: torch.Tensor,
    sigma: torch.Tensor,
    disp: torch.Tensor,
    mask: torch.Tensor,
) -> Reconstruction:
    """Warp [RGB, logit, sigma] of the left view to the right view through every plane.

    The warped values are multiplied by the plane mask (at the target pixel; rows are kept),
    then pi = softmax(logits), sigma clamped to [0.01, 1], w = (pi/sigma) / sum (official quirk:
    masked or out-of-view planes keep logit 0 and sigma 0.01 there).
    """
    b, n, h, w = logits.shape
    rgb = image_l.unsqueeze(1).expand(b, n, 3, h, w)
    src = torch.cat([rgb, logits.unsqueeze(2), sigma.unsqueeze(2)], dim=2)
    warped = shift_sample(src, disp, 1.0) * mask.unsqueeze(2)
    rgb_planes = warped[:, :, :3]
    pi = torch.softmax(warped[:, :, 3], dim=1)
    sig = warped[:, :, 4].clamp(0.01, 1.0)
    wts = pi / sig
    wts = wts / wts.sum(dim=1, keepdim=True)
    composite = (wts.unsqueeze(2) * rgb_planes).sum(dim=1)
    return Reconstruction(rgb_planes, pi, sig, wts, composite)


#: Planes per chunk in `photometric_terms` (memory and cache locality; the result does not depend on it).
CHUNK = 8


def _sample_grid(disp: torch.Tensor) -> torch.Tensor:
    """[B,N,H,W,2] normalised sampling grid for x + disp (align_corners=True)."""
    _, _, h, w = disp.shape
    xs = torch.arange(w, dtype=disp.dtype, device=disp.device).view(1, 1, 1, w)
    ys = torch.arange(h, dtype=disp.dtype, device=disp.device).view(1, 1, h, 1)
    gx = (xs + disp) / (w - 1) * 2.0 - 1.0
    gy = (ys / (h - 1) * 2.0 - 1.0).expand_as(gx)
    return torch.stack([gx, gy], dim=-1)


def _chunk(
    image_l: torch.Tensor,
    target: torch.Tensor,
    disp: torch.Tensor,
    mask: torch.Tensor,
    log_pi: torch.Tensor,
    sig: torch.Tensor,
    wts: torch.Tensor | None,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    b, n, h, w = disp.shape
    grid = _sample_grid(disp).reshape(b, n * h, w, 2)  # all planes of the chunk stacked along H
    rgb = F.grid_sample(image_l, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
    rgb = rgb.view(b, 3, n, h, w) * mask.unsqueeze(1)
    err = (rgb - target.unsqueeze(2)).abs().mean(dim=1)  # [B,n,H,W]
    lik = (torch.exp(log_pi - err / sig) / (2.0 * sig)).sum(dim=1)
    comp = (rgb * wts.unsqueeze(1)).sum(dim=2) if wts is not None else None
    return lik, comp


def photometric_terms(
    image_l: torch.Tensor,
    target: torch.Tensor,
    logits: torch.Tensor,
    sigma: torch.Tensor,
    disp: torch.Tensor,
    mask: torch.Tensor,
    need_rgb: bool = True,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """The same numbers as `reconstruct_right` + `losses.mll_map`, without the [B,N,3,H,W] tensors.

    Returns (likelihood [B,H,W] = sum_i pi_i exp(-e_i/s_i)/(2 s_i), composite RGB [B,3,H,W] or None).
    The per-plane RGB warps are computed CHUNK planes at a time under activation checkpointing,
    so memory stays O(B N H W) and the backward recomputes each chunk.
    """
    from torch.utils.checkpoint import checkpoint

    b, n, h, w = logits.shape
    ls = shift_sample(torch.stack([logits, sigma], dim=2), disp, 1.0) * mask.unsqueeze(2)
    lhat = ls[:, :, 0]
    log_pi = torch.log_softmax(lhat, dim=1)
    sig = ls[:, :, 1].clamp(0.01, 1.0)
    wts = None
    if need_rgb:
        wts = torch.exp(log_pi) / sig
        wts = wts / wts.sum(dim=1, keepdim=True)
    lik = image_l.new_zeros(b, h, w)
    rgb = image_l.new_zeros(b, 3, h, w) if need_rgb else None
    for s in range(0, n, CHUNK):
        sl = slice(s, min(n, s + CHUNK))
        args = (image_l, target, disp[:, sl], mask[:, sl], log_pi[:, sl], sig[:, sl],
                wts[:, sl] if wts is not None else None)
        if torch.is_grad_enabled():
            lk, cp = checkpoint(_chunk, *args, use_reentrant=False)
        else:
            lk, cp = _chunk(*args)
        lik = lik + lk
        if rgb is not None and cp is not None:
            rgb = rgb + cp
    return lik, rgb
