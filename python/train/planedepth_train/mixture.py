"""Laplace-mixture composition of plane disparities (paper Eq. 4; official `DepthDecoder`).

`compose_official` is what the authors' code does at training and at inference: masked logits
(masked planes get logit 0), pi = softmax, weights w_i ~ mask_i pi_i / sigma_i (each Laplace
component's peak height), disp = sum_i w_i d_i. `compose_paper` is Eq. 4 (the O(N^2) mixture
density evaluated at each plane), kept for comparison.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .config import KITTI_FX_NORM

SIGMA_MIN, SIGMA_MAX = 0.01, 1.0
#: The official code's nominal stereo baseline ("net units"); metric = 5.4 x net.
NET_BASELINE = 0.1


@dataclass(frozen=True)
class PlaneMixture:
    """The network's Laplace mixture over the planes: raw logits and sigma [B,N,H,W], and the
    plane disparities and masks, per pixel [B,N,H,W] or per row [B,N,H,1] (`planes.plane_rows`)."""

    logits: torch.Tensor
    sigma: torch.Tensor
    disp: torch.Tensor
    mask: torch.Tensor


def official_weights(
    logits: torch.Tensor, sigma: torch.Tensor, mask: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """(pi, w) [B,N,H,W]: softmax of the masked logits and the normalised peak-height weights
    (sigma is clamped to [0.01, 1], a no-op for the network's own sigma)."""
    pi = torch.softmax(logits * mask, dim=1)
    w = pi / sigma.clamp(SIGMA_MIN, SIGMA_MAX) * mask
    return pi, w / w.sum(dim=1, keepdim=True)


def compose_official(
    logits: torch.Tensor, sigma: torch.Tensor, disp: torch.Tensor, mask: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """(disp [B,1,H,W], weights [B,N,H,W]) from RAW logits, sigma, plane disp and mask."""
    _, w = official_weights(logits, sigma, mask)
    return (w * disp).sum(dim=1, keepdim=True), w


def compose_paper(
    logits: torch.Tensor, sigma: torch.Tensor, disp: torch.Tensor, mask: torch.Tensor, width: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Paper Eq. 4 in (net) depth space D_i = 0.1 f_x W / d_i:
    p_i = sum_j pi_j exp(-|D_i - D_j| / s_j) / (2 s_j) over unmasked j, D = sum p_i D_i / sum p_i.
    Returns (disp [B,1,H,W] of the composed depth, normalised p [B,N,H,W]). O(N^2) memory."""
    pi = torch.softmax(logits * mask, dim=1) * mask
    s = sigma.clamp(SIGMA_MIN, SIGMA_MAX)
    depth = NET_BASELINE * KITTI_FX_NORM * width / disp
    diff = (depth.unsqueeze(2) - depth.unsqueeze(1)).abs()  # [B, i, j, H, W]
    comp = (pi / (2.0 * s)).unsqueeze(1) * torch.exp(-diff / s.unsqueeze(1))
    p = comp.sum(dim=2) * mask
    p = p / p.sum(dim=1, keepdim=True)
    dhat = (p * depth).sum(dim=1, keepdim=True)
    return NET_BASELINE * KITTI_FX_NORM * width / dhat, p


def ground_probability(weights: torch.Tensor, n_vertical: int) -> torch.Tensor:
    """Sum of the ground-plane weights [B,1,H,W] (planes n_vertical..N-1)."""
    return weights[:, n_vertical:].sum(dim=1, keepdim=True)


def max_mixture_probability(weights: torch.Tensor) -> torch.Tensor:
    """MMP per pixel [B,1,H,W]: max_i w_i of normalised weights (supplement Sec. 3.3)."""
    return weights.max(dim=1, keepdim=True).values


def disp_to_depth(
    disp: torch.Tensor, width: int, fs: torch.Tensor | float = 1.0, baseline: float = 0.54
) -> torch.Tensor:
    """Metric depth from pixel disparity at network width W: B f_x W / disp / f_s."""
    if isinstance(fs, torch.Tensor):
        fs = fs.view(-1, *([1] * (disp.dim() - 1)))
    return baseline * KITTI_FX_NORM * width / disp / fs
