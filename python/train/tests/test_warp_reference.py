"""Disparity-shift warping: constant planes are pixel shifts; ground planes shift row by row."""

from __future__ import annotations

import torch

from planedepth_train.warp_reference import shift_sample
from tests.reference.stereo import mll_map, reconstruct_right

torch.set_num_threads(1)


def test_constant_disparity_is_a_pixel_shift() -> None:
    g = torch.Generator().manual_seed(0)
    src = torch.rand(2, 3, 4, 8, 12, generator=g)
    disp = torch.stack([torch.full((8, 12), float(d)) for d in (0, 2, 5)])[None].expand(2, 3, 8, 12)
    out = shift_sample(src, disp)
    for i, d in enumerate((0, 2, 5)):
        assert torch.allclose(out[:, i, :, :, : 12 - d], src[:, i, :, :, d:], atol=1e-6)
        if d:
            assert out[:, i, :, :, 12 - d :].abs().max() == 0  # zeros padding outside the image
    back = shift_sample(out, disp, -1.0)
    assert torch.allclose(back[:, 2, :, :, 5:], src[:, 2, :, :, 5:], atol=1e-6)


def test_fractional_disparity_interpolates_linearly() -> None:
    src = torch.arange(10.0).view(1, 1, 1, 1, 10).expand(1, 1, 1, 3, 10)
    out = shift_sample(src, torch.full((1, 1, 3, 10), 1.25))
    assert torch.allclose(out[0, 0, 0, :, :8], torch.arange(8.0) + 1.25, atol=1e-5)
    # column 8 samples x = 9.25: 0.75 of the last pixel (9) and 0.25 of the zero padding
    assert abs(out[0, 0, 0, 0, 8].item() - 9.0 * 0.75) < 1e-5
    assert out[0, 0, 0, 0, 9].item() == 0.0


def test_row_dependent_disparity_shifts_each_row() -> None:
    src = torch.rand(1, 1, 3, 5, 16, generator=torch.Generator().manual_seed(1))
    disp = torch.arange(5.0).view(1, 1, 5, 1).expand(1, 1, 5, 16)  # row r shifted by r px
    out = shift_sample(src, disp)
    for r in range(5):
        assert torch.allclose(out[0, 0, :, r, : 16 - r], src[0, 0, :, r, r:], atol=1e-6)


def test_reconstruction_with_one_plane_selected() -> None:
    left = torch.rand(1, 3, 6, 20, generator=torch.Generator().manual_seed(2))
    n = 3
    disp = torch.tensor([1.0, 3.0, 7.0]).view(1, n, 1, 1).expand(1, n, 6, 20).contiguous()
    logits = torch.full((1, n, 6, 20), -20.0)
    logits[:, 1] = 20.0
    sigma = torch.full((1, n, 6, 20), 0.3)
    rec = reconstruct_right(left, logits, sigma, disp, torch.ones_like(disp))
    assert rec.rgb_planes.shape == (1, n, 3, 6, 20)
    assert torch.allclose(rec.rgb[..., :17], left[..., 3:], atol=1e-5)
    assert torch.allclose(rec.weights.sum(1), torch.ones(1, 6, 20))
    # a masked plane: logit 0 and sigma clamped to 0.01 there (official quirk), black colour
    mask = torch.ones_like(disp)
    mask[:, 2] = 0.0
    rec = reconstruct_right(left, logits, sigma, disp, mask)
    assert rec.rgb_planes[:, 2].abs().max() == 0 and torch.allclose(rec.sigma[:, 2], torch.full((1, 6, 20), 0.01))


def test_chunked_photometric_terms_equal_the_reference_with_gradients() -> None:
    from planedepth_train.config import Config
    from planedepth_train.losses import MLL_EPS
    from planedepth_train.planes import plane_maps
    from planedepth_train.rectify import crop_grid
    from planedepth_train.warp_reference import photometric_terms

    g = torch.Generator().manual_seed(4)
    b, n, h, w = 2, 63, 16, 40
    cfg = Config.preset("paper")
    grid = crop_grid(40, 90, 30, 12, h, w)[None].expand(b, 2, h, w).double()  # ground rows masked above the horizon
    img, tgt = torch.rand(b, 3, h, w, generator=g).double(), torch.rand(b, 3, h, w, generator=g).double()
    logits = torch.randn(b, n, h, w, generator=g).double().requires_grad_()
    sigma = torch.rand(b, n, h, w, generator=g).double().clamp(0.01, 1).requires_grad_()
    res = (torch.rand(b, n, generator=g).double() - 0.5).requires_grad_()
    grads = []
    for fast in (False, True):
        disp, mask = plane_maps(cfg, res, grid, w)
        assert 0 < float(mask[:, 49:].mean()) < 1
        if fast:
            lik, rgb = photometric_terms(img, tgt, logits, sigma, disp, mask)
            mll = -torch.log(lik + MLL_EPS)
        else:
            rec = reconstruct_right(img, logits, sigma, disp, mask)
            mll, rgb = mll_map(rec.rgb_planes, tgt, rec.pi, rec.sigma), rec.rgb
        assert rgb is not None
        (mll.mean() + (rgb * tgt).mean()).backward()
        grads.append((mll.detach(), rgb.detach(), res.grad.clone(), logits.grad.clone(), sigma.grad.clone()))
        res.grad = logits.grad = sigma.grad = None
    for a, c in zip(*grads):
        assert torch.allclose(a, c, rtol=1e-9, atol=1e-12)
    assert grads[0][2].abs().sum() > 0  # the plane residuals get a gradient through the warp
