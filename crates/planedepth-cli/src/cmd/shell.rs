//! `planedepth completions SHELL` and `planedepth man`: shell completions and a roff man page
//! generated from the clap definitions, so they always list the flags this build has.

use anyhow::{Context, Result};
use clap::CommandFactory;

use crate::cli::shell::CompletionsArgs;

/// Writes the completion script for `args.shell` to stdout.
pub fn completions(args: CompletionsArgs) -> Result<()> {
    let mut cmd = crate::cli::Cli::command();
    let mut out = Vec::new();
    clap_complete::generate(args.shell, &mut cmd, "planedepth", &mut out);
    crate::stdout::print(&out).context("cannot write the completion script to stdout")
}

/// Writes the man page `planedepth(1)` (roff) to stdout.
pub fn man() -> Result<()> {
    let cmd = crate::cli::Cli::command();
    let mut out = Vec::new();
    clap_mangen::Man::new(cmd)
        .render(&mut out)
        .context("cannot render the man page")?;
    crate::stdout::print(&out).context("cannot write the man page to stdout")
}
