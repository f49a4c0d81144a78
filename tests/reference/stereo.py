"""The direct per-plane form of the stereo terms (paper Eq. 7, official `disp_warp` and
`multimodal_loss`), materialising every warped plane [B,N,3,H,W]: the reference that the
training paths (`planedepth_train.warp_reference`, `warp_fast`) are tested against."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from planedepth_train.losses import MLL_EPS
from planedepth_train.warp_reference import shift_sample


def mll_map(rgb_planes: torch.Tensor, target: torch.Tensor, pi: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """Per-pixel mixture Laplace loss [B,H,W]: -log(sum_i pi_i exp(-e_i / s_i) / (2 s_i) + 1e-7)."""
    err = (rgb_planes - target.unsqueeze(1)).abs().mean(dim=2)  # [B,N,H,W]
    lik = (pi / (2.0 * sigma) * torch.exp(-err / sigma)).sum(dim=1)
    return -torch.log(lik + MLL_EPS)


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
