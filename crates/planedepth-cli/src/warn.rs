//! Warnings on stderr: each printed once per run, all silenced by `--quiet`.

use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

static QUIET: AtomicBool = AtomicBool::new(false);
static SAID: Mutex<BTreeSet<String>> = Mutex::new(BTreeSet::new());

/// Silences (or restores) warnings and progress output for the rest of the process.
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::SeqCst);
}

/// Whether `--quiet` is in force.
pub fn quiet() -> bool {
    QUIET.load(Ordering::SeqCst)
}

/// Prints `warning: MESSAGE` on stderr unless quiet or a warning of the same `key` was
/// already printed in this process (`message` is built only when printed). Returns whether
/// it printed.
pub fn once(key: &str, message: impl FnOnce() -> String) -> bool {
    if quiet() {
        return false;
    }
    let new = SAID
        .lock()
        .map(|mut said| said.insert(key.to_string()))
        .unwrap_or(true);
    if new {
        crate::errln!("warning: {}", message());
    }
    new
}
