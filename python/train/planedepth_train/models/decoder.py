"""monodepth2-style decoder with NPE inputs and DenseASPP (official `networks/depth_decoder.py`)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .denseaspp import DenseASPP
from .heads import ConvBlock
from .npe import resize_like


class PlaneDecoder(nn.Module):
    """Five up-blocks (i = 4..0): upconv(i,0) -> nearest x2 -> concat skip + NPE -> upconv(i,1).

    NPE features are concatenated to the /32 bottleneck and to the inputs of upconv(i,1) for
    i = 4..1 (/16 ... /2). DenseASPP follows upconv(4,1) at /16. Output: one 16-channel map at
    full resolution (the heads sit on it).
    """

    def __init__(
        self,
        num_ch_enc: list[int],
        num_ch_dec: tuple[int, ...] = (16, 32, 64, 128, 256),
        num_ep: int = 0,
        use_denseaspp: bool = True,
    ) -> None:
        super().__init__()
        self.num_ep = num_ep
        self.num_ch_dec = list(num_ch_dec)
        up0: list[nn.Module] = []
        up1: list[nn.Module] = []
        for i in range(4, -1, -1):
            cin = num_ch_enc[-1] + num_ep if i == 4 else self.num_ch_dec[i + 1]
            up0.append(ConvBlock(cin, self.num_ch_dec[i]))
            cin = self.num_ch_dec[i] + (num_ch_enc[i - 1] + num_ep if i > 0 else 0)
            up1.append(ConvBlock(cin, self.num_ch_dec[i]))
        # stored in order i = 4, 3, 2, 1, 0
        self.upconv0 = nn.ModuleList(up0)
        self.upconv1 = nn.ModuleList(up1)
        self.aspp = DenseASPP(self.num_ch_dec[4]) if use_denseaspp else None

    @property
    def out_channels(self) -> int:
        return self.num_ch_dec[0]

    def forward(self, feats: list[torch.Tensor], npe: torch.Tensor | None) -> torch.Tensor:
        x = feats[-1]
        if npe is not None:
            x = torch.cat([x, resize_like(npe, x)], dim=1)
        for k, i in enumerate(range(4, -1, -1)):
            x = self.upconv0[k](x)
            x = F.interpolate(x, scale_factor=2.0, mode="nearest")
            if i > 0:
                parts = [x, feats[i - 1]]
                if npe is not None:
                    parts.append(resize_like(npe, x))
                x = torch.cat(parts, dim=1)
            x = self.upconv1[k](x)
            if i == 4 and self.aspp is not None:
                x = self.aspp(x)
        return x
