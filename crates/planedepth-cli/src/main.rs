//! The `planedepth` binary: parses arguments and maps errors to exit codes.

use std::process::ExitCode;

use clap::Parser;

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
    let cli = planedepth_cli::args::Cli::parse();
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
            eprintln!("error: {err:#}");
            ExitCode::from(planedepth_cli::exit::code(&err))
        }
    }
}
