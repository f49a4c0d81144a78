//! `--keep-going`: the one way `infer`, `export-gt` and `eval` treat a failed input. Without
//! it the first error is the command's error; with it each error is kept, the run goes on,
//! and at the end every failure is printed as `failed: MESSAGE` and the command fails with a
//! count.

use std::path::Path;

use anyhow::{bail, Result};

/// `p` as it appears in a message: as is when it is printable UTF-8, otherwise quoted with
/// escapes (a newline in a name cannot split a `failed:` line, and a non-UTF-8 byte shows as
/// `\xNN` rather than being replaced).
pub fn name(p: &Path) -> String {
    match p.to_str() {
        Some(s) if !s.chars().any(char::is_control) => s.to_string(),
        _ => {
            let bytes = std::os::unix::ffi::OsStrExt::as_bytes(p.as_os_str());
            format!("\"{}\"", bytes.escape_ascii())
        }
    }
}

/// The failures of a prediction stream as one `--keep-going` outcome: sorted by path;
/// without `keep_going` the first (by path) is the error.
pub fn from_stream(
    failed: Vec<(std::path::PathBuf, anyhow::Error)>,
    keep_going: bool,
) -> Result<Failures> {
    let mut failed: Vec<(std::path::PathBuf, String)> = failed
        .into_iter()
        .map(|(p, e)| (p, format!("{e:#}")))
        .collect();
    failed.sort();
    if let (false, Some((path, msg))) = (keep_going, failed.first()) {
        bail!(
            "{}: {msg} (use --keep-going to continue past bad inputs)",
            name(path)
        );
    }
    let mut failures = Failures::new(true);
    for (path, msg) in failed {
        failures.push(format!("{}: {msg}", name(&path)));
    }
    Ok(failures)
}

/// Failures collected over one run.
#[derive(Debug, Default)]
pub struct Failures {
    keep_going: bool,
    messages: Vec<String>,
}

impl Failures {
    /// An empty collection for a run with or without `--keep-going`.
    pub fn new(keep_going: bool) -> Self {
        Failures {
            keep_going,
            messages: Vec::new(),
        }
    }

    /// The value of `r`; an error is kept (`Ok(None)`) with `--keep-going` and returned
    /// otherwise.
    pub fn note<T>(&mut self, r: Result<T>) -> Result<Option<T>> {
        match r {
            Ok(v) => Ok(Some(v)),
            Err(e) if self.keep_going => {
                self.messages.push(format!("{e:#}"));
                Ok(None)
            }
            Err(e) => Err(e),
        }
    }

    /// Keeps a failure that is already a message.
    pub fn push(&mut self, message: String) {
        self.messages.push(message);
    }

    /// Number of failures.
    pub fn len(&self) -> usize {
        self.messages.len()
    }

    /// True when nothing failed.
    pub fn is_empty(&self) -> bool {
        self.messages.is_empty()
    }

    /// Prints every failure to stderr as `failed: MESSAGE`.
    pub fn print(&self) {
        for m in &self.messages {
            crate::errln!("failed: {m}");
        }
    }

    /// `Ok` when nothing failed; otherwise prints the failures and fails with
    /// `summary(count)`.
    pub fn finish(&self, summary: impl FnOnce(usize) -> String) -> Result<()> {
        if self.is_empty() {
            return Ok(());
        }
        self.print();
        bail!("{}", summary(self.len()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::ffi::OsStrExt;

    #[test]
    fn names_are_quoted_only_when_needed() {
        assert_eq!(name(Path::new("a/b c.png")), "a/b c.png");
        assert_eq!(name(Path::new("a\nb.png")), "\"a\\nb.png\"");
        let raw = std::ffi::OsStr::from_bytes(b"x\xffy.png");
        assert_eq!(name(Path::new(raw)), "\"x\\xffy.png\"");
    }

    #[test]
    fn keeps_or_returns_errors() {
        let mut f = Failures::new(true);
        assert_eq!(f.note(Ok::<_, anyhow::Error>(3)).ok().flatten(), Some(3));
        assert!(f
            .note::<u8>(Err(anyhow::anyhow!("bad")))
            .is_ok_and(|v| v.is_none()));
        assert_eq!(f.len(), 1);
        let e = f.finish(|n| format!("{n} failed")).unwrap_err();
        assert_eq!(e.to_string(), "1 failed");
        let mut f = Failures::new(false);
        assert!(f.note::<u8>(Err(anyhow::anyhow!("bad"))).is_err());
        assert!(f.is_empty() && f.finish(|_| String::new()).is_ok());
    }
}
