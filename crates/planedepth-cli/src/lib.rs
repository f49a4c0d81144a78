//! planedepth-cli: the run logic of the `planedepth` binary (kept in a library so it is
//! testable): flags, file inputs and outputs, pictures, progress bars and error reporting.
//! Prediction (the ONNX session, the streaming pipeline) is the `planedepth` library's; the
//! geometry lives in `planedepth-core`.

pub mod atomic;
pub mod cli;
pub mod cmd;
pub mod decode;
pub mod exit;
pub mod failures;
pub mod flock;
pub mod frame_warnings;
pub mod gate;
pub mod gt;
pub mod model;
pub mod paths;
pub mod progress;
pub mod render;
pub mod sequence;
pub mod stale;
pub mod stdout;
pub mod threads;
pub mod video;
pub mod warn;

/// Runs one parsed command line.
pub fn run(cli: cli::Cli) -> anyhow::Result<()> {
    warn::set_quiet(cli.quiet);
    match cli.command {
        cli::Command::Planes(a) => cmd::planes::run(a),
        cli::Command::ExportGt(a) => cmd::export_gt::run(a),
        cli::Command::Eval(a) => cmd::eval::run(a),
        cli::Command::Compare(a) => cmd::compare::run(a),
        cli::Command::Infer(a) => cmd::infer::run(a),
        cli::Command::Info(a) => cmd::info::run(a),
        cli::Command::Completions(a) => cmd::shell::completions(a),
        cli::Command::Man => cmd::shell::man(),
    }
}
