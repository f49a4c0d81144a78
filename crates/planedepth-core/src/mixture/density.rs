//! The paper's mixture-density composition (Eq. pred_depth) and the supplement's MMP.
//!
//! Per pixel, with `π = softmax(l·mask)`, σ clamped to `[0.01, 1]` and plane depths
//! `D_i = 0.1·0.58·W/d_i` (net units, the official `depth`):
//! `p_i = mask_i·Σ_j a_j·e^{−|D_i−D_j|/σ_j}` with `a_j = mask_j·π_j/(2σ_j)`,
//! `D̂ = Σ p_i D_i / Σ p_i`, `disp = 0.1·0.58·W/D̂`, `confidence = max_i p_i/Σ p_k`
//! (the per-pixel MMP term), `ground_prob = Σ_{i≥N_v} p_i/Σ p_k`, `argmax = argmax_i p_i`.
//! Masked planes take no part (they are neither sources nor targets). Maths in `f64`.
//!
//! # Pruning bound
//! Every valid `p_i` contains its own term `a_i`, so `Z = Σ p_i ≥ Z_lb = Σ_i mask_i·a_i`.
//! With `τ = ε·Z_lb/N²` ([`DENSITY_PRUNE_EPS`] = ε), component `j` is skipped when `a_j < τ`
//! and otherwise only reaches the planes with `|D_i − D_j| ≤ σ_j·ln(a_j/τ)`: every dropped
//! term is below `τ`, there are fewer than `N²` of them, so the dropped mass is below
//! `ε·Z`. `Z` and the per-plane probabilities change by less than `ε` relative, and `D̂` by
//! less than `ε·D_max/D_min` (over the valid planes of the pixel; ≤ 1e-9 for any realistic
//! plane set) — far below half an `f32` ulp (6e-8), so the `f32` outputs equal the naive
//! O(N²) ones except when a value sits within that distance of an `f32` rounding boundary.
//! Planes are visited in depth order, so the reach is a contiguous window.

use rayon::prelude::*;

use super::{alloc, check_inputs, Composition, SIGMA_MAX, SIGMA_MIN};
use crate::camera::{KITTI_FX_NORM, NET_BASELINE};
use crate::planes::PlaneMaps;
use crate::Result;

/// ε of the pruning bound: the pruned density drops less than `ε·Σ p` of the mass.
pub const DENSITY_PRUNE_EPS: f64 = 1e-15;

/// Per-row scratch: the row's inputs transposed to `[col][plane]`, and per-pixel buffers.
struct Scratch {
    l: Vec<f32>,
    s: Vec<f32>,
    d: Vec<f32>,
    m: Vec<f32>,
    a: Vec<f64>,
    dep: Vec<f64>,
    sig: Vec<f64>,
    p: Vec<f64>,
    order: Vec<usize>,
}

impl Scratch {
    fn new(n: usize, w: usize) -> Self {
        Self {
            l: vec![0.0; n * w],
            s: vec![0.0; n * w],
            d: vec![0.0; n * w],
            m: vec![0.0; n * w],
            a: vec![0.0; n],
            dep: vec![0.0; n],
            sig: vec![0.0; n],
            p: vec![0.0; n],
            order: Vec::with_capacity(n),
        }
    }
}

/// The paper's density rule (Eq. pred_depth) with the pruning described in the module
/// docs (identical to [`compose_density_naive`] up to the stated bound).
pub fn compose_density(
    logits: &[f32],
    sigma: &[f32],
    maps: &PlaneMaps,
    n_vertical: usize,
) -> Result<Composition> {
    run(logits, sigma, maps, n_vertical, true)
}

/// The paper's density rule as the plain O(N²) double sum over planes (the reference the
/// pruned [`compose_density`] is tested and benchmarked against).
pub fn compose_density_naive(
    logits: &[f32],
    sigma: &[f32],
    maps: &PlaneMaps,
    n_vertical: usize,
) -> Result<Composition> {
    run(logits, sigma, maps, n_vertical, false)
}

fn run(
    logits: &[f32],
    sigma: &[f32],
    maps: &PlaneMaps,
    n_vertical: usize,
    prune: bool,
) -> Result<Composition> {
    check_inputs(logits, sigma, maps, n_vertical)?;
    let mut out = alloc(maps);
    let (n, w) = (maps.n_planes, maps.width);
    if w == 0 || maps.height == 0 || n == 0 {
        return Ok(out);
    }
    let k = NET_BASELINE * KITTI_FX_NORM * w as f64;
    out.disp
        .par_chunks_mut(w)
        .zip(out.ground_prob.par_chunks_mut(w))
        .zip(out.confidence.par_chunks_mut(w))
        .zip(out.argmax.par_chunks_mut(w))
        .enumerate()
        .for_each_init(
            || Scratch::new(n, w),
            |s, (r, (((disp, ground), conf), arg))| {
                for i in 0..n {
                    let rr = maps.row_range(i, r);
                    let src = [
                        &logits[rr.clone()],
                        &sigma[rr.clone()],
                        &maps.disp[rr.clone()],
                        &maps.mask[rr],
                    ];
                    for (dst, src) in [&mut s.l, &mut s.s, &mut s.d, &mut s.m]
                        .into_iter()
                        .zip(src)
                    {
                        for (c, &v) in src.iter().enumerate() {
                            dst[c * n + i] = v;
                        }
                    }
                }
                for c in 0..w {
                    let px = c * n..(c + 1) * n;
                    let (dd, gg, cc, aa) = pixel(s, px, k, n_vertical, prune);
                    disp[c] = dd;
                    ground[c] = gg;
                    conf[c] = cc;
                    arg[c] = aa;
                }
            },
        );
    Ok(out)
}

/// One pixel's composed depth, ground probability, peak mixture probability and its
/// plane, from the pixel's N plane values in `s` (`px` selects them).
fn pixel(
    s: &mut Scratch,
    px: std::ops::Range<usize>,
    k: f64,
    n_vertical: usize,
    prune: bool,
) -> (f32, f32, f32, u32) {
    let (l, sg, d, m) = (
        &s.l[px.clone()],
        &s.s[px.clone()],
        &s.d[px.clone()],
        &s.m[px],
    );
    component_weights((l, sg, d, m), k, (&mut s.a, &mut s.sig, &mut s.dep));
    s.p.fill(0.0);
    if prune {
        pruned_density(m, (&s.a, &s.dep, &s.sig), &mut s.order, &mut s.p);
    } else {
        exact_density(m, (&s.a, &s.dep, &s.sig), &mut s.p);
    }
    moments(&s.p, m, &s.dep, n_vertical, k)
}

/// Per plane: the mixture weight a_i = m_i softmax(l m)_i / (2 sigma_i), the clamped sigma
/// and the plane's depth k / d_i.
#[inline(always)]
fn component_weights(
    (l, sg, d, m): (&[f32], &[f32], &[f32], &[f32]),
    k: f64,
    (a, sig, dep): (&mut [f64], &mut [f64], &mut [f64]),
) {
    let n = l.len();
    let mut mx = f64::NEG_INFINITY;
    for i in 0..n {
        mx = mx.max(l[i] as f64 * m[i] as f64);
    }
    let mut sum_e = 0.0;
    for i in 0..n {
        let e = (l[i] as f64 * m[i] as f64 - mx).exp();
        a[i] = e;
        sum_e += e;
    }
    for i in 0..n {
        let s = (sg[i].clamp(SIGMA_MIN, SIGMA_MAX)) as f64;
        sig[i] = s;
        a[i] = m[i] as f64 * (a[i] / sum_e) / (2.0 * s);
        dep[i] = k / d[i] as f64;
    }
}

/// The mixture density at every valid plane's depth, p_i = sum_j a_j exp(-|z_i - z_j| / s_j),
/// with the terms below `DENSITY_PRUNE_EPS` of the total left out: the planes are visited in
/// depth order (the order of the previous pixel is reused while it still holds) and each
/// component only reaches the depths where its term can exceed the threshold.
#[inline(always)]
fn pruned_density(
    m: &[f32],
    (a, dep, sig): (&[f64], &[f64], &[f64]),
    order: &mut Vec<usize>,
    p: &mut [f64],
) {
    let n = m.len();
    let z_lb: f64 = (0..n).map(|i| m[i] as f64 * a[i]).sum();
    let tau = DENSITY_PRUNE_EPS * z_lb / (n * n) as f64;
    let valid = (0..n).filter(|&i| m[i] > 0.0).count();
    let reusable = order.len() == valid
        && order.iter().all(|&i| m[i] > 0.0)
        && order.windows(2).all(|p| dep[p[0]] <= dep[p[1]]);
    if !reusable {
        order.clear();
        order.extend((0..n).filter(|&i| m[i] > 0.0));
        order.sort_by(|&x, &y| dep[x].total_cmp(&dep[y]));
    }
    for (pos, &j) in order.iter().enumerate() {
        let aj = a[j];
        if !(aj >= tau && aj > 0.0) {
            continue;
        }
        let (dj, sj) = (dep[j], sig[j]);
        let reach = sj * (aj / tau).ln();
        p[j] += aj;
        for &i in order[..pos].iter().rev() {
            let delta = dj - dep[i];
            if delta > reach {
                break;
            }
            p[i] += aj * (-delta.abs() / sj).exp();
        }
        for &i in &order[pos + 1..] {
            let delta = dep[i] - dj;
            if delta > reach {
                break;
            }
            p[i] += aj * (-delta.abs() / sj).exp();
        }
    }
}

/// The mixture density at every valid plane's depth with every term (O(N^2)).
#[inline(always)]
fn exact_density(m: &[f32], (a, dep, sig): (&[f64], &[f64], &[f64]), p: &mut [f64]) {
    let n = m.len();
    for i in 0..n {
        if m[i] <= 0.0 {
            continue;
        }
        let mut acc = 0.0;
        for j in 0..n {
            if a[j] == 0.0 {
                continue; // exactly-zero terms (masked components)
            }
            acc += a[j] * (-(dep[i] - dep[j]).abs() / sig[j]).exp();
        }
        p[i] = acc;
    }
}

/// From the densities p: the density-weighted depth, the ground share, the peak share and
/// the peak's plane.
#[inline(always)]
fn moments(p: &[f64], m: &[f32], dep: &[f64], n_vertical: usize, k: f64) -> (f32, f32, f32, u32) {
    let (mut z, mut zd, mut zg, mut best, mut arg) = (0.0, 0.0, 0.0, -1.0, 0u32);
    for i in 0..m.len() {
        let pi = p[i] * m[i] as f64;
        z += pi;
        if pi > 0.0 {
            zd += pi * dep[i];
        }
        if i >= n_vertical {
            zg += pi;
        }
        if pi > best {
            best = pi;
            arg = i as u32;
        }
    }
    if z > 0.0 {
        let dhat = zd / z;
        ((k / dhat) as f32, (zg / z) as f32, (best / z) as f32, arg)
    } else {
        (0.0, 0.0, 0.0, 0)
    }
}
