//! Which inputs a run does and which it skips, checked before anything is written: no
//! output may be an input of the run or resolve outside `--out` (a symlinked sub-folder),
//! and without `--overwrite` no existing file is replaced unless the record
//! ([`super::provenance`]) says this tool made it.

use std::collections::HashMap;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

use anyhow::{bail, Result};

use super::inputs::InputItem;
use super::outputs::{self, OutputKind};
use super::provenance::{self, Made, Record, Sets};

pub use crate::paths::resolve;

/// The files a run reads, by identity (device, inode), with the path to name them by.
#[derive(Default)]
pub struct Inputs {
    ids: HashMap<(u64, u64), PathBuf>,
    paths: HashMap<PathBuf, PathBuf>,
}

impl Inputs {
    /// Adds `p` (a missing file is only known by its resolved path).
    pub fn add(&mut self, p: &Path) {
        if let Ok(m) = std::fs::metadata(p) {
            self.ids.insert((m.dev(), m.ino()), p.to_path_buf());
        }
        self.paths.insert(resolve(p), p.to_path_buf());
    }

    /// The input that `p` (an output path) is, if any: the same file, or the same path.
    pub fn which(&self, p: &Path) -> Option<&Path> {
        if let Ok(m) = std::fs::metadata(p) {
            if let Some(i) = self.ids.get(&(m.dev(), m.ino())) {
                return Some(i);
            }
        }
        self.paths.get(&resolve(p)).map(PathBuf::as_path)
    }
}

/// What the plan decided.
pub struct Plan {
    /// Inputs to process.
    pub todo: Vec<InputItem>,
    /// Inputs whose outputs were all made by this tool with this run's settings.
    pub skipped: usize,
}

/// Errors when an output of `item` at `path` would replace an input or leave `--out`.
pub fn check_place(
    path: &Path,
    item: &InputItem,
    out_real: &Path,
    out_dir: &Path,
    inputs: &Inputs,
    parents: &mut HashMap<PathBuf, PathBuf>,
) -> Result<()> {
    let parent = path.parent().unwrap_or(out_dir).to_path_buf();
    let real = parents
        .entry(parent.clone())
        .or_insert_with(|| resolve(&parent));
    if !real.starts_with(out_real) {
        bail!(
            "output {} of input {} would be written to {}, outside --out {} (a symbolic \
             link inside --out?): remove the link or choose another --out",
            path.display(),
            item.path.display(),
            real.display(),
            out_dir.display()
        );
    }
    if let Some(input) = inputs.which(path) {
        bail!(
            "output {} of input {} is an input of this run ({}): choose another --out",
            path.display(),
            item.path.display(),
            input.display()
        );
    }
    Ok(())
}

/// Splits `items` into the inputs to do and those to skip. Errors name the output and the
/// input it clashes with, or (without `overwrite`) the files that would be replaced.
pub fn plan(
    items: Vec<InputItem>,
    out_dir: &Path,
    kinds: &[OutputKind],
    sets: &Sets,
    record: &Record,
    inputs: &Inputs,
    overwrite: bool,
) -> Result<Plan> {
    let out_real = resolve(out_dir);
    let mut parents = HashMap::new();
    let (mut foreign, mut other) = (Vec::new(), Vec::new());
    let mut todo = Vec::new();
    let mut skipped = 0;
    for item in items {
        let mut all_same = true;
        let (mut f, mut o) = (Vec::new(), Vec::new());
        for &k in kinds {
            let path = outputs::output_path(out_dir, &item.rel_stem, k);
            check_place(&path, &item, &out_real, out_dir, inputs, &mut parents)?;
            if std::fs::symlink_metadata(&path).is_err() {
                all_same = false;
                continue;
            }
            let Some(now) = sets.get(&k) else {
                bail!("internal: no settings for output kind {k:?}");
            };
            match record.made(&provenance::key_of(out_dir, &path), now) {
                Made::Same => {}
                Made::Pending => all_same = false,
                Made::Foreign => {
                    all_same = false;
                    f.push(path);
                }
                Made::Other(old) => {
                    all_same = false;
                    o.push((path, now.differences(&old)));
                }
            }
        }
        if all_same && !overwrite {
            skipped += 1;
        } else {
            foreign.extend(f);
            other.extend(o);
            todo.push(item);
        }
    }
    if !overwrite {
        provenance::refusal(out_dir, &foreign, &other)?;
    }
    Ok(Plan { todo, skipped })
}
