//! The flags of `planedepth completions` and `planedepth man`.

use std::path::PathBuf;

/// Arguments of `planedepth completions`.
#[derive(Debug, clap::Args)]
pub struct CompletionsArgs {
    /// The shell to write a completion script for.
    #[arg(value_enum)]
    pub shell: clap_complete::Shell,
}

/// The subcommands that have a man page of their own, `planedepth-NAME(1)` (the names of
/// [`super::Command`]'s variants; a unit test keeps the two lists equal).
pub const MAN_PAGES: [&str; 8] = [
    "planes",
    "export-gt",
    "eval",
    "compare",
    "infer",
    "info",
    "completions",
    "man",
];

/// Arguments of `planedepth man`.
#[derive(Debug, clap::Args)]
pub struct ManArgs {
    /// The subcommand whose page `planedepth-SUBCOMMAND(1)` to print (none: the top page
    /// `planedepth(1)`).
    #[arg(value_parser = clap::builder::PossibleValuesParser::new(MAN_PAGES))]
    pub subcommand: Option<String>,
    /// Write every page (`planedepth.1`, `planedepth-infer.1`, …) into this folder instead of
    /// printing one (the folder is created; existing pages are kept unless `--overwrite`).
    #[arg(long, value_name = "DIR", conflicts_with = "subcommand")]
    pub out: Option<PathBuf>,
    /// Replace pages that already exist in `--out`.
    #[arg(long, requires = "out")]
    pub overwrite: bool,
}
