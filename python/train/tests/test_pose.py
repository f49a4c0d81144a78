"""Pose network: shapes, NPE input actually used, Rodrigues rotation, monodepth2 frame ordering."""

from __future__ import annotations

import math

import torch
from torch import nn

from planedepth_train import rectify
from planedepth_train.models.pose import build_pose_net, pose_to_target_source, rotation_from_axisangle

torch.set_num_threads(1)


def test_pose_net_shapes_and_npe_input() -> None:
    torch.manual_seed(0)
    net = build_pose_net(8, use_npe=True).eval()
    assert net.encoder.conv1.in_channels == 6
    a, b = torch.rand(2, 3, 64, 128), torch.rand(2, 3, 64, 128)
    full = rectify.full_grid(2, 64, 128)
    crop = rectify.crop_grid(96, 192, 40, 20, 64, 128).expand(2, 2, 64, 128)
    with torch.no_grad():
        aa, t = net(a, b, full)
        aa2, t2 = net(a, b, crop)
    assert aa.shape == (2, 3) and t.shape == (2, 3)
    assert not torch.allclose(t, t2)  # the crop grid reaches the decoder through the NPE
    assert build_pose_net(8, use_npe=False).squeeze.in_channels == 512


def test_rotation_from_axisangle_is_rodrigues() -> None:
    theta = 0.3
    r = rotation_from_axisangle(torch.tensor([[0.0, theta, 0.0]], dtype=torch.float64))[0]
    want = torch.tensor(
        [[math.cos(theta), 0, math.sin(theta)], [0, 1, 0], [-math.sin(theta), 0, math.cos(theta)]], dtype=torch.float64
    )
    assert torch.allclose(r, want, atol=1e-12)
    r = rotation_from_axisangle(torch.tensor([[0.1, -0.2, 0.05]], dtype=torch.float64))[0]
    assert torch.allclose(r @ r.T, torch.eye(3, dtype=torch.float64), atol=1e-12)
    assert math.isclose(float(torch.linalg.det(r)), 1.0, abs_tol=1e-12)
    # zero rotation stays exactly the identity (no 0/0)
    assert torch.equal(rotation_from_axisangle(torch.zeros(1, 3)), torch.eye(3)[None])


class FixedPose(nn.Module):
    """Always predicts the same motion a -> b."""

    def forward(self, a: torch.Tensor, b: torch.Tensor, grid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        n = a.shape[0]
        return torch.tensor([[0.0, 0.2, 0.0]]).expand(n, 3), torch.tensor([[0.1, 0.0, -0.8]]).expand(n, 3)


def test_previous_frame_pose_is_inverted() -> None:
    img, grid = torch.zeros(1, 3, 4, 4), torch.zeros(1, 2, 4, 4)
    r1, t1 = pose_to_target_source(FixedPose(), img, img, grid, 1)
    rm, tm = pose_to_target_source(FixedPose(), img, img, grid, -1)
    x = torch.tensor([0.5, -0.3, 7.0])
    # frame -1: the net gives the motion (t-1 -> t); we need t -> t-1, its inverse
    y = r1[0] @ x + t1[0]
    assert torch.allclose(rm[0] @ y + tm[0], x, atol=1e-6)


def test_batched_poses_match_per_source_calls_and_the_prior_fixes_norms() -> None:
    from planedepth_train.config import Config
    from planedepth_train.mono import predict_poses

    torch.manual_seed(1)
    net = build_pose_net(8).eval()
    batch = {
        "aug_l": torch.rand(2, 3, 64, 128),
        "seq_aug_l": torch.rand(2, 2, 3, 64, 128),
        "grid": rectify.full_grid(2, 64, 128),
        "t_norm": torch.tensor([[0.7, 0.8], [1.1, 0.9]]),
    }
    with torch.no_grad():
        poses = predict_poses(net, batch, Config.preset("tiny").override(["mode=ms"]))
        for j, pose in enumerate(poses):
            r, t = pose_to_target_source(net, batch["aug_l"], batch["seq_aug_l"][:, j], batch["grid"], pose.frame_id)
            assert torch.allclose(pose.r, r, atol=1e-5) and torch.allclose(pose.t, t, atol=1e-6)
        mono = predict_poses(net, batch, Config.preset("tiny").override(["mode=mono", "mono_scale=pose_prior"]))
    for j, pose in enumerate(mono):
        assert torch.allclose(pose.t.norm(dim=-1), batch["t_norm"][:, j], atol=1e-6)
        assert torch.allclose(
            pose.t / pose.t.norm(dim=-1, keepdim=True), poses[j].t / poses[j].t.norm(dim=-1, keepdim=True), atol=1e-5
        )
