"""The fast training path (warp_fast.py, planedepth_kernels) against the reference path
(warp_reference.py).

In float64 both paths compute the same function, so losses and gradients agree to ~1e-12. In
float32 the reference's own rounding (x -> x/(W-1)*2-1 -> back inside grid_sample) already moves
its gradients 3e-5 to 1e-4 (relative L2) away from the float64 truth; the fast path must be at
least as close to the truth as the reference is.
"""

from __future__ import annotations

import pytest
import torch

from planedepth_train.config import Config
from planedepth_train.losses import stereo_objective
from planedepth_train.mixture import PlaneMixture, compose_official
from planedepth_train.models import build_model
from planedepth_train.planes import plane_maps, plane_rows
from planedepth_train.rectify import crop_grid, flip_grid, full_grid
from planedepth_train.warp_fast import NativeRowOps, TensorRowOps, composite_right, native_kernel, row_shift
from planedepth_train.warp_reference import photometric_terms, shift_sample
from tests.reference.stereo import reconstruct_right

B, H, W = 3, 16, 40


def _cfg(*over: str) -> Config:
    return Config.preset("tiny").override(["width=64", "height=64", "d_min=0.6", "d_max=60", *over])


def _grids(dtype: torch.dtype) -> torch.Tensor:
    """A crop, a mirrored crop and a full frame: ground rows above and below the horizon."""
    g = [crop_grid(30, 90, 20, 10, H, W), flip_grid(crop_grid(24, 70, 5, 8, H, W)[None])[0], full_grid(1, H, W)[0]]
    return torch.stack(g).to(dtype)


def _inputs(cfg: Config, dtype: torch.dtype, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    n = cfg.n_planes
    return {
        "residual": torch.rand(B, n, generator=g, dtype=dtype) - 0.5,
        "logits": 3.0 * torch.randn(B, n, H, W, generator=g, dtype=dtype),
        "sigma": 0.05 + 0.9 * torch.rand(B, n, H, W, generator=g, dtype=dtype),
        "image": torch.rand(B, 3, H, W, generator=g, dtype=dtype),
        "target": torch.rand(B, 3, H, W, generator=g, dtype=dtype),
        "grid": _grids(dtype),
    }


def _default_ops() -> TensorRowOps:
    """The fast path as training builds it on CPU: the compiled kernels when they are built."""
    k = native_kernel()
    return NativeRowOps(k) if k is not None else TensorRowOps()


def _loss_and_grads(cfg: Config, x: dict[str, torch.Tensor], fast: TensorRowOps | None) -> list[torch.Tensor]:
    res, lg, sg = (x[k].clone().requires_grad_() for k in ("residual", "logits", "sigma"))
    if fast is not None:
        d, m = plane_rows(cfg, res, x["grid"], W)
        lik = fast.likelihood(x["image"], x["target"], PlaneMixture(lg, sg, d, m))
    else:
        d, m = plane_maps(cfg, res, x["grid"], W)
        lik, _ = photometric_terms(x["image"], x["target"], lg, sg, d, m, need_rgb=False)
    loss = -torch.log(lik + 1e-7).mean()
    return [loss.detach(), *torch.autograd.grad(loss, [lg, sg, res])]


def _rel(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a.double() - b.double()).norm() / b.double().norm().clamp(min=1e-300))


@pytest.fixture(params=["native", "torch"])
def backend(request: pytest.FixtureRequest) -> TensorRowOps:
    """The fast path's two implementations: the compiled kernels and the tensor code."""
    if request.param == "torch":
        return TensorRowOps()
    k = native_kernel()
    if k is None:
        pytest.skip("planedepth_kernels is not built (scripts/setup.sh builds it)")
    return NativeRowOps(k)


@pytest.mark.parametrize("over", [(), ("planes=vertical-only",), ("d_max=200",)])
def test_float64_equals_reference(backend: TensorRowOps, over: tuple[str, ...]) -> None:
    """Same loss and gradients (logits, sigma, plane residuals) as the grid_sample reference,
    including shifts past the image (d_max=200 px on a 40 px row) and masked ground rows."""
    cfg = _cfg(*over)
    x = _inputs(cfg, torch.float64)
    ref, fast = _loss_and_grads(cfg, x, None), _loss_and_grads(cfg, x, backend)
    for name, a, b in zip(("loss", "logits", "sigma", "residual"), fast, ref):
        assert _rel(a, b) < 1e-10, (name, _rel(a, b))


def test_float32_at_least_as_close_to_the_truth(backend: TensorRowOps) -> None:
    cfg = _cfg()
    x64 = _inputs(cfg, torch.float64, seed=3)
    x32 = {k: v.float() for k, v in x64.items()}
    truth = _loss_and_grads(cfg, x64, None)
    ref, fast = _loss_and_grads(cfg, x32, None), _loss_and_grads(cfg, x32, backend)
    assert _rel(fast[0], ref[0]) < 1e-6  # the loss itself
    for name, f, r, t in zip(("loss", "logits", "sigma", "residual"), fast, ref, truth):
        assert _rel(f, t) <= max(1.5 * _rel(r, t), 1e-6), (name, _rel(f, t), _rel(r, t))


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_row_shift_equals_grid_sample(direction: float) -> None:
    cfg = _cfg("d_max=200")
    x = _inputs(cfg, torch.float64, seed=5)
    res = x["residual"].clone().requires_grad_()
    src = torch.randn(B, cfg.n_planes, 2, H, W, dtype=torch.float64, requires_grad=True)
    wgt = torch.randn(B, cfg.n_planes, 2, H, W, dtype=torch.float64)
    outs = []
    for fast in (False, True):
        d, _ = (plane_rows if fast else plane_maps)(cfg, res, x["grid"], W)
        y = (row_shift if fast else shift_sample)(src, d, direction)
        outs.append([y.detach(), *torch.autograd.grad((y * wgt).sum(), [src, res])])
    for a, b in zip(*outs):
        assert _rel(a, b) < 1e-12


def test_composite_equals_reconstruct_right() -> None:
    cfg = _cfg()
    x = _inputs(cfg, torch.float64, seed=7)
    dm, mm = plane_maps(cfg, x["residual"], x["grid"], W)
    dr, mr = plane_rows(cfg, x["residual"], x["grid"], W)
    ref = reconstruct_right(x["image"], x["logits"], x["sigma"], dm, mm).rgb
    assert _rel(composite_right(x["image"], PlaneMixture(x["logits"], x["sigma"], dr, mr)), ref) < 1e-12


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_compose_rows_equals_official(backend: TensorRowOps, dtype: torch.dtype) -> None:
    """The composed disparity and its gradients (logits, sigma, residuals) equal compose_official."""
    cfg = _cfg()
    x = _inputs(cfg, dtype, seed=9)
    outs = []
    for fast in (False, True):
        res, lg, sg = (x[k].clone().requires_grad_() for k in ("residual", "logits", "sigma"))
        d, m = (plane_rows if fast else plane_maps)(cfg, res, x["grid"], W)
        disp = backend.compose(PlaneMixture(lg, sg, d, m)) if fast else compose_official(lg, sg, d, m)[0]
        wgt = torch.randn(disp.shape, generator=torch.Generator().manual_seed(2), dtype=dtype)
        outs.append([disp.detach(), *torch.autograd.grad((disp * wgt).sum(), [lg, sg, res])])
    tol = 1e-12 if dtype == torch.float64 else 2e-5
    for a, b in zip(*outs):
        assert _rel(a, b) < tol


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_stereo_terms_equal_the_separate_functions(dtype: torch.dtype) -> None:
    """One autograd node for likelihood + composition (the kernel adds the two gradients)
    gives the bits of `likelihood` and `compose` with autograd summing their gradients."""
    ops = _default_ops()
    cfg = _cfg()
    x = _inputs(cfg, dtype, seed=4)
    g = torch.Generator().manual_seed(3)
    w_lik, w_disp = torch.randn(B, H, W, generator=g, dtype=dtype), torch.randn(B, 1, H, W, generator=g, dtype=dtype)
    outs = []
    for joint in (False, True):
        res, lg, sg = (x[k].clone().requires_grad_() for k in ("residual", "logits", "sigma"))
        d, m = plane_rows(cfg, res, x["grid"], W)
        if joint:
            lik, disp = ops.likelihood_and_compose(x["image"], x["target"], PlaneMixture(lg, sg, d, m))
        else:
            mix = PlaneMixture(lg, sg, d, m)
            lik, disp = ops.likelihood(x["image"], x["target"], mix), ops.compose(mix)
        loss = (lik * w_lik).sum() + (disp * w_disp).sum()
        outs.append([lik.detach(), disp.detach(), *torch.autograd.grad(loss, [lg, sg, res])])
    for a, b in zip(*outs):
        assert torch.equal(a, b)


@pytest.mark.parametrize("over", [(), ("photometric=l1",)])
def test_objective_fused_equals_reference(over: tuple[str, ...]) -> None:
    """The whole stage-1 objective (network, planes, likelihood, smoothness) in float64:
    the same total loss and the same gradient on every network parameter."""
    torch.manual_seed(0)
    cfg = _cfg(*over)
    model = build_model(cfg).double()
    g = torch.Generator().manual_seed(1)
    batch = {
        "aug_l": torch.rand(2, 3, 64, 64, generator=g, dtype=torch.float64),
        "color_l": torch.rand(2, 3, 64, 64, generator=g, dtype=torch.float64),
        "color_r": torch.rand(2, 3, 64, 64, generator=g, dtype=torch.float64),
        "grid": torch.stack([crop_grid(100, 200, 30, 20, 64, 64), full_grid(1, 64, 64)[0]]).double(),
    }
    results = []
    for kernel in ("reference", "fused"):
        model.zero_grad()
        out = stereo_objective(model, batch, _cfg(*over, f"kernel={kernel}"))
        out.total.backward()
        results.append((out.total.detach(), [p.grad.clone() for p in model.parameters() if p.grad is not None]))
    (l0, g0), (l1, g1) = results
    assert _rel(l1, l0) < 1e-12
    assert len(g0) == len(g1) > 0
    assert max(_rel(a, b) for a, b in zip(g1, g0)) < 1e-9


def test_native_kernel_rejects_bad_lengths() -> None:
    k = native_kernel()
    if k is None:
        pytest.skip("planedepth_kernels is not built")
    import numpy as np

    a = np.zeros(2 * 3 * 4 * 5, dtype=np.float32)
    planes = np.zeros(2 * 7 * 4 * 5, dtype=np.float32)
    rows = np.zeros(2 * 7 * 4, dtype=np.float32)
    out = np.zeros(2 * 4 * 5, dtype=np.float32)
    pi, t = np.zeros_like(planes), np.zeros_like(planes)
    k.mll_forward_f32(a, a, planes, planes, rows, rows, (2, 7, 4, 5), out, pi, t, 1)  # the right sizes pass
    with pytest.raises(ValueError, match="sigma has 279 elements, expected 280"):
        k.mll_forward_f32(a, a, planes, planes[:-1], rows, rows, (2, 7, 4, 5), out, pi, t, 1)
    with pytest.raises(ValueError, match="out has"):
        k.mll_forward_f32(a, a, planes, planes, rows, rows, (2, 7, 4, 5), out[:-1], pi, t, 1)
    with pytest.raises(ValueError, match="t has 279 elements"):
        k.mll_forward_f32(a, a, planes, planes, rows, rows, (2, 7, 4, 5), out, pi, t[:-1], 1)
    g = np.zeros_like(planes)
    with pytest.raises(ValueError, match="pi has 279 elements"):  # the backward checks the saved arrays
        k.mll_backward_f32(
            out,
            a,
            a,
            planes,
            planes,
            rows,
            rows,
            out,
            pi[:-1],
            t,
            (2, 7, 4, 5),
            g,
            g.copy(),
            np.zeros_like(rows),
            False,
            1,
        )
    with pytest.raises(ValueError, match="total has 39 elements"):
        k.compose_forward_f32(planes, planes, rows, rows, (2, 7, 4, 5), out, pi, out[:-1].copy(), 1)


def test_avx2_and_baseline_kernels_agree_bitwise(tmp_path) -> None:
    """The AVX2 copy of the kernels (chosen at run time) and the baseline copy give the same bits."""
    k = native_kernel()
    if k is None or k.ISA != "avx2+fma":
        pytest.skip("needs the kernels built and an AVX2 CPU")
    import os
    import subprocess
    import sys

    script = (
        "import torch, numpy as np\n"
        "from planedepth_train.mixture import PlaneMixture\n"
        "from planedepth_train.warp_fast import NativeRowOps, native_kernel\n"
        "ops = NativeRowOps(native_kernel())\n"
        "g = torch.Generator().manual_seed(0)\n"
        "L = (3 * torch.randn(2, 9, 5, 33, generator=g)).requires_grad_()\n"
        "S = (0.05 + 0.9 * torch.rand(2, 9, 5, 33, generator=g)).requires_grad_()\n"
        "D = (40 * torch.rand(2, 9, 5, 1, generator=g) - 5).requires_grad_()\n"
        "M = (torch.rand(2, 9, 5, 1, generator=g) > 0.2).float()\n"
        "I, T = torch.rand(2, 3, 5, 33, generator=g), torch.rand(2, 3, 5, 33, generator=g)\n"
        "mix = PlaneMixture(L, S, D, M); lik = ops.likelihood(I, T, mix); disp = ops.compose(mix)\n"
        "gr = torch.autograd.grad(lik.sum() + disp.sum(), [L, S, D])\n"
        f"np.savez('{tmp_path}/' + __import__('os').environ.get('PLANEDEPTH_KERNELS_ISA', 'auto') + '.npz',"
        " lik=lik.detach().numpy(), disp=disp.detach().numpy(), *[x.numpy() for x in gr])\n"
    )
    for isa in ("auto", "baseline"):
        env = {**os.environ, "PLANEDEPTH_KERNELS_ISA": isa}
        subprocess.run([sys.executable, "-c", script], check=True, env=env)
    import numpy as np

    a, b = np.load(tmp_path / "auto.npz"), np.load(tmp_path / "baseline.npz")
    assert sorted(a.files) == sorted(b.files) and len(a.files) == 5
    for key in a.files:
        assert np.array_equal(a[key], b[key]), key


def test_build_stereo_ops_picks_the_backend_once_from_kernel_and_device() -> None:
    from planedepth_train.stereo_ops import build_stereo_ops
    from planedepth_train.warp_reference import ReferenceOps

    assert isinstance(build_stereo_ops(_cfg("kernel=reference")), ReferenceOps)
    assert isinstance(build_stereo_ops(_cfg("kernel=reference"), "cuda"), ReferenceOps)
    cpu = build_stereo_ops(_cfg())
    assert type(cpu) is (NativeRowOps if native_kernel() is not None else TensorRowOps)
    cuda = build_stereo_ops(_cfg(), "cuda")  # the tensor code; compiled under compile=auto|on
    assert type(cuda) is TensorRowOps and cuda.fwd is not TensorRowOps().fwd
    plain = build_stereo_ops(_cfg("compile=off"), "cuda")
    assert type(plain) is TensorRowOps and plain.fwd is TensorRowOps().fwd


def test_native_ops_refuse_other_dtypes() -> None:
    k = native_kernel()
    if k is None:
        pytest.skip("planedepth_kernels is not built")
    cfg = _cfg()
    x = {key: v.half() for key, v in _inputs(cfg, torch.float32).items()}
    d, m = plane_rows(cfg, x["residual"], x["grid"], W)
    with pytest.raises(TypeError, match="float32 or float64"):
        NativeRowOps(k).compose(PlaneMixture(x["logits"], x["sigma"], d, m))
