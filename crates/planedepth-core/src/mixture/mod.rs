//! Laplace-mixture composition of the plane maps into one disparity per pixel (paper
//! Sec. 3.1, Eq. pred_depth; official `DepthDecoder.forward`).
//!
//! Two rules:
//! * [`compose_official`] (default, training and test time in the official code):
//!   `π = softmax(l·mask)`, `w_i ∝ mask_i·π_i/σ_i` normalised, `disp = Σ w_i·d_i`.
//! * [`compose_density`] (the paper's Eq. pred_depth): `p_i = Σ_j π_j e^{−|D_i−D_j|/σ_j}/(2σ_j)`,
//!   `D̂ = Σ p_i D_i / Σ p_i` in net depth, and the MMP confidence of the supplement.
//!
//! Inputs are the network's `[N][H][W]` buffers: raw logits (the mask is applied inside)
//! and σ (clamped to `[0.01, 1]` inside, as the official `sigmaconv` does). Work is
//! parallel over rows; each row is processed plane by plane over contiguous columns.

mod density;
mod fastexp;

pub use density::{compose_density, compose_density_naive, DENSITY_PRUNE_EPS};
pub use fastexp::{exp_neg, EXP_FLUSH};

use rayon::prelude::*;

use crate::planes::PlaneMaps;
use crate::{Error, Result};

/// Lower clamp of σ (official `sigmaconv`: `sigmoid(..).clamp(0.01, 1)`).
pub const SIGMA_MIN: f32 = 0.01;
/// Upper clamp of σ.
pub const SIGMA_MAX: f32 = 1.0;

/// Which composition rule to apply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Rule {
    /// The official peak-height rule `w_i ∝ mask_i·π_i/σ_i` (default).
    #[default]
    Official,
    /// The paper's mixture density `p_i` (Eq. pred_depth), pruned.
    Density,
}

/// Per-pixel results of a composition, each `H·W` values in row-major order.
#[derive(Debug, Clone, PartialEq)]
pub struct Composition {
    /// Height `H`.
    pub height: usize,
    /// Width `W`.
    pub width: usize,
    /// Composed disparity in px at width `W` (official `disp`).
    pub disp: Vec<f32>,
    /// Total normalised weight on the ground planes (planes `n_vertical..N`).
    pub ground_prob: Vec<f32>,
    /// Largest normalised weight (official rule) or `max p_j/Σ p_k` (density rule, the
    /// per-pixel term of the supplement's MMP).
    pub confidence: Vec<f32>,
    /// Index of the plane with the largest weight.
    pub argmax: Vec<u32>,
}

impl Composition {
    /// The mean of `confidence` over all pixels: the supplement's MMP metric when the
    /// composition used [`Rule::Density`].
    pub fn mean_confidence(&self) -> f32 {
        if self.confidence.is_empty() {
            return 0.0;
        }
        (self.confidence.iter().map(|&c| c as f64).sum::<f64>() / self.confidence.len() as f64)
            as f32
    }
}

/// Composes with the chosen rule (see [`compose_official`] and [`compose_density`]).
pub fn compose(
    rule: Rule,
    logits: &[f32],
    sigma: &[f32],
    maps: &PlaneMaps,
    n_vertical: usize,
) -> Result<Composition> {
    match rule {
        Rule::Official => compose_official(logits, sigma, maps, n_vertical),
        Rule::Density => compose_density(logits, sigma, maps, n_vertical),
    }
}

pub(crate) fn check_inputs(
    logits: &[f32],
    sigma: &[f32],
    maps: &PlaneMaps,
    n_vertical: usize,
) -> Result<()> {
    let n = maps.len();
    if maps.disp.len() != n || maps.mask.len() != n {
        return Err(Error::Shape(format!(
            "plane maps hold {}/{} values, expected {}x{}x{} = {n}",
            maps.disp.len(),
            maps.mask.len(),
            maps.n_planes,
            maps.height,
            maps.width
        )));
    }
    for (name, buf) in [("logits", logits), ("sigma", sigma)] {
        if buf.len() != n {
            return Err(Error::Shape(format!(
                "{name} has {} values, expected {}x{}x{} = {n}",
                buf.len(),
                maps.n_planes,
                maps.height,
                maps.width
            )));
        }
    }
    if n_vertical > maps.n_planes {
        return Err(Error::InvalidArgument(format!(
            "n_vertical = {n_vertical} exceeds the {} planes",
            maps.n_planes
        )));
    }
    Ok(())
}

pub(crate) fn alloc(maps: &PlaneMaps) -> Composition {
    let hw = maps.height * maps.width;
    Composition {
        height: maps.height,
        width: maps.width,
        disp: vec![0.0; hw],
        ground_prob: vec![0.0; hw],
        confidence: vec![0.0; hw],
        argmax: vec![0; hw],
    }
}

/// Per-row scratch of the official rule.
struct RowScratch {
    max: Vec<f32>,
    sum_w: Vec<f32>,
    sum_wd: Vec<f32>,
    sum_g: Vec<f32>,
    best: Vec<f32>,
}

/// One plane's row of inputs.
struct AccRow<'a> {
    l: &'a [f32],
    s: &'a [f32],
    m: &'a [f32],
    d: &'a [f32],
}

/// Adds one plane's weights to a row's accumulators (all slices re-cut to the row width so
/// that the loop has no bounds checks and vectorises).
#[inline(always)]
fn accumulate_plane(x: AccRow<'_>, s: &mut RowScratch, arg: &mut [u32], idx: u32, ground: bool) {
    let w = arg.len();
    let (l, sg, m, d) = (&x.l[..w], &x.s[..w], &x.m[..w], &x.d[..w]);
    let (mx, sum_w, sum_wd) = (&s.max[..w], &mut s.sum_w[..w], &mut s.sum_wd[..w]);
    let (sum_g, best) = (&mut s.sum_g[..w], &mut s.best[..w]);
    for c in 0..w {
        let e = exp_neg(l[c] * m[c] - mx[c]);
        let wt = e * m[c] / sg[c].clamp(SIGMA_MIN, SIGMA_MAX);
        sum_w[c] += wt;
        sum_wd[c] += wt * d[c];
        if ground {
            sum_g[c] += wt;
        }
        let better = wt > best[c];
        best[c] = if better { wt } else { best[c] };
        arg[c] = if better { idx } else { arg[c] };
    }
}

/// The official composition (official `DepthDecoder.forward`, reference §3):
/// `l' = l·mask` (masked planes get logit 0), `π = softmax(l')`, `w_i = mask_i·π_i/σ_i`
/// normalised to sum 1, `disp = Σ_i w_i·d_i`. Numerically stable for any finite logits
/// (the per-pixel maximum is subtracted before `exp`); σ is clamped to `[0.01, 1]`.
/// `ground_prob = Σ_{i ≥ n_vertical} w_i`, `confidence = max_i w_i`, `argmax = argmax_i w_i`
/// (first index on ties). A pixel whose planes are all masked gets 0 everywhere.
pub fn compose_official(
    logits: &[f32],
    sigma: &[f32],
    maps: &PlaneMaps,
    n_vertical: usize,
) -> Result<Composition> {
    check_inputs(logits, sigma, maps, n_vertical)?;
    let mut out = alloc(maps);
    let w = maps.width;
    if w == 0 || maps.height == 0 {
        return Ok(out);
    }
    let n = maps.n_planes;
    let new_scratch = || RowScratch {
        max: vec![0.0; w],
        sum_w: vec![0.0; w],
        sum_wd: vec![0.0; w],
        sum_g: vec![0.0; w],
        best: vec![0.0; w],
    };
    out.disp
        .par_chunks_mut(w)
        .zip(out.ground_prob.par_chunks_mut(w))
        .zip(out.confidence.par_chunks_mut(w))
        .zip(out.argmax.par_chunks_mut(w))
        .enumerate()
        .for_each_init(new_scratch, |s, (r, (((disp, ground), conf), arg))| {
            s.max.fill(f32::NEG_INFINITY);
            for i in 0..n {
                let rr = maps.row_range(i, r);
                let (l, m) = (&logits[rr.clone()], &maps.mask[rr]);
                for ((mx, &l), &m) in s.max.iter_mut().zip(l).zip(m) {
                    *mx = mx.max(l * m);
                }
            }
            s.sum_w.fill(0.0);
            s.sum_wd.fill(0.0);
            s.sum_g.fill(0.0);
            s.best.fill(-1.0);
            arg.fill(0);
            for i in 0..n {
                let rr = maps.row_range(i, r);
                accumulate_plane(
                    AccRow {
                        l: &logits[rr.clone()],
                        s: &sigma[rr.clone()],
                        m: &maps.mask[rr.clone()],
                        d: &maps.disp[rr],
                    },
                    s,
                    arg,
                    i as u32,
                    i >= n_vertical,
                );
            }
            for c in 0..w {
                let sw = s.sum_w[c];
                if sw > 0.0 {
                    disp[c] = s.sum_wd[c] / sw;
                    ground[c] = s.sum_g[c] / sw;
                    conf[c] = s.best[c] / sw;
                } else {
                    disp[c] = 0.0;
                    ground[c] = 0.0;
                    conf[c] = 0.0;
                    arg[c] = 0;
                }
            }
        });
    Ok(out)
}
