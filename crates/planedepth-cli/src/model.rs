//! `--model` when it is not given.

use std::path::PathBuf;

use anyhow::{Context, Result};

/// The model used when `--model` is not given: `$PLANEDEPTH_MODEL`, then the bundled model
/// ([`planedepth::default_model`]).
pub fn default_model() -> Result<PathBuf> {
    planedepth::default_model().context(
        "no --model given and the bundled models/planedepth-tiny-synth.onnx was not found in \
             the build workspace or the executable's install tree (set PLANEDEPTH_MODEL or pass \
             --model; the working directory is not searched)",
    )
}
