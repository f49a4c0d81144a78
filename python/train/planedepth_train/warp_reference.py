"""The reference path of the stereo terms: per-plane 2-D ``grid_sample`` warps as the official
code has them (`disp_warp`), chosen by `kernel=reference` (`stereo_ops.build_stereo_ops`).
The fast path computing the same numbers is `warp_fast.py`; the monocular (homography) warp is
`warp_mono.py`. `shift_sample` is also the warp of the stage-3 occlusion masks (distill.py).

For plane i the target (right-view) pixel (x_t, y_t) samples the source (left view) at
x_s = x_t + d_i(x_t, y_t), y_s = y_t: exact for fronto-parallel planes and for ground planes
(their disparity depends on the row only, and rectified stereo keeps rows). Sampling is
`grid_sample(..., padding_mode="zeros", align_corners=True)` with x/(W-1), y/(H-1) normalisation,
as in the official code.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor
from torch.utils.checkpoint import checkpoint

from .config import Config
from .mixture import PlaneMixture, compose_official
from .planes import plane_maps


def shift_sample(src: torch.Tensor, disp: torch.Tensor, direction: float = 1.0) -> torch.Tensor:
    """Sample src [B,N,C,H,W] at x + direction * disp [B,N,H,W] (per plane), zeros outside."""
    b, n, c, h, w = src.shape
    xs = torch.arange(w, dtype=disp.dtype, device=disp.device).view(1, 1, 1, w)
    ys = torch.arange(h, dtype=disp.dtype, device=disp.device).view(1, 1, h, 1)
    gx = (xs + direction * disp) / (w - 1) * 2.0 - 1.0
    gy = (ys / (h - 1) * 2.0 - 1.0).expand_as(gx)
    grid = torch.stack([gx, gy], dim=-1).reshape(b * n, h, w, 2)
    out = F.grid_sample(src.reshape(b * n, c, h, w), grid, mode="bilinear", padding_mode="zeros", align_corners=True)
    return out.view(b, n, c, h, w)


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
    """Paper Eq. 7 (inside the log) and the composite right view of the official code, without
    its [B,N,3,H,W] tensors (tests/reference/stereo.py has the direct per-plane form).

    Warp [logit, sigma] of the left view to the right view through every plane, multiply by the
    plane mask (at the target pixel; rows are kept), then pi = softmax(logits), sigma clamped to
    [0.01, 1], w = (pi/sigma) / sum (official quirk: masked or out-of-view planes keep logit 0
    and sigma 0.01 there). Returns (likelihood [B,H,W] = sum_i pi_i exp(-e_i/s_i)/(2 s_i),
    composite RGB [B,3,H,W] or None).
    The per-plane RGB warps are computed CHUNK planes at a time under activation checkpointing,
    so memory stays O(B N H W) and the backward recomputes each chunk.
    """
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
        args = (
            image_l,
            target,
            disp[:, sl],
            mask[:, sl],
            log_pi[:, sl],
            sig[:, sl],
            wts[:, sl] if wts is not None else None,
        )
        if torch.is_grad_enabled():
            lk, cp = checkpoint(_chunk, *args, use_reentrant=False)
        else:
            lk, cp = _chunk(*args)
        lik = lik + lk
        if rgb is not None and cp is not None:
            rgb = rgb + cp
    return lik, rgb


class ReferenceOps:
    """The stereo terms by per-plane grid_sample (`kernel=reference`): plane maps [B,N,H,W], the
    composition `mixture.compose_official` (Eq. 4) and `photometric_terms` (Eq. 7)."""

    def planes(self, cfg: Config, residual: Tensor, grid: Tensor, width: int) -> tuple[Tensor, Tensor]:
        return plane_maps(cfg, residual, grid, width)

    def terms(
        self, image_l: Tensor, target: Tensor, mix: PlaneMixture, need_lik: bool, need_rgb: bool
    ) -> tuple[Tensor | None, Tensor, Tensor | None]:
        composed, _ = compose_official(mix.logits, mix.sigma, mix.disp, mix.mask)
        lik, rgb = photometric_terms(image_l, target, mix.logits, mix.sigma, mix.disp, mix.mask, need_rgb)
        return (lik if need_lik else None), composed, rgb
