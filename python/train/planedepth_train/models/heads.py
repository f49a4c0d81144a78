"""Output heads: plane logits, Laplace scales and per-image plane residuals."""

from __future__ import annotations

import torch
from torch import nn


class Conv3x3(nn.Module):
    """Reflection-padded 3x3 convolution (monodepth2 `Conv3x3`)."""

    def __init__(self, in_ch: int, out_ch: int) -> None:
        super().__init__()
        self.pad = nn.ReflectionPad2d(1)
        self.conv = nn.Conv2d(in_ch, out_ch, 3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(self.pad(x))


class ConvBlock(nn.Module):
    """Conv3x3 + ELU (monodepth2 `ConvBlock`)."""

    def __init__(self, in_ch: int, out_ch: int) -> None:
        super().__init__()
        self.conv = Conv3x3(in_ch, out_ch)
        self.act = nn.ELU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.conv(x))


class PlaneHeads(nn.Module):
    """`dispconv` (raw logits), `sigmaconv` (sigmoid, clamp [0.01, 1]) and `residualconv`.

    The residual head is Conv1x1 -> global average pool -> Conv1x1 -> sigmoid - 0.5: one offset
    per plane and image, in (-0.5, 0.5), added to the plane index (paper Eq. 2-3, r_i).

    `fast` (the training fast path): while training, the two 3x3 heads share one reflection pad
    of their input, the residual head pools before its first 1x1 convolution (the mean of a
    1x1 convolution is the 1x1 convolution of the mean, so only the order of float sums
    changes) and sigma's clamp is `clamp_min(0.01)` (a sigmoid
    never exceeds 1, so values and gradients are the same as `clamp(0.01, 1)`). Evaluation
    and export always use the official order.
    """

    def __init__(self, in_ch: int, n_planes: int, residual: bool = True, fast: bool = False) -> None:
        super().__init__()
        self.n_planes = n_planes
        self.fast = fast
        self.dispconv = Conv3x3(in_ch, n_planes)
        self.sigmaconv = Conv3x3(in_ch, n_planes)
        self.residual = residual
        if residual:
            self.residualconv = nn.Sequential(
                nn.Conv2d(in_ch, in_ch, 1), nn.AdaptiveAvgPool2d(1), nn.Conv2d(in_ch, n_planes, 1)
            )

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        fast = self.fast and self.training
        if fast:  # one reflection pad for both 3x3 heads (the same padded values)
            xp = self.dispconv.pad(x)
            logits, s = self.dispconv.conv(xp), torch.sigmoid(self.sigmaconv.conv(xp))
        else:
            logits, s = self.dispconv(x), torch.sigmoid(self.sigmaconv(x))
        sigma = s.clamp_min(0.01) if fast else s.clamp(0.01, 1.0)
        if self.residual and fast:
            conv0, _, conv1 = self.residualconv
            residual = torch.sigmoid(conv1(conv0(x.mean((2, 3), keepdim=True)))).flatten(1) - 0.5
        elif self.residual:
            residual = torch.sigmoid(self.residualconv(x)).flatten(1) - 0.5
        else:
            residual = x.new_zeros(x.shape[0], self.n_planes)
        return logits, sigma, residual
