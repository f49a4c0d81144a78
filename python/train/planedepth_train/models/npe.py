"""Neural positional encoding of the crop grid (official `epconv`, from PLADE-Net)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class NeuralPositionalEncoding(nn.Module):
    """Conv1x1(2 -> 16) -> ELU -> Conv1x1(16 -> num_ep) -> ELU on the [B, 2, H, W] grid."""

    def __init__(self, num_ep: int = 8) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Conv2d(2, 16, 1), nn.ELU(), nn.Conv2d(16, num_ep, 1), nn.ELU())

    def forward(self, grid: torch.Tensor) -> torch.Tensor:
        return self.net(grid)


def resize_like(x: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """Bilinear (align_corners=True) resize of `x` to the spatial size of `ref`."""
    if x.shape[-2:] == ref.shape[-2:]:
        return x
    return F.interpolate(x, size=ref.shape[-2:], mode="bilinear", align_corners=True)
