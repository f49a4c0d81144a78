//! The stereo mixture likelihood of PlaneDepth (paper Eq. 7 inside the log), fused per image
//! row: warp of the left RGB, logit and sigma through every plane, softmax over planes, sigma
//! clamp, per-plane Laplace terms and their sum, and the exact gradient of that sum.
//!
//! Every plane's disparity is constant along an image row, so the official bilinear
//! `grid_sample` at `x + d` (zeros outside, `align_corners=True`) is, on row `y` of plane `i`,
//! the shift by `k = floor(d)` and the blend `S[x+k] + a (S[x+k+1] - S[x+k])`, `a = d - k`.
//! Image rows are padded by `P = W + 1` zeros on both sides so that every index is in range;
//! logit and sigma rows are sampled in place, reading zeros outside the row.
//!
//! Layouts (C order): image, target `[B,3,H,W]`; logits, sigma `[B,N,H,W]`; disp, mask
//! `[B,N,H]` (one value per plane and row); likelihood `[B,H,W]`; what the forward keeps for
//! the backward (pi and t) `[B,H,N,W]`, one contiguous `[N,W]` block per row. The gradients of
//! logits and sigma are computed per row as `[N,W]` blocks (written out as `[B,N,H,W]`) and of
//! disp as `[B,H,N]` (the caller permutes that view back).

use num_traits::Float;

use crate::isa::dispatch;
use crate::shapes::{bad_length, lane_sum, Dims, Planes, Real, RowGrads};

/// Sigma clamp of the official code (`sigma` in `[0.01, 1]`).
const SIGMA_MIN: f64 = 0.01;
const SIGMA_MAX: f64 = 1.0;

/// The inputs of one likelihood evaluation (see the module doc for the layouts).
pub struct Problem<'a, F> {
    pub dims: Dims,
    pub image: &'a [F],
    pub target: &'a [F],
    pub logits: &'a [F],
    pub sigma: &'a [F],
    pub disp: &'a [F],
    pub mask: &'a [F],
}

impl<'a, F> Problem<'a, F> {
    /// The plane arrays of the problem, as the composition takes them.
    pub fn planes(&self) -> Planes<'a, F> {
        Planes {
            dims: self.dims,
            logits: self.logits,
            sigma: self.sigma,
            disp: self.disp,
            mask: self.mask,
        }
    }

    /// The first array whose length does not match `dims`, as (name, got, expected).
    pub fn bad_length(&self) -> Option<(&'static str, usize, usize)> {
        let n = self.dims.images();
        bad_length(&[
            ("image", self.image.len(), n),
            ("target", self.target.len(), n),
        ])
        .or_else(|| self.planes().bad_length())
    }
}

/// One plane's shift on one row: offset of `x + k + P` into the padded row, and `a`.
#[derive(Clone, Copy)]
struct Shift<F> {
    base: usize,
    a: F,
}

#[inline(always)]
fn shift<F: Float>(d: F, width: usize) -> Shift<F> {
    let p = width as i64 + 1;
    let kf = d.floor();
    let k = kf
        .to_i64()
        .unwrap_or(if d > F::zero() { p - 1 } else { -p })
        .clamp(-p, p - 1);
    Shift {
        base: (k + p) as usize,
        a: d - kf,
    }
}

/// Per-thread row buffers: padded rows, and per plane (N x W) the clamped sigma and e.
pub struct Scratch<F> {
    img: [Vec<F>; 3],
    src: Vec<F>,
    src2: Vec<F>,
    s: Vec<F>,
    e: Vec<F>,
    mx: Vec<F>,
    vr: Vec<F>,
    grad: Vec<F>,
    g_vl: Vec<F>,
    g_vs: Vec<F>,
    slope: Vec<F>,
}

impl<F: Real> Scratch<F> {
    /// Buffers for rows of `dims.width` pixels and `dims.planes` planes.
    pub fn new(dims: Dims) -> Self {
        let padded = 3 * dims.width + 2;
        let nw = dims.planes * dims.width;
        let z = |n: usize| vec![F::zero(); n];
        Self {
            img: [z(padded), z(padded), z(padded)],
            src: z(padded),
            src2: z(padded),
            s: z(nw),
            e: z(nw),
            mx: z(dims.width),
            vr: z(dims.width),
            grad: z(padded),
            g_vl: z(dims.width),
            g_vs: z(dims.width),
            slope: z(dims.width),
        }
    }
}

/// What the forward of one row keeps for the backward: pi and t as [N, W] blocks and the
/// likelihood (W values), so that the backward computes no exponential.
pub struct RowSaved<'a, F> {
    pub lik: &'a [F],
    pub pi: &'a [F],
    pub t: &'a [F],
}

/// Copy `row` into the middle of `padded` (P = W + 1 zeros on each side).
#[inline(always)]
fn pad_into<F: Float>(padded: &mut [F], row: &[F]) {
    // The borders are zero from allocation and never written.
    let p = row.len() + 1;
    padded[p..p + row.len()].copy_from_slice(row);
}

/// out[x] = m (S[x+k] + a (S[x+k+1] - S[x+k])) from the padded source row.
#[inline(always)]
fn sample<F: Float>(padded: &[F], sh: Shift<F>, m: F, out: &mut [F]) {
    let w = out.len();
    let s = &padded[sh.base..sh.base + w + 1];
    for ((o, &s0), &s1) in out.iter_mut().zip(&s[..w]).zip(&s[1..]) {
        *o = (s0 + sh.a * (s1 - s0)) * m;
    }
}

/// `sample` straight from an unpadded row (W values; zeros outside), without copying it into
/// a padded buffer first: the same operations on the same values, so the same bits. Columns
/// whose two source indices are both outside the row get the value of two zeros.
#[inline(always)]
fn sample_row<F: Float>(src: &[F], sh: Shift<F>, m: F, out: &mut [F]) {
    let w = out.len();
    let (wi, k) = (w as i64, sh.base as i64 - w as i64 - 1);
    let at = |j: i64| {
        if (0..wi).contains(&j) {
            src[j as usize]
        } else {
            F::zero()
        }
    };
    let one = |x: i64| {
        let (s0, s1) = (at(x + k), at(x + k + 1));
        (s0 + sh.a * (s1 - s0)) * m
    };
    let zero = (F::zero() + sh.a * (F::zero() - F::zero())) * m;
    // columns [lo, hi) read two indices inside the row
    let lo = (-k).clamp(0, wi);
    let hi = (wi - 1 - k).clamp(lo, wi);
    let (lo_u, hi_u) = (lo as usize, hi as usize);
    if lo_u >= 1 {
        out[..lo_u - 1].fill(zero);
        out[lo_u - 1] = one(lo - 1);
    }
    let n = hi_u - lo_u;
    if n > 0 {
        let first = (lo + k) as usize;
        let s = &src[first..first + n + 1];
        for ((o, &s0), &s1) in out[lo_u..hi_u].iter_mut().zip(&s[..n]).zip(&s[1..]) {
            *o = (s0 + sh.a * (s1 - s0)) * m;
        }
    }
    if hi_u < w {
        out[hi_u] = one(hi);
        out[hi_u + 1..].fill(zero);
    }
}

/// torch.sign: -1, 0 or 1.
#[inline(always)]
fn sign<F: Float>(v: F) -> F {
    if v > F::zero() {
        F::one()
    } else if v < F::zero() {
        -F::one()
    } else {
        F::zero()
    }
}

#[inline(always)]
fn row<F>(a: &[F], index: usize, width: usize) -> &[F] {
    &a[index * width..(index + 1) * width]
}

#[inline(always)]
fn consts<F: Real>() -> (F, F, F) {
    let smin = F::from(SIGMA_MIN).unwrap_or(F::zero());
    let smax = F::from(SIGMA_MAX).unwrap_or(F::one());
    (smin, smax, F::one() / (F::one() + F::one() + F::one()))
}

/// Forward of row (b, y) into `lik` (W values), with pi and t per plane ([N, W] blocks).
///
/// pi_i = exp(l_i - max) / sum_j exp(l_j - max) (the softmax of the masked warped logits),
/// s_i = clamp(sigma_i), t_i = pi_i exp(-e_i / s_i) / (2 s_i), lik = sum_i t_i.
#[inline(always)]
fn forward_row_impl<F: Real>(
    p: &Problem<'_, F>,
    (b, y): (usize, usize),
    sc: &mut Scratch<F>,
    lik: &mut [F],
    [pi_out, t_out]: [&mut [F]; 2],
) {
    let Dims {
        planes: n,
        height: h,
        width: w,
        ..
    } = p.dims;
    let (smin, smax, third) = consts::<F>();
    for (c, img) in sc.img.iter_mut().enumerate() {
        pad_into(img, row(p.image, (b * 3 + c) * h + y, w));
    }
    let tg: [&[F]; 3] = std::array::from_fn(|c| row(p.target, (b * 3 + c) * h + y, w));
    sc.mx.fill(F::neg_infinity());
    for i in 0..n {
        let pr = (b * n + i) * h + y;
        let sh = shift(p.disp[pr], w);
        let m = p.mask[pr];
        let lhat = &mut pi_out[i * w..(i + 1) * w];
        sample_row(row(p.logits, pr, w), sh, m, lhat);
        for (mx, &l) in sc.mx.iter_mut().zip(lhat.iter()) {
            *mx = mx.max(l);
        }
        sample_row(row(p.sigma, pr, w), sh, m, &mut sc.s[i * w..(i + 1) * w]);
        let e = &mut sc.e[i * w..(i + 1) * w];
        e.fill(F::zero());
        for (img, tgc) in sc.img.iter().zip(tg) {
            sample(img, sh, m, &mut sc.vr);
            for ((ex, &v), &t) in e.iter_mut().zip(&sc.vr).zip(tgc) {
                *ex = *ex + (v - t).abs();
            }
        }
    }
    lik.fill(F::zero()); // the softmax denominators first
    for i in 0..n {
        let el = &mut pi_out[i * w..(i + 1) * w];
        for ((v, &mx), acc) in el.iter_mut().zip(&sc.mx).zip(lik.iter_mut()) {
            *v = (*v - mx).exp_k();
            *acc = *acc + *v;
        }
    }
    for (inv, &acc) in sc.mx.iter_mut().zip(lik.iter()) {
        *inv = F::one() / acc;
    }
    lik.fill(F::zero());
    let two = F::one() + F::one();
    for i in 0..n {
        let r = i * w..(i + 1) * w;
        let it = pi_out[r.clone()]
            .iter_mut()
            .zip(&mut sc.s[r.clone()])
            .zip(&mut sc.e[r.clone()])
            .zip(&mut t_out[r.clone()])
            .zip(lik.iter_mut().zip(&sc.mx));
        for ((((pi, s), e), t), (lik, &inv)) in it {
            *pi = *pi * inv;
            *s = s.max(smin).min(smax);
            *e = *e * third;
            *t = *pi * (-*e / *s).exp_k() / (two * *s);
            *lik = *lik + *t;
        }
    }
}

/// Gradients of sum(grad * likelihood) on row (b, y), given `grad` (W values) and the row's
/// saved forward values, into `out`.
///
/// With G = grad: dL/dl_i = G (t_i - pi_i lik) (through the softmax), dL/ds_i =
/// G t_i (e_i / s_i - 1) / s_i where the clamp passes, dL/de_i = -G t_i / s_i, and the warped
/// values' derivative in d is the slope S[x0 + 1] - S[x0] of each source. The clamped sigma
/// and e are recomputed here (the same operations as the forward, so the same values).
#[inline(always)]
fn backward_row_impl<F: Real>(
    p: &Problem<'_, F>,
    (b, y): (usize, usize),
    grad: &[F],
    sc: &mut Scratch<F>,
    saved: RowSaved<'_, F>,
    out: RowGrads<'_, F>,
) {
    let RowGrads {
        logits: g_logits,
        sigma: g_sigma,
        disp: g_disp,
    } = out;
    let Dims {
        planes: n,
        height: h,
        width: w,
        ..
    } = p.dims;
    let (smin, smax, third) = consts::<F>();
    for (c, img) in sc.img.iter_mut().enumerate() {
        pad_into(img, row(p.image, (b * 3 + c) * h + y, w));
    }
    let tg: [&[F]; 3] = std::array::from_fn(|c| &row(p.target, (b * 3 + c) * h + y, w)[..w]);
    for i in 0..n {
        let pr = (b * n + i) * h + y;
        let sh = shift(p.disp[pr], w);
        let m = p.mask[pr];
        let r = i * w..(i + 1) * w;
        let (pi, t) = (&saved.pi[r.clone()], &saved.t[r]);
        pad_into(&mut sc.src, row(p.logits, pr, w));
        pad_into(&mut sc.src2, row(p.sigma, pr, w));
        let span = sh.base..sh.base + w + 1;
        let (ls, zs) = (&sc.src[span.clone()], &sc.src2[span.clone()]);
        let im: [&[F]; 3] = std::array::from_fn(|c| &sc.img[c][span.clone()]);
        let (grad, lik, pi, t) = (&grad[..w], &saved.lik[..w], &pi[..w], &t[..w]);
        let (g_vl, g_vs, slope) = (&mut sc.g_vl[..w], &mut sc.g_vs[..w], &mut sc.slope[..w]);
        for x in 0..w {
            let shat = (zs[x] + sh.a * (zs[x + 1] - zs[x])) * m;
            let inr = if shat >= smin && shat <= smax {
                F::one()
            } else {
                F::zero()
            };
            let s = shat.max(smin).min(smax);
            let mut e = F::zero();
            let mut dv = [F::zero(); 3];
            let mut ds = [F::zero(); 3];
            for c in 0..3 {
                let (s0, s1) = (im[c][x], im[c][x + 1]);
                let v = (s0 + sh.a * (s1 - s0)) * m;
                e = e + (v - tg[c][x]).abs();
                dv[c] = v - tg[c][x];
                ds[c] = s1 - s0;
            }
            let e = e * third;
            let g = grad[x];
            let gt = g * t[x];
            let vl = (gt - pi[x] * (g * lik[x])) * m;
            let inv = F::one() / s;
            let vs = inr * gt * (e * inv - F::one()) * inv * m;
            let g_e = -gt * inv * m * third;
            let mut sl = vl * (ls[x + 1] - ls[x]) + vs * (zs[x + 1] - zs[x]);
            for c in 0..3 {
                sl = sl + g_e * sign(dv[c]) * ds[c];
            }
            g_vl[x] = vl;
            g_vs[x] = vs;
            slope[x] = sl;
        }
        g_disp[i] = lane_sum(slope);
        transpose_shift(g_vl, sh, &mut sc.grad, &mut g_logits[i * w..(i + 1) * w]);
        transpose_shift(g_vs, sh, &mut sc.grad, &mut g_sigma[i * w..(i + 1) * w]);
    }
}

/// Adjoint of `sample` (without the mask): out[u] = (1 - a) g[u - k] + a g[u - k - 1].
#[inline(always)]
fn transpose_shift<F: Real>(g: &[F], sh: Shift<F>, buf: &mut [F], out: &mut [F]) {
    let w = g.len();
    pad_into(buf, g);
    // u - k + P = u + 2P - base, with 2P - base >= 1
    let off = 2 * (w + 1) - sh.base;
    let one_a = F::one() - sh.a;
    let hi = &buf[off..off + w];
    let lo = &buf[off - 1..off - 1 + w];
    for ((o, &g0), &g1) in out.iter_mut().zip(hi).zip(lo) {
        *o = one_a * g0 + sh.a * g1;
    }
}

dispatch!(
    /// The likelihood of row (b, y) into `lik` (W values), pi and t into the saved blocks.
    forward_row, forward_row_avx2, forward_row_impl,
    (p: &Problem<'_, F>, by: (usize, usize), sc: &mut Scratch<F>, lik: &mut [F], saved: [&mut [F]; 2])
);
dispatch!(
    /// Gradients of sum(grad * likelihood) on row (b, y), given `grad` (W values), into `out`.
    backward_row, backward_row_avx2, backward_row_impl,
    (p: &Problem<'_, F>, by: (usize, usize), grad: &[F], sc: &mut Scratch<F>, saved: RowSaved<'_, F>,
     out: RowGrads<'_, F>)
);
