"""DenseASPP after the /16 decoder block (official `networks/denseaspp.py`, Yang et al. 2018)."""

from __future__ import annotations

import torch
from torch import nn

#: BatchNorm momentum of the original DenseASPP code, kept by PlaneDepth.
BN_MOMENTUM = 0.0003


class _AsppBlock(nn.Sequential):
    def __init__(self, in_ch: int, mid_ch: int, out_ch: int, dilation: int, bn_start: bool) -> None:
        layers: list[nn.Module] = []
        if bn_start:
            layers.append(nn.BatchNorm2d(in_ch, momentum=BN_MOMENTUM))
        layers += [
            nn.ReLU(inplace=False),
            nn.Conv2d(in_ch, mid_ch, 1),
            nn.BatchNorm2d(mid_ch, momentum=BN_MOMENTUM),
            nn.ReLU(inplace=False),
            nn.Conv2d(mid_ch, out_ch, 3, dilation=dilation, padding=dilation),
            nn.Dropout2d(0.1),
        ]
        super().__init__(*layers)


class DenseASPP(nn.Module):
    """Five densely connected dilated blocks (3, 6, 12, 18, 24); 256 -> 896 -> 256 channels.

    The official function: the concatenated input is ReLU(x) (see `forward`).
    """

    def __init__(
        self, channels: int = 256, mid: int = 512, growth: int = 128, dilations: tuple[int, ...] = (3, 6, 12, 18, 24)
    ) -> None:
        super().__init__()
        self.blocks = nn.ModuleList(
            _AsppBlock(channels + i * growth, mid, growth, d, bn_start=i > 0) for i, d in enumerate(dilations)
        )
        total = channels + len(dilations) * growth
        self.project = nn.Sequential(nn.Dropout2d(0.1), nn.Conv2d(total, channels, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # The official first block (`ASPP_3`, no leading BatchNorm) starts with
        # `ReLU(inplace=True)` on its input, so the input itself becomes ReLU(x) and every later
        # concatenation carries ReLU(x), not x. Reproduced here (the block's own ReLU is then a
        # no-op); without it official weights give a 6-7 % different disparity.
        x = torch.relu(x)
        for block in self.blocks:
            x = torch.cat([block(x), x], dim=1)  # new feature in front, as in DenseASPP
        return self.project(x)
