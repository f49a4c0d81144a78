//! Top-level command line: the subcommands and their flags (one module per subcommand) and the
//! value parsers they share ([`parse`]). The commands in `cmd/` take these typed values;
//! nothing here imports a command.

pub mod compare;
pub mod eval;
pub mod export_gt;
pub mod infer;
pub mod info;
pub mod parse;
pub mod planes;
pub mod shell;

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
    Planes(planes::PlanesArgs),
    /// Export KITTI ground-truth depth (velodyne or improved PNGs) for a split.
    ExportGt(export_gt::ExportGtArgs),
    /// Evaluate predictions against ground truth with the Eigen protocol.
    Eval(eval::EvalArgs),
    /// Compare `eval --json` runs: a table of every metric, paired bootstrap intervals.
    Compare(compare::CompareArgs),
    /// Run the exported network on images and videos: depth, ground mask, confidence, point
    /// clouds, videos.
    Infer(infer::InferArgs),
    /// Show an exported model's metadata and its plane set.
    Info(info::InfoArgs),
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell) to stdout.
    Completions(shell::CompletionsArgs),
    /// Print a man page (roff) to stdout: `planedepth man > planedepth.1` is the top page,
    /// `planedepth man infer` the page planedepth-infer(1); `--out DIR` writes them all.
    Man(shell::ManArgs),
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    #[test]
    fn every_subcommand_has_a_man_page_name() {
        let names: Vec<String> = super::Cli::command()
            .get_subcommands()
            .map(|c| c.get_name().to_string())
            .collect();
        assert_eq!(names, super::shell::MAN_PAGES);
    }
}
