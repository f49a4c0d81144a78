//! `planedepth export-gt` (to be written).

/// Arguments of `planedepth export-gt`.
#[derive(Debug, clap::Args)]
pub struct ExportGtArgs {}

/// Runs the command.
pub fn run(_args: ExportGtArgs) -> anyhow::Result<()> {
    anyhow::bail!("`export-gt` is not implemented yet")
}
