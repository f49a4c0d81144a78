"""Auto-mask, minimum reprojection and the mono loss on an exactly warped textured plane."""

from __future__ import annotations

import torch

from planedepth_train import warp_mono as hw
from planedepth_train.config import Config
from planedepth_train.mono import auto_mask, identity_loss, mixture_parts, reprojection_loss, scale_report

torch.set_num_threads(1)
H, W, SHIFT = 32, 96, 4


def texture(seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    coarse = torch.rand(1, 3, H // 2, (W + 2 * SHIFT) // 2, generator=g)
    return torch.nn.functional.interpolate(coarse, size=(H, W + 2 * SHIFT), mode="bilinear", align_corners=True)


def one_plane_scene() -> tuple[torch.Tensor, ...]:
    """Fronto-parallel plane at the depth whose stereo disparity is SHIFT px; the source camera sits
    0.54 m to the right, so its image is the reference shifted left by SHIFT px (exact)."""
    tex = texture()
    target, source = tex[..., SHIFT : SHIFT + W], tex[..., 2 * SHIFT : 2 * SHIFT + W]
    k = hw.intrinsics(1, H, W, target)
    n = torch.tensor([[[0.0, 0.0, 1.0]]])
    delta = torch.tensor([[0.54 * 0.58 * W / SHIFT]])
    return target, source, k, n, delta


def losses_for(target, source, k, n, delta, r, t):
    xy, valid = hw.map_pixels(k, r, t, n, delta, H, W)
    pi, sig = mixture_parts(torch.zeros(1, 1, H, W), torch.full((1, 1, H, W), 0.1), torch.ones(1, 1, H, W))
    return reprojection_loss(target, source, pi, sig, xy, valid), identity_loss(target, source, pi, sig)


def test_automask_is_one_where_frames_differ_and_the_warp_explains_them() -> None:
    target, source, k, n, delta = one_plane_scene()
    eye = torch.eye(3)[None]
    # X_s = X_t - (B, 0, 0): source pixel x - SHIFT, i.e. source(x - SHIFT) = target(x)
    rep, idl = losses_for(target, source, k, n, delta, eye, torch.tensor([[-0.54, 0.0, 0.0]]))
    m = auto_mask(rep[:, None], idl[:, None])
    inner = m[:, :, SHIFT + 1 :]  # left columns sample outside the source (border padding)
    assert float(inner.mean()) > 0.95, float(inner.mean())
    assert float(rep[:, :, SHIFT + 1 :].max()) < float(idl[:, :, SHIFT + 1 :].mean())


def test_automask_is_zero_on_a_static_copy() -> None:
    target, _, k, n, delta = one_plane_scene()
    eye = torch.eye(3)[None]
    for t in ([0.0, 0.0, 0.0], [-0.54, 0.0, 0.0], [0.1, 0.0, 0.7]):  # whatever the (wrong) pose
        rep, idl = losses_for(target, target.clone(), k, n, delta, eye, torch.tensor([t]))
        assert float(auto_mask(rep[:, None], idl[:, None]).sum()) == 0.0, t


def test_minimum_reprojection_picks_the_better_source() -> None:
    rep = torch.tensor([[[[1.0, 5.0]], [[3.0, 2.0]]]])  # [B=1,S=2,H=1,W=2]
    ident = torch.tensor([[[[2.0, 1.0]], [[9.0, 9.0]]]])
    assert torch.equal(rep.min(dim=1).values, torch.tensor([[[1.0, 2.0]]]))
    assert torch.equal(auto_mask(rep, ident), torch.tensor([[[1.0, 0.0]]]))


def test_scale_report_names_the_option() -> None:
    base = Config.preset("tiny")
    assert "pose prior" in scale_report(base.override(["mode=mono", "mono_scale=pose_prior"]))
    assert "ground planes" in scale_report(base.override(["mode=mono", "mono_scale=ground"]))
    assert "stereo baseline" in scale_report(base.override(["mode=ms"]))
