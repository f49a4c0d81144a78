//! Top-level command line: the subcommands and their flags (each subcommand's flag struct
//! lives beside its run logic in `cmd/`; the value parsers they share are [`crate::parse`]).

use clap::{Parser, Subcommand};

/// PlaneDepth: metric depth, ground masks and point clouds from camera frames.
#[derive(Debug, Parser)]
#[command(name = "planedepth", version, about, long_about = None)]
pub struct Cli {
    /// No warnings and no progress on stderr (errors and the final summary remain).
    #[arg(long, short = 'q', global = true)]
    pub quiet: bool,
    /// The subcommand to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print the plane set as the network sees it for a given input size and crop.
    Planes(crate::cmd::planes::PlanesArgs),
    /// Export KITTI ground-truth depth (velodyne or improved PNGs) for a split.
    ExportGt(crate::cmd::export_gt::ExportGtArgs),
    /// Evaluate predictions against ground truth with the Eigen protocol.
    Eval(crate::cmd::eval::EvalArgs),
    /// Compare `eval --json` runs: a table of every metric, paired bootstrap intervals.
    Compare(crate::cmd::compare::CompareArgs),
    /// Run the exported network on images: depth, ground mask, confidence, point clouds.
    Infer(crate::cmd::infer::InferArgs),
    /// Show an exported model's metadata and its plane set.
    Info(crate::cmd::info::InfoArgs),
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell) to stdout.
    Completions(crate::cmd::shell::CompletionsArgs),
    /// Print the man page planedepth(1) (roff) to stdout: `planedepth man > planedepth.1`.
    Man,
}
