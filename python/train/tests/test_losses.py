"""MLL, smoothness, L1 and the perceptual loss against hand-computed values."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from planedepth_train.config import Config
from planedepth_train.losses import MLL_EPS, VGGPerceptual, build_perceptual, l1_loss, smooth_loss
from tests.reference.stereo import mll_map

torch.set_num_threads(1)


def test_mll_hand_computed() -> None:
    # one pixel, two planes; plane images differ from the target by known amounts
    target = torch.tensor([0.5, 0.5, 0.5]).view(1, 3, 1, 1)
    rgb = torch.tensor([[0.5, 0.8, 0.2], [0.9, 0.9, 0.9]]).view(1, 2, 3, 1, 1)
    pi = torch.tensor([0.25, 0.75]).view(1, 2, 1, 1)
    sigma = torch.tensor([0.1, 0.5]).view(1, 2, 1, 1)
    e0, e1 = (0.0 + 0.3 + 0.3) / 3, 0.4  # mean over RGB of |I_i - I_r|
    lik = 0.25 / 0.2 * math.exp(-e0 / 0.1) + 0.75 / 1.0 * math.exp(-e1 / 0.5)
    got = mll_map(rgb, target, pi, sigma)
    assert got.shape == (1, 1, 1)
    assert got.item() == pytest.approx(-math.log(lik + MLL_EPS), rel=1e-6)


def test_mll_can_be_negative_and_is_bounded() -> None:
    # perfect reconstruction, sigma at its floor: -log(1/(2*0.01) + 1e-7)
    t = torch.rand(1, 3, 2, 2)
    got = mll_map(t.unsqueeze(1), t, torch.ones(1, 1, 2, 2), torch.full((1, 1, 2, 2), 0.01))
    assert torch.allclose(got, torch.full_like(got, -math.log(50.0 + MLL_EPS)))


def test_smoothness_hand_computed_and_left_border_excluded() -> None:
    w = 10
    disp = torch.zeros(1, 1, 2, w)
    disp[..., 0] = 5.0  # a step inside the excluded left 20 % (columns 0, 1): no penalty
    img = torch.zeros(1, 3, 2, w)
    assert smooth_loss(disp, img, 2.0, 0.2).item() == 0.0
    disp = torch.arange(float(w)).view(1, 1, 1, w).expand(1, 1, 2, w).contiguous()  # ramp, slope 1
    img[..., 5:] = 1.0  # an image edge between columns 4 and 5
    # columns 2..9 remain: 7 x-gradients of 1, one of them at the edge weighted exp(-2 * 1)
    expect_x = (6 + math.exp(-2.0)) / 7
    assert smooth_loss(disp, img, 2.0, 0.2).item() == pytest.approx(expect_x, rel=1e-6)


def test_l1_is_mean_absolute_difference() -> None:
    a, b = torch.zeros(1, 3, 2, 2), torch.full((1, 3, 2, 2), 0.25)
    assert l1_loss(a, b).item() == pytest.approx(0.25)


def test_perceptual_off_without_weights(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level("WARNING"):
        assert build_perceptual(Config.preset("tiny")) is None
    assert "perceptual loss OFF" in caplog.text


def test_perceptual_with_weights_file(tmp_path: Path) -> None:
    from torchvision.models.vgg import cfgs, make_layers

    torch.manual_seed(0)
    feats = make_layers(cfgs["E"])[:19]  # the first 19 modules of torchvision's vgg19().features
    path = tmp_path / "vgg19_partial.pth"
    torch.save({f"features.{k}": v for k, v in feats.state_dict().items()}, path)
    pc = VGGPerceptual(path)
    x = torch.rand(1, 3, 32, 32)
    assert pc(x, x).item() == 0.0
    y = torch.rand(1, 3, 32, 32, requires_grad=True)
    loss = pc(y, x)
    loss.backward()
    assert loss.item() > 0 and y.grad is not None and y.grad.abs().sum() > 0
    assert all(not p.requires_grad for p in pc.parameters())
    bad = tmp_path / "bad.pth"
    torch.save({"x": torch.zeros(1)}, bad)
    with pytest.raises(ValueError, match="bad.pth"):
        VGGPerceptual(bad)
