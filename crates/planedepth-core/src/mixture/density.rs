//! The paper's mixture density (Eq. pred_depth) and MMP (to be written).

use super::Composition;
use crate::planes::PlaneMaps;
use crate::{Error, Result};

/// Relative bound on the mass the pruned density may drop (to be written).
pub const DENSITY_PRUNE_EPS: f64 = 1e-15;

/// The paper's density rule, pruned (to be written).
pub fn compose_density(
    logits: &[f32],
    sigma: &[f32],
    maps: &PlaneMaps,
    n_vertical: usize,
) -> Result<Composition> {
    compose_density_naive(logits, sigma, maps, n_vertical)
}

/// The paper's density rule, naive O(N²) reference (to be written).
pub fn compose_density_naive(
    logits: &[f32],
    sigma: &[f32],
    maps: &PlaneMaps,
    n_vertical: usize,
) -> Result<Composition> {
    super::check_inputs(logits, sigma, maps, n_vertical)?;
    Err(Error::InvalidArgument(
        "density rule not implemented yet".into(),
    ))
}
