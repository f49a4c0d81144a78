//! All-or-nothing output for `export-gt`: files go into a temporary directory beside the
//! target, which is renamed into place only when every frame succeeded.

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

/// A temporary output directory that becomes `target` on [`OutDir::commit`] and is removed
/// if dropped uncommitted.
pub struct OutDir {
    /// The final path.
    pub target: PathBuf,
    /// Where the files are written meanwhile.
    pub tmp: PathBuf,
    /// The folder's `flock`, held until the folder is moved into place or removed.
    _lock: fs::File,
    overwrite: bool,
    committed: bool,
}

/// Checks that `target` may be (re)placed: it must not exist unless it is an empty
/// directory, or `overwrite` is set and it holds only `.npy` files.
fn check_replaceable_dir(target: &Path, overwrite: bool) -> Result<()> {
    if !target.exists() {
        return Ok(());
    }
    if !target.is_dir() {
        bail!("{} exists and is not a directory", target.display());
    }
    let mut n = 0;
    for e in fs::read_dir(target).with_context(|| format!("cannot list {}", target.display()))? {
        let e = e?;
        n += 1;
        let is_npy = e.file_type()?.is_file() && e.file_name().to_string_lossy().ends_with(".npy");
        if !is_npy {
            bail!(
                "{} holds {}, which is not an .npy file; refusing to replace it",
                target.display(),
                e.file_name().to_string_lossy()
            );
        }
    }
    if n > 0 && !overwrite {
        bail!(
            "{} already exists and is not empty (pass --overwrite to replace it)",
            target.display()
        );
    }
    Ok(())
}

/// Checks that an output file may be written: absent, or `overwrite` is set.
pub fn check_replaceable_file(target: &Path, overwrite: bool) -> Result<()> {
    if target.is_dir() {
        bail!("{} is a directory", target.display());
    }
    if target.exists() && !overwrite {
        bail!(
            "{} already exists (pass --overwrite to replace it)",
            target.display()
        );
    }
    Ok(())
}

impl OutDir {
    /// Prepares a fresh temporary directory for `target`.
    pub fn create(target: &Path, overwrite: bool) -> Result<Self> {
        check_replaceable_dir(target, overwrite)?;
        if let Some(parent) = target.parent() {
            crate::stale::clean(parent, false);
        }
        if let Some(parent) = target.parent().filter(|p| !p.as_os_str().is_empty()) {
            fs::create_dir_all(parent)
                .with_context(|| format!("cannot create {}", parent.display()))?;
        }
        // Locked while this run fills it, so that no clean-up takes it for a dead run's.
        let (tmp, lock) = crate::atomic::create_locked_dir(target)?;
        Ok(OutDir {
            target: target.to_path_buf(),
            tmp,
            _lock: lock,
            overwrite,
            committed: false,
        })
    }

    /// Moves the finished directory into place (replacing an old one of `.npy` files).
    pub fn commit(mut self) -> Result<()> {
        check_replaceable_dir(&self.target, self.overwrite)?;
        if self.target.exists() {
            fs::remove_dir_all(&self.target)
                .with_context(|| format!("cannot replace {}", self.target.display()))?;
        }
        fs::rename(&self.tmp, &self.target).with_context(|| {
            format!(
                "cannot move {} to {}",
                self.tmp.display(),
                self.target.display()
            )
        })?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_dir_all(&self.tmp);
        }
    }
}
