"""ResNet encoder (official `networks/resnet_encoder.py`, torchvision definitions)."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn
from torchvision import models as tvm

_BUILDERS = {18: tvm.resnet18, 34: tvm.resnet34, 50: tvm.resnet50, 101: tvm.resnet101, 152: tvm.resnet152}


class ResnetEncoder(nn.Module):
    """The five ResNet feature maps at /2, /4, /8, /16, /32.

    The input is an image in [0, 1]; it is normalised with (x - 0.45) / 0.225 inside, as in the
    official encoder. Random init unless `pretrained` names a torchvision ImageNet state_dict.
    """

    def __init__(self, num_layers: int, pretrained: str = "") -> None:
        super().__init__()
        if num_layers not in _BUILDERS:
            raise ValueError(f"ResNet-{num_layers} is not a torchvision ResNet")
        self.encoder = _BUILDERS[num_layers](weights=None)
        if pretrained:
            load_torchvision_weights(self.encoder, Path(pretrained))
        del self.encoder.fc
        expansion = 4 if num_layers >= 50 else 1
        self.num_ch_enc = [64, 64 * expansion, 128 * expansion, 256 * expansion, 512 * expansion]

    def forward(self, image: torch.Tensor) -> list[torch.Tensor]:
        e = self.encoder
        x = (image - 0.45) / 0.225
        f0 = e.relu(e.bn1(e.conv1(x)))
        f1 = e.layer1(e.maxpool(f0))
        f2 = e.layer2(f1)
        f3 = e.layer3(f2)
        f4 = e.layer4(f3)
        return [f0, f1, f2, f3, f4]


def load_torchvision_weights(net: nn.Module, path: Path) -> None:
    """Load an ImageNet state_dict saved from torchvision (the `fc.*` keys are optional)."""
    if not path.is_file():
        raise FileNotFoundError(f"pretrained weights {path} not found")
    from ..checkpoint import safe_torch_load  # (checkpoint imports models)

    state = safe_torch_load(path, "pretrained weights")
    if isinstance(state, dict) and "state_dict" in state:
        state = state["state_dict"]
    missing, unexpected = net.load_state_dict(state, strict=False)
    missing = [k for k in missing if not k.startswith("fc.")]
    if missing or unexpected:
        raise ValueError(
            f"{path}: not a matching torchvision state_dict (missing {missing[:4]}, unexpected {list(unexpected)[:4]})"
        )
