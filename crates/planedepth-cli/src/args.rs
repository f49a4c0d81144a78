//! Top-level command line. Each subcommand's flags live beside its run logic in `cmd/`.

use clap::{Parser, Subcommand};

/// PlaneDepth: metric depth, ground masks and point clouds from camera frames.
#[derive(Debug, Parser)]
#[command(name = "planedepth", version, about, long_about = None)]
pub struct Cli {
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
}
