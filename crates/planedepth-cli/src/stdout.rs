//! Standard output that ends quietly on a broken pipe (`planedepth info --json | head -1`):
//! `println!` panics when the reader has gone, these writes do not. After the first broken
//! pipe every later write is skipped, and the command goes on (its files are written and a
//! regression gate still exits 3), as ripgrep and other well-behaved filters do. Any other
//! write error (a full disk behind `> file`) is an error naming standard output.

use std::io::{self, Write};
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Result;

static CLOSED: AtomicBool = AtomicBool::new(false);

/// Writes `text` to standard output and flushes it; a broken pipe is not an error.
pub fn print(text: impl AsRef<[u8]>) -> Result<()> {
    if CLOSED.load(Ordering::Relaxed) {
        return Ok(());
    }
    let mut out = io::stdout().lock();
    match out.write_all(text.as_ref()).and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == io::ErrorKind::BrokenPipe => {
            CLOSED.store(true, Ordering::Relaxed);
            Ok(())
        }
        Err(e) => Err(anyhow::Error::new(e).context("cannot write to standard output")),
    }
}

/// Whether a write found standard output's reader gone.
pub fn closed() -> bool {
    CLOSED.load(Ordering::Relaxed)
}

/// Writes one line to standard error, ignoring a failure: a message must never turn into a
/// panic (`eprintln!` panics when stderr is a closed pipe, as under `2>&1 | head -1`).
pub fn err_line(args: std::fmt::Arguments<'_>) {
    let mut err = io::stderr().lock();
    let _ = err.write_fmt(args).and_then(|()| err.write_all(b"\n"));
}

/// Writes `text` to standard error as it is, ignoring a failure (see [`err_line`]).
pub fn err_text(text: &str) {
    let _ = io::stderr().lock().write_all(text.as_bytes());
}

/// `eprintln!` that never panics: [`err_line`] with `format!` arguments.
#[macro_export]
macro_rules! errln {
    ($($arg:tt)*) => {
        $crate::stdout::err_line(format_args!($($arg)*))
    };
}
