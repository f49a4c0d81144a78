//! planedepth-cli: the run logic of the `planedepth` binary (kept in a library so it is
//! testable). I/O, the ONNX session, progress bars, parallel pipelines and error reporting
//! live here; the geometry lives in `planedepth-core`.

pub mod args;
pub mod atomic;
pub mod bev;
pub mod cmd;
pub mod colormap;
pub mod exit;
pub mod failures;
pub mod gate;
pub mod model_meta;
pub mod ort_runtime;
pub mod picture;
pub mod ply;
pub mod progress;
pub mod stale;
pub mod warn;

/// Runs one parsed command line.
pub fn run(cli: args::Cli) -> anyhow::Result<()> {
    warn::set_quiet(cli.quiet);
    match cli.command {
        args::Command::Planes(a) => cmd::planes::run(a),
        args::Command::ExportGt(a) => cmd::export_gt::run(a),
        args::Command::Eval(a) => cmd::eval::run(a),
        args::Command::Compare(a) => cmd::compare::run(a),
        args::Command::Infer(a) => cmd::infer::run(a),
        args::Command::Info(a) => cmd::info::run(a),
        args::Command::Completions(a) => cmd::shell::completions(a),
        args::Command::Man => cmd::shell::man(),
    }
}
