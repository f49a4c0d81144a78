"""Pose network for monocular / MS training (monodepth2 `ResnetEncoder(num_input_images=2)` +
`PoseDecoder`, with the PlaneDepth NPE of the crop grid at the decoder input; paper supplement
"Monocular Training Results", table row "NPE").

`pose_net(frame_a, frame_b, grid) -> (axisangle [B,3], translation [B,3])`: the motion of the
ORIGINAL (uncropped) camera from a to b, X_b = R X_a + t (metres). R_C is applied afterwards
(`warp_mono.rectify_pose`).
"""

from __future__ import annotations

import torch
from torch import nn
from torchvision import models as tvm

from .npe import NeuralPositionalEncoding, resize_like

#: Output scales (monodepth2 multiplies both by 0.01; metric translations need a larger one).
ROT_SCALE = 0.01
TRANS_SCALE = 0.1


class PoseNet(nn.Module):
    """ResNet-18 on two stacked frames (6 channels), 1x1 squeeze + three convs + global mean."""

    def __init__(self, num_ep: int = 8, use_npe: bool = True) -> None:
        super().__init__()
        net = tvm.resnet18(weights=None)
        # monodepth2: the first conv takes 2 images (6 channels); with ImageNet weights these
        # are the RGB filters repeated and halved. Random init here.
        net.conv1 = nn.Conv2d(6, 64, kernel_size=7, stride=2, padding=3, bias=False)
        del net.fc
        self.encoder = net
        self.npe = NeuralPositionalEncoding(num_ep) if use_npe else None
        cin = 512 + (num_ep if use_npe else 0)
        self.squeeze = nn.Conv2d(cin, 256, 1)
        self.convs = nn.Sequential(
            nn.Conv2d(256, 256, 3, padding=1),
            nn.ReLU(),
            nn.Conv2d(256, 256, 3, padding=1),
            nn.ReLU(),
            nn.Conv2d(256, 6, 1),
        )
        self.relu = nn.ReLU()

    def forward(
        self, frame_a: torch.Tensor, frame_b: torch.Tensor, grid: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        e = self.encoder
        x = (torch.cat([frame_a, frame_b], dim=1) - 0.45) / 0.225
        x = e.maxpool(e.relu(e.bn1(e.conv1(x))))
        x = e.layer4(e.layer3(e.layer2(e.layer1(x))))
        if self.npe is not None:
            x = torch.cat([x, resize_like(self.npe(grid), x)], dim=1)
        out = self.convs(self.relu(self.squeeze(x))).mean(dim=(2, 3))  # global average pooling
        return ROT_SCALE * out[:, :3], TRANS_SCALE * out[:, 3:]


def rotation_from_axisangle(aa: torch.Tensor) -> torch.Tensor:
    """Rodrigues: [B,3] axis * angle -> [B,3,3] rotation."""
    angle = aa.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    axis = aa / angle
    x, y, z = axis.unbind(-1)
    zero = torch.zeros_like(x)
    kx = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).view(-1, 3, 3)
    s, c = torch.sin(angle)[..., None], torch.cos(angle)[..., None]
    eye = torch.eye(3, dtype=aa.dtype, device=aa.device).expand_as(kx)
    return eye + s * kx + (1.0 - c) * (kx @ kx)


def pose_from_parameters(aa: torch.Tensor, tr: torch.Tensor, invert: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """(R, t) of the predicted motion, or of its inverse (monodepth2 `transformation_from_parameters`)."""
    r = rotation_from_axisangle(aa)
    if not invert:
        return r, tr
    rt = r.transpose(1, 2)
    return rt, -(rt @ tr.unsqueeze(-1)).squeeze(-1)


def pose_to_target_source(
    pose_net: nn.Module, target: torch.Tensor, source: torch.Tensor, grid: torch.Tensor, frame_id: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """(R, t) with X_source = R X_target + t, monodepth2 ordering: frame_id < 0 feeds
    (source, target) and inverts, frame_id > 0 feeds (target, source)."""
    if frame_id < 0:
        aa, tr = pose_net(source, target, grid)
        return pose_from_parameters(aa, tr, invert=True)
    aa, tr = pose_net(target, source, grid)
    return pose_from_parameters(aa, tr, invert=False)


def build_pose_net(num_ep: int = 8, use_npe: bool = True) -> PoseNet:
    """The pose network (NPE on by default, as the paper's best MS row)."""
    return PoseNet(num_ep, use_npe)
