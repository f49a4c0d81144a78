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
