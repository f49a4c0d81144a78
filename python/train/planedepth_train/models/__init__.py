"""The PlaneDepth network: ResNet encoder, NPE, decoder (+ DenseASPP) and plane heads."""

from __future__ import annotations

import torch
from torch import nn

from ..config import Config
from ..speed import span
from .decoder import PlaneDecoder
from .encoder import ResnetEncoder
from .heads import PlaneHeads
from .npe import NeuralPositionalEncoding

__all__ = ["PlaneDepthNet", "build_model"]


class PlaneDepthNet(nn.Module):
    """`model(image, grid) -> (logits, sigma, residual)` (the exported graph's outputs too).

    image [B,3,H,W] in [0,1]; grid [B,2,H,W] (original-image coordinates of each pixel);
    logits [B,N,H,W] raw (mask not applied); sigma [B,N,H,W] in [0.01, 1]; residual [B,N].
    """

    def __init__(self, cfg: Config) -> None:
        super().__init__()
        self.encoder = ResnetEncoder(cfg.encoder_layers, cfg.pretrained)
        self.npe = NeuralPositionalEncoding(cfg.num_ep) if cfg.use_npe else None
        self.decoder = PlaneDecoder(
            self.encoder.num_ch_enc,
            tuple(cfg.dec_channels),
            cfg.num_ep if cfg.use_npe else 0,
            cfg.use_denseaspp,
        )
        fast = cfg.kernel == "fused"  # the training fast path (heads.PlaneHeads `fast`)
        self.heads = PlaneHeads(self.decoder.out_channels, cfg.n_planes, cfg.plane_residual, fast)

    def forward(self, image: torch.Tensor, grid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        with span("encoder"):
            feats = self.encoder(image)
        with span("decoder"):
            npe = self.npe(grid) if self.npe is not None else None
            x = self.decoder(feats, npe)
        with span("heads"):
            if torch.is_autocast_enabled(x.device.type):  # heads in fp32: logits reach 20-30
                with torch.autocast(x.device.type, enabled=False):
                    return self.heads(x.float())
            return self.heads(x)


def build_model(cfg: Config) -> PlaneDepthNet:
    """Build the network described by `cfg` (random init unless `cfg.pretrained` is set)."""
    return PlaneDepthNet(cfg.validate())
