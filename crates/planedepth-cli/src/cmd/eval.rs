//! `planedepth eval` (to be written).

/// Arguments of `planedepth eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {}

/// Runs the command.
pub fn run(_args: EvalArgs) -> anyhow::Result<()> {
    anyhow::bail!("`eval` is not implemented yet")
}
