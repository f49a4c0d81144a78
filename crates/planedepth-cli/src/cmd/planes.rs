//! `planedepth planes` (to be written).

/// Arguments of `planedepth planes`.
#[derive(Debug, clap::Args)]
pub struct PlanesArgs {}

/// Runs the command.
pub fn run(_args: PlanesArgs) -> anyhow::Result<()> {
    anyhow::bail!("`planes` is not implemented yet")
}
