//! The `planedepth` binary: parses arguments and maps errors to exit codes.

use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches};

/// The text after `planedepth ` for `--version`: the crate version, the ONNX Runtime in use
/// (or why none can be loaded) and the default model, each with the rule that found it; then
/// the execution providers the runtime offers and the device a run would use
/// (`PLANEDEPTH_DEVICE`, else the CPU).
fn long_version() -> String {
    let mut s = format!(
        "{}, {}; {}",
        env!("CARGO_PKG_VERSION"),
        planedepth::runtime::describe_runtime(None),
        planedepth::runtime::describe_default_model()
    );
    if planedepth::runtime::loaded_library().is_some() {
        let device = std::env::var("PLANEDEPTH_DEVICE").unwrap_or_else(|_| "cpu".into());
        s.push_str(&format!(
            "\nproviders: {}; device: {device}",
            planedepth::device::providers_offered().join(", ")
        ));
    }
    s
}

/// Makes a write over the file-size limit (`ulimit -f`) fail with `EFBIG`, which becomes an
/// error naming the output, instead of killing the process by `SIGXFSZ` with a temporary
/// file left behind.
#[allow(unsafe_code)]
fn ignore_sigxfsz() {
    // SAFETY: `signal` with `SIG_IGN` installs no handler code; it runs before any other
    // thread exists, and nothing in this program relies on SIGXFSZ's default action.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
}

fn main() -> ExitCode {
    ignore_sigxfsz();
    let mut command = planedepth_cli::cli::Cli::command();
    // Only `--version` loads ONNX Runtime here; every other command line parses as usual.
    let first = std::env::args_os().nth(1);
    if first.is_some_and(|a| a == "--version" || a == "-V") {
        // clap keeps `&'static str` versions; this string lives until the process exits.
        let version: &'static str = Box::leak(long_version().into_boxed_str());
        command = command.version(version);
    }
    let cli = planedepth_cli::cli::Cli::from_arg_matches(&command.get_matches())
        .unwrap_or_else(|e| e.exit());
    match planedepth_cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            // Broken pipe (e.g. `planedepth planes | head`) is not an error.
            if err
                .chain()
                .filter_map(|e| e.downcast_ref::<std::io::Error>())
                .any(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
            {
                return ExitCode::SUCCESS;
            }
            planedepth_cli::errln!("error: {err:#}");
            ExitCode::from(planedepth_cli::exit::code(&err))
        }
    }
}
