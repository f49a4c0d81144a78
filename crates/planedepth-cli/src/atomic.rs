//! Atomic file output: write to a temporary file beside the target, then rename, so a
//! reader never sees a partial file and an interrupted run leaves no corrupted output.
//!
//! Temporary names are `.pdtmp.<pid>.<n>` (at most 35 bytes, whatever the target's name):
//! they fit any file-name limit, and [`crate::stale`] recognises and removes those left by a
//! killed run. The writer holds an exclusive `flock` on its temporary from its creation to
//! its rename, which is how [`crate::stale`] tells a live writer (in any PID namespace)
//! from a dead one.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context, Result};

/// The prefix of every temporary file and folder this tool writes.
pub const TEMP_PREFIX: &str = ".pdtmp.";

/// A fresh temporary path beside `path` (same directory, so the final rename stays on one
/// file system), unique within this process.
pub fn temp_path(path: &Path) -> PathBuf {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!("{TEMP_PREFIX}{}.{n}", std::process::id()))
}

/// Whether `file` is still the file named `path` (a stale-temporary clean-up may have
/// removed the name between its creation and its lock).
fn still_named(file: &fs::File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), fs::symlink_metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

/// Creates a fresh temporary file beside `path` and locks it (`flock`, held until the file
/// is closed). The name is checked again once the lock is held: a clean-up that took the
/// name in the instant before the lock ([`crate::stale`]) makes this try another name, so a
/// temporary whose lock can be taken is never a live writer's.
pub fn create_locked(path: &Path) -> Result<(PathBuf, fs::File)> {
    for _ in 0..8 {
        let tmp = temp_path(path);
        let file = fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .context("cannot create a temporary file")?;
        crate::flock::lock(&file).context("cannot lock the temporary file")?;
        if still_named(&file, &tmp) {
            return Ok((tmp, file));
        }
    }
    anyhow::bail!(
        "cannot keep a temporary file beside {}: it keeps being removed",
        path.display()
    )
}

/// Creates a fresh temporary folder for `path` and locks it like [`create_locked`].
pub fn create_locked_dir(path: &Path) -> Result<(PathBuf, fs::File)> {
    for _ in 0..8 {
        let tmp = temp_path(path);
        fs::create_dir(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
        let dir = fs::File::open(&tmp).with_context(|| format!("cannot open {}", tmp.display()))?;
        crate::flock::lock(&dir).with_context(|| format!("cannot lock {}", tmp.display()))?;
        if still_named(&dir, &tmp) {
            return Ok((tmp, dir));
        }
    }
    anyhow::bail!(
        "cannot keep a temporary folder beside {}: it keeps being removed",
        path.display()
    )
}

/// Writes `bytes` to `path` atomically, creating parent directories.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_with(path, |w| w.write_all(bytes).map_err(Into::into))
}

/// Writes `path` atomically through a closure that fills a buffered writer.
pub fn write_atomic_with<F>(path: &Path, fill: F) -> Result<()>
where
    F: FnOnce(&mut std::io::BufWriter<fs::File>) -> Result<()>,
{
    if let Some(parent) = path.parent() {
        if !parent.as_os_str().is_empty() {
            fs::create_dir_all(parent)
                .with_context(|| format!("cannot create directory {}", parent.display()))?;
        }
    }
    let (tmp, file) =
        create_locked(path).with_context(|| format!("writing {}", crate::failures::name(path)))?;
    let result = (|| -> Result<()> {
        // The lock is held until the file is renamed (the handle closes after the rename).
        let keep = file
            .try_clone()
            .context("cannot keep the temporary file open")?;
        let mut w = std::io::BufWriter::new(file);
        fill(&mut w)?;
        w.flush().context("cannot write")?;
        drop(w);
        fs::rename(&tmp, path)
            .with_context(|| format!("cannot move {} into place", path.display()))?;
        drop(keep);
        Ok(())
    })();
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(e.context(format!("writing {}", crate::failures::name(path))));
    }
    Ok(())
}

/// Checks, before any work, that `path` could be written: not a directory, and its folder
/// (or the deepest existing folder above it, which `write_atomic` would create the rest
/// under) is a writable directory.
pub fn check_writable(path: &Path) -> Result<()> {
    if path.is_dir() {
        anyhow::bail!("{} is a directory", path.display());
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let existing = parent
        .ancestors()
        .find(|d| d.as_os_str().is_empty() || d.exists())
        .unwrap_or(Path::new("."));
    let existing = if existing.as_os_str().is_empty() {
        Path::new(".")
    } else {
        existing
    };
    if !existing.is_dir() {
        anyhow::bail!("{} is not a directory", existing.display());
    }
    // A real probe (permissions, read-only mounts, quotas on creation): a temporary file
    // created and removed at once.
    let probe = temp_path(&existing.join("probe"));
    match fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(_) => {
            let _ = fs::remove_file(&probe);
        }
        Err(e) => anyhow::bail!("cannot write into {}: {e}", existing.display()),
    }
    Ok(())
}

/// Files written to temporaries now and moved into place together by [`Staged::commit`];
/// dropped uncommitted, the temporaries are removed (nothing of the run is left).
#[derive(Default)]
pub struct Staged {
    files: Vec<(PathBuf, PathBuf, fs::File)>,
    committed: bool,
}

impl Staged {
    /// Writes `path`'s content to a locked temporary beside it (creating its folder).
    pub fn add<F>(&mut self, path: &Path, fill: F) -> Result<()>
    where
        F: FnOnce(&mut std::io::BufWriter<fs::File>) -> Result<()>,
    {
        if let Some(parent) = path.parent() {
            if !parent.as_os_str().is_empty() {
                fs::create_dir_all(parent)
                    .with_context(|| format!("cannot create directory {}", parent.display()))?;
            }
        }
        let (tmp, file) =
            create_locked(path).with_context(|| format!("writing {}", path.display()))?;
        let keep = file
            .try_clone()
            .context("cannot keep the temporary file open")?;
        self.files.push((tmp.clone(), path.to_path_buf(), keep));
        let mut w = std::io::BufWriter::new(file);
        fill(&mut w)
            .and_then(|()| w.flush().map_err(Into::into))
            .with_context(|| format!("writing {}", path.display()))
    }

    /// Moves every temporary into place, in order.
    pub fn commit(mut self) -> Result<()> {
        self.committed = true;
        let files = std::mem::take(&mut self.files);
        let mut result = Ok(());
        for (tmp, path, _lock) in &files {
            if result.is_ok() {
                result = fs::rename(tmp, path)
                    .with_context(|| format!("cannot move {} into place", path.display()));
            }
            if result.is_err() {
                let _ = fs::remove_file(tmp);
            }
        }
        result
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            for (tmp, _, _) in &self.files {
                let _ = fs::remove_file(tmp);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_leaves_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub/a.bin");
        write_atomic(&p, b"hello").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"hello");
        assert_eq!(fs::read_dir(dir.path().join("sub")).unwrap().count(), 1);
    }

    #[test]
    fn temp_names_fit_for_long_names() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(format!("{}.png", "s".repeat(251)));
        write_atomic(&p, b"x").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"x");
        assert!(temp_path(&p).file_name().unwrap().len() <= 35);
    }

    #[test]
    fn failed_fill_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("b.bin");
        let r = write_atomic_with(&p, |w| {
            w.write_all(b"partial")?;
            anyhow::bail!("boom")
        });
        assert!(r.is_err());
        assert!(!p.exists());
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
