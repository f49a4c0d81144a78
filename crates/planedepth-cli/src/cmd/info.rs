//! `planedepth info` (to be written).

/// Arguments of `planedepth info`.
#[derive(Debug, clap::Args)]
pub struct InfoArgs {}

/// Runs the command.
pub fn run(_args: InfoArgs) -> anyhow::Result<()> {
    anyhow::bail!("`info` is not implemented yet")
}
