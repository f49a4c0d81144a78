//! The official composition of the plane disparities (paper Eq. 4 as the official
//! `DepthDecoder` computes it) and its gradient, per image row.
//!
//! pi = softmax(l * m), w_i = pi_i / clamp(sigma_i, 0.01, 1) * m_i, disp = sum_i w_i d_i / sum_i w_i.
//! The softmax denominator cancels in the normalised weights, so with
//! u_i = exp(l_i m_i - max_j l_j m_j) m_i / s_i and U = sum_i u_i: disp = sum_i u_i d_i / U, and
//! for an upstream gradient G: dL/dl_i = G u_i m_i (d_i - disp) / U,
//! dL/dsigma_i = -G u_i (d_i - disp) / (U s_i) where the clamp passes, dL/dd_i = G u_i / U.
//!
//! Layouts as in `mll.rs`: logits, sigma `[B,N,H,W]`; disp, mask `[B,N,H]`; output `[B,H,W]`;
//! kept by the forward for the backward: u `[B,H,N,W]` and U `[B,H,W]`; gradients of logits
//! and sigma `[B,N,H,W]`, of disp `[B,H,N]`.

use crate::isa::dispatch;
use crate::shapes::{lane_sum, Dims, Planes, Real, RowGrads};

/// Per-thread buffers: the weighted disparity sum and the disp gradient terms (W each).
pub struct ComposeScratch<F> {
    num: Vec<F>,
    a: Vec<F>,
}

impl<F: Real> ComposeScratch<F> {
    pub fn new(dims: Dims) -> Self {
        Self {
            num: vec![F::zero(); dims.width],
            a: vec![F::zero(); dims.width],
        }
    }
}

/// What the forward of one row keeps for the backward: the composed disparity and U (W values
/// each) and u ([N, W]).
pub struct ComposeSaved<'a, F> {
    pub out: &'a [F],
    pub u: &'a [F],
    pub total: &'a [F],
}

#[inline(always)]
fn clamp_sigma<F: Real>(s: F) -> (F, F) {
    let smin = F::from(0.01).unwrap_or(F::zero());
    let one = F::one();
    let inr = if s >= smin && s <= one {
        one
    } else {
        F::zero()
    };
    (s.max(smin).min(one), inr)
}

/// The composed disparity of row (b, y) into `out` (W values), u and U into the saved blocks.
#[inline(always)]
fn forward_row_impl<F: Real>(
    p: &Planes<'_, F>,
    (b, y): (usize, usize),
    sc: &mut ComposeScratch<F>,
    out: &mut [F],
    [u_out, total]: [&mut [F]; 2],
) {
    let Dims {
        planes: n,
        height: h,
        width: w,
        ..
    } = p.dims;
    out.fill(F::neg_infinity()); // the running max of l * m first
    for i in 0..n {
        let pr = (b * n + i) * h + y;
        let m = p.mask[pr];
        let l = &p.logits[pr * w..(pr + 1) * w];
        for (mx, &li) in out.iter_mut().zip(l) {
            *mx = mx.max(li * m);
        }
    }
    total.fill(F::zero());
    sc.num.fill(F::zero());
    for i in 0..n {
        let pr = (b * n + i) * h + y;
        let (m, d) = (p.mask[pr], p.disp[pr]);
        let l = &p.logits[pr * w..(pr + 1) * w];
        let s = &p.sigma[pr * w..(pr + 1) * w];
        let u = &mut u_out[i * w..(i + 1) * w];
        let (l, s, u, total, num, mx) = (
            &l[..w],
            &s[..w],
            &mut u[..w],
            &mut total[..w],
            &mut sc.num[..w],
            &out[..w],
        );
        for x in 0..w {
            let (sc_, _) = clamp_sigma(s[x]);
            let v = (l[x] * m - mx[x]).exp_k() * m / sc_;
            u[x] = v;
            total[x] = total[x] + v;
            num[x] = num[x] + v * d;
        }
    }
    for ((o, &t), &nu) in out.iter_mut().zip(total.iter()).zip(&sc.num) {
        *o = nu / t;
    }
}

/// Gradients of sum(grad * disp) on row (b, y) into `g`, from the row's saved forward values.
#[inline(always)]
fn backward_row_impl<F: Real>(
    p: &Planes<'_, F>,
    (b, y): (usize, usize),
    grad: &[F],
    sc: &mut ComposeScratch<F>,
    saved: ComposeSaved<'_, F>,
    g: RowGrads<'_, F>,
) {
    let Dims {
        planes: n,
        height: h,
        width: w,
        ..
    } = p.dims;
    for i in 0..n {
        let pr = (b * n + i) * h + y;
        let (m, d) = (p.mask[pr], p.disp[pr]);
        let s = &p.sigma[pr * w..(pr + 1) * w];
        let u = &saved.u[i * w..(i + 1) * w];
        let gl = &mut g.logits[i * w..(i + 1) * w];
        let gs = &mut g.sigma[i * w..(i + 1) * w];
        let (grad, u, total, out) = (&grad[..w], &u[..w], &saved.total[..w], &saved.out[..w]);
        let (s, gl, gs, ga) = (&s[..w], &mut gl[..w], &mut gs[..w], &mut sc.a[..w]);
        for x in 0..w {
            let (sc_, inr) = clamp_sigma(s[x]);
            let a = grad[x] * u[x] / total[x];
            let c = a * (d - out[x]);
            gl[x] = c * m;
            gs[x] = -c / sc_ * inr;
            ga[x] = a;
        }
        g.disp[i] = lane_sum(ga);
    }
}

dispatch!(
    /// The composed disparity of row (b, y) into `out` (W values), u and U into `saved`.
    forward_row, forward_row_avx2, forward_row_impl,
    (p: &Planes<'_, F>, by: (usize, usize), sc: &mut ComposeScratch<F>, out: &mut [F], saved: [&mut [F]; 2])
);
dispatch!(
    /// Gradients of sum(grad * disp) on row (b, y) into `g`.
    backward_row, backward_row_avx2, backward_row_impl,
    (p: &Planes<'_, F>, by: (usize, usize), grad: &[F], sc: &mut ComposeScratch<F>, saved: ComposeSaved<'_, F>,
     g: RowGrads<'_, F>)
);
