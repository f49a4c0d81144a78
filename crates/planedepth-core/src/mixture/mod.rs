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
mod official;

pub use density::{compose_density, compose_density_naive, DENSITY_PRUNE_EPS};
pub use fastexp::{exp_neg, EXP_FLUSH};
pub use official::{compose_official, compose_official_rows};

use crate::planes::PlaneMaps;
use crate::{Error, Result};

/// Lower clamp of σ (official `sigmaconv`: `sigmoid(..).clamp(0.01, 1)`).
pub const SIGMA_MIN: f32 = 0.01;
/// Upper clamp of σ.
pub const SIGMA_MAX: f32 = 1.0;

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
    /// composition is [`compose_density`].
    pub fn mean_confidence(&self) -> f32 {
        if self.confidence.is_empty() {
            return 0.0;
        }
        (self.confidence.iter().map(|&c| c as f64).sum::<f64>() / self.confidence.len() as f64)
            as f32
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
