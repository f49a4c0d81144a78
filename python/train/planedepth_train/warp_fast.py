"""The fast path of the stereo terms (`kernel=fused`, default): plane warps as 1-D shifts along
image rows, with hand-written gradients. The same numbers as the reference path
(`warp_reference.py`, per-plane grid_sample), tested in float64.

Every plane's disparity is constant along an image row (vertical planes: constant over the
image; ground planes: a function of the original-image row, which a resize-crop keeps per row),
and rectified stereo keeps rows. So the official bilinear ``grid_sample`` at x + d_i(y) (zeros
outside, align_corners=True) is, for row y of plane i, the shift by k = floor(d) followed by the
linear blend (1 - a) S[x + k] + a S[x + k + 1], a = d - k, with one (k, a) for the whole row.

Sources are padded by P = W + 1 zeros on both sides, so every index is in range and samples
outside the image read zeros; the gradient with respect to the source is the transposed shift
(a gather at u - k), and with respect to d it is the slope S[x0 + 1] - S[x0] summed over the row.

`row_shift` is the differentiable warp of any [B,N,C,H,W] (or shared [B,1,C,H,W]) source. The
stereo likelihood of paper Eq. 7 (warp of RGB, logit and sigma, softmax over planes, sigma
clamp, per-plane Laplace terms, their sum) runs as one forward and one backward without
[B,N,3,H,W] intermediates, and the official composition (Eq. 4) with its gradient in one pass.

Two implementations of those formulas, one per device, chosen when the objective is built
(`stereo_ops.build_stereo_ops`):
- `TensorRowOps`: tensor code (CUDA; optionally through ``torch.compile``); the likelihood's
  backward recomputes the forward's per-plane terms; the composition is `mixture.compose_official`;
- `NativeRowOps`: the compiled row kernels of `planedepth_kernels` (crates/planedepth-kernels,
  rayon over rows, AVX2 where the CPU has it) for CPU tensors; the forward keeps the softmax
  weights and the Laplace terms ([B,N,H,W] each) so that the backward computes no exponential,
  and the likelihood and the composition of the same plane maps share one autograd node.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor

from .config import Config
from .mixture import SIGMA_MAX, SIGMA_MIN, PlaneMixture, compose_official
from .planes import plane_rows


def rows_of(disp: Tensor) -> Tensor:
    """[B,N,H,1] row form of a per-pixel plane disparity [B,N,H,W] that is constant along rows."""
    return disp if disp.shape[-1] == 1 else disp[..., :1]


def _shift_params(d_rows: Tensor, width: int) -> tuple[Tensor, Tensor]:
    """(padded gather index [B,N,H,W] of x + k + P, blend weight a [B,N,H,1])."""
    pad = width + 1
    k = torch.floor(d_rows)
    a = d_rows - k
    k = k.clamp(-pad, pad - 1).to(torch.int64)
    x = torch.arange(width, device=d_rows.device).view(1, 1, 1, width)
    return x + k + pad, a


def _padded_with_slope(src: Tensor, width: int) -> tuple[Tensor, Tensor]:
    """(src padded by P zeros on both sides of W, its forward difference S[j+1] - S[j])."""
    pad = width + 1
    p = F.pad(src, (pad, pad))
    slope = F.pad(p[..., 1:] - p[..., :-1], (0, 1))
    return p, slope


def _gather(src: Tensor, idx: Tensor) -> Tensor:
    """src [..., Wp] gathered at idx [B,N,H,W] along the last axis; src is [B,N,H,Wp] or a
    [B,N,C,H,Wp] / broadcast [B,1,C,H,Wp] stack (then the index is shared by all channels)."""
    if src.dim() == idx.dim():
        return src.gather(-1, idx)
    b, n, h, w = idx.shape
    c = src.shape[2]
    return src.expand(b, n, c, h, src.shape[-1]).gather(-1, idx.unsqueeze(2).expand(b, n, c, h, w))


def _transpose_shift(grad: Tensor, idx: Tensor, a: Tensor, width: int) -> Tensor:
    """Adjoint of the shift: grad_src[u] = (1 - a) g[u - k] + a g[u - k - 1] (zeros outside)."""
    pad = width + 1
    # idx = x + k + P, so u - k + P = u + 2P - (idx - x); build it from k directly
    x = torch.arange(width, device=idx.device).view(1, 1, 1, width)
    k = idx[..., :1] - pad  # [B,N,H,1] (the index is x + k + P, and x = 0 in column 0)
    back = x - k + pad
    gp = F.pad(grad, (pad, pad))
    if grad.dim() == idx.dim():
        g0, g1 = gp.gather(-1, back), gp.gather(-1, back - 1)
    else:
        g0, g1 = _gather(gp, back), _gather(gp, back - 1)
        a = a.unsqueeze(2)
    return (1.0 - a) * g0 + a * g1


class _RowShift(torch.autograd.Function):
    @staticmethod
    def forward(ctx, src: Tensor, d_rows: Tensor) -> Tensor:
        width = src.shape[-1]
        idx, a = _shift_params(d_rows, width)
        p = F.pad(src, (width + 1, width + 1))
        g0, g1 = _gather(p, idx), _gather(p, idx + 1)
        aa = a if src.dim() == 4 else a.unsqueeze(2)
        ctx.save_for_backward(src, d_rows)
        return torch.lerp(g0, g1, aa)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor | None, Tensor | None]:
        src, d_rows = ctx.saved_tensors
        width = src.shape[-1]
        idx, a = _shift_params(d_rows, width)
        g_src = g_disp = None
        if ctx.needs_input_grad[1]:
            p = F.pad(src, (width + 1, width + 1))
            g_disp = (grad * (_gather(p, idx + 1) - _gather(p, idx))).sum(dim=-1, keepdim=True)
            if g_disp.dim() == 5:
                g_disp = g_disp.sum(dim=2)
        if ctx.needs_input_grad[0]:
            g_src = _transpose_shift(grad, idx, a, width)
            if g_src.shape != src.shape:  # a source shared by all planes
                g_src = g_src.sum(dim=1, keepdim=True)
        return g_src, g_disp


def row_shift(src: Tensor, disp: Tensor, direction: float = 1.0) -> Tensor:
    """Sample src at x + direction * d per plane and row, zeros outside (= `warp_reference.shift_sample`).

    src: [B,N,H,W] (one map per plane), [B,N,C,H,W], or [B,1,C,H,W] (a shared image, e.g. the
    left RGB, broadcast to every plane); disp: [B,N,H,W] constant along rows, or [B,N,H,1].
    """
    d = rows_of(disp)
    return _RowShift.apply(src, d if direction == 1.0 else direction * d)


# ---------------------------------------------------------------- the fused stereo likelihood


def _mll_parts(
    image_l: Tensor, target: Tensor, logits: Tensor, sigma: Tensor, d_rows: Tensor, m_rows: Tensor
) -> dict[str, Tensor]:
    """Every per-plane quantity of the likelihood (recomputed by the backward)."""
    width = logits.shape[-1]
    idx, a = _shift_params(d_rows, width)
    lp_, ls_ = _padded_with_slope(logits, width)
    sp_, ss_ = _padded_with_slope(sigma, width)
    ip_, is_ = _padded_with_slope(image_l.unsqueeze(1), width)
    vl = lp_.gather(-1, idx) + a * ls_.gather(-1, idx)
    vs = sp_.gather(-1, idx) + a * ss_.gather(-1, idx)
    vr = _gather(ip_, idx) + a.unsqueeze(2) * _gather(is_, idx)  # [B,N,3,H,W]
    m = m_rows
    lhat, shat = vl * m, vs * m
    log_pi = torch.log_softmax(lhat, dim=1)
    s = shat.clamp(SIGMA_MIN, SIGMA_MAX)
    diff = vr * m.unsqueeze(2) - target.unsqueeze(1)
    e = diff.abs().mean(dim=2)
    t = torch.exp(log_pi - e / s) / (2.0 * s)
    return {
        "idx": idx,
        "a": a,
        "ls": ls_,
        "ss": ss_,
        "is": is_,
        "m": m,
        "shat": shat,
        "log_pi": log_pi,
        "s": s,
        "diff": diff,
        "e": e,
        "t": t,
    }


def _mll_forward(
    image_l: Tensor, target: Tensor, logits: Tensor, sigma: Tensor, d_rows: Tensor, m_rows: Tensor
) -> Tensor:
    return _mll_parts(image_l, target, logits, sigma, d_rows, m_rows)["t"].sum(dim=1)


def _mll_backward(
    grad: Tensor, image_l: Tensor, target: Tensor, logits: Tensor, sigma: Tensor, d_rows: Tensor, m_rows: Tensor
) -> tuple[Tensor, Tensor, Tensor]:
    """(d/d logits, d/d sigma, d/d d_rows) of sum(grad * likelihood)."""
    q = _mll_parts(image_l, target, logits, sigma, d_rows, m_rows)
    width = logits.shape[-1]
    g = grad.unsqueeze(1)
    t, s, m = q["t"], q["s"], q["m"]
    gt = g * t
    lik = t.sum(dim=1, keepdim=True)
    g_lhat = gt - torch.exp(q["log_pi"]) * (g * lik)
    in_range = ((q["shat"] >= SIGMA_MIN) & (q["shat"] <= SIGMA_MAX)).to(t.dtype)
    g_s = gt * (q["e"] / s - 1.0) / s * in_range
    g_e = -gt / s
    g_vl, g_vs = g_lhat * m, g_s * m
    g_vr = (g_e * m / 3.0).unsqueeze(2) * torch.sign(q["diff"])  # [B,N,3,H,W]
    idx = q["idx"]
    slope = g_vl * q["ls"].gather(-1, idx) + g_vs * q["ss"].gather(-1, idx) + (g_vr * _gather(q["is"], idx)).sum(dim=2)
    g_disp = slope.sum(dim=-1, keepdim=True)
    g_logits = _transpose_shift(g_vl, idx, q["a"], width)
    g_sigma = _transpose_shift(g_vs, idx, q["a"], width)
    return g_logits, g_sigma, g_disp


Kernels = Any  # the `planedepth_kernels` extension module

#: (image_l, target, logits, sigma, d_rows, m_rows) -> likelihood [B,H,W], and its backward
Forward = Callable[..., Tensor]
Backward = Callable[..., tuple[Tensor, Tensor, Tensor]]


def native_kernel() -> Kernels | None:
    """The `planedepth_kernels` module (built by scripts/setup.sh), or None when absent."""
    try:
        import planedepth_kernels
    except ImportError:
        return None
    return planedepth_kernels


def _flat(t: Tensor, dtype: torch.dtype) -> Any:
    return t.detach().to(dtype).contiguous().reshape(-1).numpy()


def _suffix(dtype: torch.dtype) -> str:
    """The kernels' name suffix of a dtype (they take float32 and float64)."""
    if dtype == torch.float32:
        return "f32"
    if dtype == torch.float64:
        return "f64"
    raise TypeError(f"planedepth_kernels take float32 or float64 tensors, got {dtype}")


def _native_forward(
    k: Kernels, kernel: str, tensors: list[Tensor], logits: Tensor, d_rows: Tensor, m_rows: Tensor
) -> tuple[Tensor, list[Tensor]]:
    """`k.<kernel>_forward_*`: the [B,H,W] result and what the backward needs of the forward
    (mll: pi, t as [B,H,N,W]; compose: u [B,H,N,W], U [B,H,W]), so that the backward computes
    no exponential. `tensors` are the kernel's leading inputs (they end with logits and sigma)."""
    b, n, h, w = logits.shape
    dt = logits.dtype
    suffix = _suffix(dt)
    out = torch.empty(b, h, w, dtype=dt)
    saved = [
        torch.empty(b, h, n, w, dtype=dt),
        torch.empty(b, h, n, w, dtype=dt) if kernel == "mll" else torch.empty(b, h, w, dtype=dt),
    ]
    args = [_flat(t, dt) for t in tensors] + _rows_args(d_rows, m_rows, logits)
    getattr(k, f"{kernel}_forward_{suffix}")(
        *args, (b, n, h, w), out.view(-1).numpy(), *(t.view(-1).numpy() for t in saved), torch.get_num_threads()
    )
    return out, saved


def _rows_args(d_rows: Tensor, m_rows: Tensor, logits: Tensor) -> list[Any]:
    """The per-row plane disparities and masks as the kernels take them, [B,N,H] each."""
    b, n, h, _ = logits.shape
    return [_flat(d_rows.expand(b, n, h, 1), logits.dtype), _flat(m_rows.expand(b, n, h, 1), logits.dtype)]


def _native_backward(
    k: Kernels,
    kernel: str,
    grad: Tensor,
    tensors: list[Tensor],
    logits: Tensor,
    d_rows: Tensor,
    m_rows: Tensor,
    kept: list[Tensor],
    into: tuple[Tensor, ...] | None = None,
) -> tuple[Tensor, ...]:
    """`k.<kernel>_backward_*`: the gradients of logits, sigma [B,N,H,W] and of the row
    disparities as the kernel lays them out ([B,H,N]; `_disp_grad` shapes them), given the
    forward's inputs and its outputs `kept` (result first). With `into` (an earlier call's three
    gradients) this call's gradients are added to those arrays, which it returns."""
    b, n, h, w = logits.shape
    dt = logits.dtype
    suffix = _suffix(dt)
    args = [_flat(t, dt) for t in [grad, *tensors]] + _rows_args(d_rows, m_rows, logits) + [_flat(t, dt) for t in kept]
    accumulate = into is not None
    if into is None:
        into = (torch.empty(b, n, h, w, dtype=dt), torch.empty(b, n, h, w, dtype=dt), torch.empty(b, h, n, dtype=dt))
    getattr(k, f"{kernel}_backward_{suffix}")(
        *args, (b, n, h, w), *(t.view(-1).numpy() for t in into), accumulate, torch.get_num_threads()
    )
    return into


def _disp_grad(gd: Tensor, d_rows: Tensor) -> Tensor:
    """The kernels' [B,H,N] disparity gradient shaped as d_rows ([B,N,H,1], or a broadcast
    [B,N,1,1] for vertical-only planes, then summed over rows)."""
    gd = gd.permute(0, 2, 1).unsqueeze(-1)
    return gd.sum_to_size(d_rows.shape) if gd.shape != d_rows.shape else gd


class _TensorLikelihood(torch.autograd.Function):
    """Eq. 7 by the tensor code: `forward` and `backward` are `_mll_forward` / `_mll_backward`
    (or their torch.compile wrappers)."""

    @staticmethod
    def forward(
        ctx,
        fwd: Forward,
        bwd: Backward,
        image_l: Tensor,
        target: Tensor,
        logits: Tensor,
        sigma: Tensor,
        d_rows: Tensor,
        m_rows: Tensor,
    ) -> Tensor:
        ctx.bwd = bwd
        ctx.save_for_backward(image_l, target, logits, sigma, d_rows, m_rows)
        return fwd(image_l, target, logits, sigma, d_rows, m_rows)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Any, ...]:
        image_l, target, logits, sigma, d_rows, m_rows = ctx.saved_tensors
        gl, gs, gd = ctx.bwd(grad.contiguous(), image_l, target, logits, sigma, d_rows, m_rows)
        if gd.shape != d_rows.shape:  # a [B,N,1,1] (vertical-only) or broadcast disparity
            gd = gd.sum_to_size(d_rows.shape)
        return None, None, None, None, gl, gs, gd, None


class _NativeLikelihood(torch.autograd.Function):
    """Eq. 7 by the compiled kernel."""

    @staticmethod
    def forward(
        ctx, k: Kernels, image_l: Tensor, target: Tensor, logits: Tensor, sigma: Tensor, d_rows: Tensor, m_rows: Tensor
    ) -> Tensor:
        ctx.k = k
        lik, saved = _native_forward(k, "mll", [image_l, target, logits, sigma], logits, d_rows, m_rows)
        ctx.save_for_backward(image_l, target, logits, sigma, d_rows, m_rows, lik, *saved)
        return lik

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Any, ...]:
        image_l, target, logits, sigma, d_rows, m_rows, *kept = ctx.saved_tensors
        gl, gs, gd = _native_backward(
            ctx.k, "mll", grad, [image_l, target, logits, sigma], logits, d_rows, m_rows, kept
        )
        return None, None, None, gl, gs, _disp_grad(gd, d_rows), None


class _NativeCompose(torch.autograd.Function):
    """Eq. 4 (the official composition) by the compiled kernel."""

    @staticmethod
    def forward(ctx, k: Kernels, logits: Tensor, sigma: Tensor, d_rows: Tensor, m_rows: Tensor) -> Tensor:
        ctx.k = k
        out, saved = _native_forward(k, "compose", [logits, sigma], logits, d_rows, m_rows)
        ctx.save_for_backward(logits, sigma, d_rows, m_rows, out, *saved)
        return out.unsqueeze(1)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Any, ...]:
        logits, sigma, d_rows, m_rows, *kept = ctx.saved_tensors
        gl, gs, gd = _native_backward(ctx.k, "compose", grad, [logits, sigma], logits, d_rows, m_rows, kept)
        return None, gl, gs, _disp_grad(gd, d_rows), None


class _NativeStereoTerms(torch.autograd.Function):
    """The likelihood and the composition of the same plane maps in one autograd node: the
    backward adds the composition's gradients into the likelihood's arrays inside the kernel,
    instead of autograd allocating and summing two [B,N,H,W] gradients per input."""

    @staticmethod
    def forward(
        ctx, k: Kernels, image_l: Tensor, target: Tensor, logits: Tensor, sigma: Tensor, d_rows: Tensor, m_rows: Tensor
    ) -> tuple[Tensor, Tensor]:
        ctx.k = k
        lik, kept_l = _native_forward(k, "mll", [image_l, target, logits, sigma], logits, d_rows, m_rows)
        disp, kept_c = _native_forward(k, "compose", [logits, sigma], logits, d_rows, m_rows)
        ctx.save_for_backward(image_l, target, logits, sigma, d_rows, m_rows, lik, *kept_l, disp, *kept_c)
        return lik, disp.unsqueeze(1)

    @staticmethod
    def backward(ctx, g_lik: Tensor, g_disp: Tensor) -> tuple[Any, ...]:
        image_l, target, logits, sigma, d_rows, m_rows, lik, pi, t, disp, u, total = ctx.saved_tensors
        g = _native_backward(
            ctx.k, "mll", g_lik, [image_l, target, logits, sigma], logits, d_rows, m_rows, [lik, pi, t]
        )
        gl, gs, gd = _native_backward(
            ctx.k, "compose", g_disp, [logits, sigma], logits, d_rows, m_rows, [disp, u, total], into=g
        )
        return None, None, None, gl, gs, _disp_grad(gd, d_rows), None


def composite_right(image_l: Tensor, mix: PlaneMixture) -> Tensor:
    """The reconstructed right view [B,3,H,W] = sum_i w_i RGB_i with the warped, masked mixture
    weights w = (pi / sigma) / sum (as `warp_reference.photometric_terms`), by row shifts."""
    m = rows_of(mix.mask).unsqueeze(2)
    ls = row_shift(torch.stack([mix.logits, mix.sigma], dim=2), mix.disp) * m
    pi = torch.softmax(ls[:, :, 0], dim=1)
    wts = pi / ls[:, :, 1].clamp(SIGMA_MIN, SIGMA_MAX)
    wts = wts / wts.sum(dim=1, keepdim=True)
    rgb = row_shift(image_l.detach().unsqueeze(1), mix.disp) * m
    return (wts.unsqueeze(2) * rgb).sum(dim=1)


def _rows(mix: PlaneMixture) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """(logits, sigma, row disparities, detached row masks): what the autograd nodes take."""
    return mix.logits, mix.sigma, rows_of(mix.disp), rows_of(mix.mask).detach()


class TensorRowOps:
    """The fast path in tensor code (CUDA tensors, or CPU without `planedepth_kernels`).

    Plane maps in row form [B,N,H,1]; `likelihood` is sum_i pi_i exp(-e_i / s_i) / (2 s_i) per
    pixel [B,H,W] (paper Eq. 7 inside the log) with gradients to logits, sigma and the plane
    disparities (not to the images or the mask); `compose` is the official composition
    disp [B,1,H,W] = sum_i w_i d_i (Eq. 4). With `compiled`, the likelihood's forward and
    backward run through ``torch.compile`` (inductor)."""

    def __init__(self, compiled: bool = False) -> None:
        self.fwd: Forward = _mll_forward
        self.bwd: Backward = _mll_backward
        if compiled:
            self.fwd = torch.compile(_mll_forward, dynamic=False)
            self.bwd = torch.compile(_mll_backward, dynamic=False)

    def planes(self, cfg: Config, residual: Tensor, grid: Tensor, width: int) -> tuple[Tensor, Tensor]:
        return plane_rows(cfg, residual, grid, width)

    def likelihood(self, image_l: Tensor, target: Tensor, mix: PlaneMixture) -> Tensor:
        return _TensorLikelihood.apply(self.fwd, self.bwd, image_l.detach(), target.detach(), *_rows(mix))

    def compose(self, mix: PlaneMixture) -> Tensor:
        return compose_official(mix.logits, mix.sigma, mix.disp, mix.mask)[0]

    def likelihood_and_compose(self, image_l: Tensor, target: Tensor, mix: PlaneMixture) -> tuple[Tensor, Tensor]:
        """(`likelihood(...)`, `compose(...)`) of the same plane maps."""
        return self.likelihood(image_l, target, mix), self.compose(mix)

    def terms(
        self, image_l: Tensor, target: Tensor, mix: PlaneMixture, need_lik: bool, need_rgb: bool
    ) -> tuple[Tensor | None, Tensor, Tensor | None]:
        """(likelihood or None, composed disparity, composite right view or None)."""
        if need_lik:
            lik, composed = self.likelihood_and_compose(image_l, target, mix)
        else:
            lik, composed = None, self.compose(mix)
        rgb = composite_right(image_l, mix) if need_rgb else None
        return lik, composed, rgb


class NativeRowOps(TensorRowOps):
    """The fast path by the compiled kernels `k` (`planedepth_kernels`; CPU float32/float64
    tensors): the same values and gradients as `TensorRowOps`."""

    def __init__(self, k: Kernels) -> None:
        super().__init__()
        self.k = k

    def likelihood(self, image_l: Tensor, target: Tensor, mix: PlaneMixture) -> Tensor:
        return _NativeLikelihood.apply(self.k, image_l.detach(), target.detach(), *_rows(mix))

    def compose(self, mix: PlaneMixture) -> Tensor:
        return _NativeCompose.apply(self.k, *_rows(mix))

    def likelihood_and_compose(self, image_l: Tensor, target: Tensor, mix: PlaneMixture) -> tuple[Tensor, Tensor]:
        """Both in one autograd node (the kernel adds the two gradients): the same bits."""
        return _NativeStereoTerms.apply(self.k, image_l.detach(), target.detach(), *_rows(mix))
