"""Laplace-mixture composition of plane disparities (paper Eq. 4; official `DepthDecoder`).

`compose_official` is what the authors' code does at training and at inference: masked logits
(masked planes get logit 0), pi = softmax, weights w_i ~ mask_i pi_i / sigma_i (each Laplace
component's peak height), disp = sum_i w_i d_i. `compose_paper` is Eq. 4 (the O(N^2) mixture
density evaluated at each plane), kept for comparison.
"""

from __future__ import annotations

import torch

from .config import KITTI_FX_NORM


def official_weights(
    logits: torch.Tensor, sigma: torch.Tensor, mask: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """(pi, w) [B,N,H,W]: softmax of the masked logits and the normalised peak-height weights."""
    pi = torch.softmax(logits * mask, dim=1)
    w = pi / sigma * mask
    return pi, w / w.sum(dim=1, keepdim=True)


def compose_official(
    logits: torch.Tensor, sigma: torch.Tensor, disp: torch.Tensor, mask: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """(disp [B,1,H,W], weights [B,N,H,W]) from RAW logits, sigma, plane disp and mask."""
    _, w = official_weights(logits, sigma, mask)
    return (w * disp).sum(dim=1, keepdim=True), w


def compose_paper(
    logits: torch.Tensor, sigma: torch.Tensor, disp: torch.Tensor, mask: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Paper Eq. 4 in disparity space: p_i = sum_j pi_j exp(-|d_i - d_j| / s_j) / (2 s_j)."""
    pi = torch.softmax(logits * mask, dim=1)
    diff = (disp.unsqueeze(1) - disp.unsqueeze(2)).abs()  # [B, j, i, H, W]
    comp = pi.unsqueeze(2) * torch.exp(-diff / sigma.unsqueeze(2)) / (2.0 * sigma.unsqueeze(2))
    p = comp.sum(dim=1) * mask
    w = p / p.sum(dim=1, keepdim=True)
    return (w * disp).sum(dim=1, keepdim=True), w


def max_mixture_probability(weights: torch.Tensor) -> torch.Tensor:
    """MMP per pixel [B,1,H,W]: max_i w_i of normalised weights (supplement Sec. 3.3)."""
    return weights.max(dim=1, keepdim=True).values


def disp_to_depth(disp: torch.Tensor, width: int, fs: torch.Tensor | float = 1.0, baseline: float = 0.54) -> torch.Tensor:
    """Metric depth from pixel disparity at network width W: B f_x W / disp / f_s."""
    if isinstance(fs, torch.Tensor):
        fs = fs.view(-1, *([1] * (disp.dim() - 1)))
    return baseline * KITTI_FX_NORM * width / disp / fs
