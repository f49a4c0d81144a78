//! `planedepth infer` (to be written).

/// Arguments of `planedepth infer`.
#[derive(Debug, clap::Args)]
pub struct InferArgs {}

/// Runs the command.
pub fn run(_args: InferArgs) -> anyhow::Result<()> {
    anyhow::bail!("`infer` is not implemented yet")
}
