//! Which inputs a run does and which it skips, checked before anything is written: no
//! output may be an input of the run or resolve outside `--out` (a symlinked sub-folder),
//! and without `--overwrite` no existing file is replaced unless the record
//! ([`super::provenance`]) says this tool made it.

use std::collections::HashMap;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{bail, Result};

use super::inputs::InputItem;
use super::outputs::{self, OutputKind};
use super::provenance::{self, Made, Record, Sets};
use crate::sequence::Sequence;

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
    /// The sequences whose videos this run writes, with the frame indices of their frames
    /// in `todo` (every frame of the sequence).
    pub videos: Vec<(Arc<Sequence>, Vec<u64>)>,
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

/// Where the existing outputs at `paths` (of kinds `kinds`) stand: all made with this run's
/// sets, and the files that would be replaced (foreign ones, and those of other sets).
struct Standing {
    all_same: bool,
    foreign: Vec<PathBuf>,
    other: Vec<(PathBuf, Vec<String>)>,
}

fn standing(
    outputs: &[(OutputKind, PathBuf)],
    out_dir: &Path,
    sets: &Sets,
    record: &Record,
) -> Result<Standing> {
    let mut st = Standing {
        all_same: true,
        foreign: Vec::new(),
        other: Vec::new(),
    };
    for (k, path) in outputs {
        if std::fs::symlink_metadata(path).is_err() {
            st.all_same = false;
            continue;
        }
        let Some(now) = sets.get(k) else {
            bail!("internal: no settings for output kind {k:?}");
        };
        match record.made(&provenance::key_of(out_dir, path), now) {
            Made::Same => {}
            Made::Pending => st.all_same = false,
            Made::Foreign => {
                st.all_same = false;
                st.foreign.push(path.clone());
            }
            Made::Other(old) => {
                st.all_same = false;
                st.other.push((path.clone(), now.differences(&old)));
            }
        }
    }
    Ok(st)
}

/// Splits `items` into the inputs to do and those to skip. Errors name the output and the
/// input it clashes with, or (without `overwrite`) the files that would be replaced. Video
/// kinds are one file per sequence: a sequence whose videos are not all made with this
/// run's sets is done whole (every frame in `todo`, its per-frame outputs rewritten); an
/// input of no sequence has no video output.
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
    let frame_kinds: Vec<OutputKind> = kinds.iter().copied().filter(|k| !k.is_video()).collect();
    let video_kinds: Vec<OutputKind> = kinds.iter().copied().filter(|k| k.is_video()).collect();
    // Sequences with video outputs to write (by stem), decided at their first frame.
    let mut redo: HashMap<PathBuf, bool> = HashMap::new();
    let mut keep = Vec::with_capacity(items.len());
    for item in &items {
        let mut outs = Vec::new();
        for &k in &frame_kinds {
            let path = outputs::output_path(out_dir, &item.rel_stem, k);
            check_place(&path, item, &out_real, out_dir, inputs, &mut parents)?;
            outs.push((k, path));
        }
        let st = standing(&outs, out_dir, sets, record)?;
        let mut videos_todo = false;
        if let (Some(sf), false) = (&item.seq, video_kinds.is_empty()) {
            let stem = &sf.seq.rel_stem;
            videos_todo = match redo.get(stem) {
                Some(&r) => r,
                None => {
                    let mut vouts = Vec::new();
                    for &k in &video_kinds {
                        let path = outputs::output_path(out_dir, stem, k);
                        check_place(&path, item, &out_real, out_dir, inputs, &mut parents)?;
                        vouts.push((k, path));
                    }
                    let vs = standing(&vouts, out_dir, sets, record)?;
                    let r = !vs.all_same || overwrite;
                    if r {
                        foreign.extend(vs.foreign);
                        other.extend(vs.other);
                    }
                    redo.insert(stem.clone(), r);
                    r
                }
            };
        }
        let frames_todo = !frame_kinds.is_empty() && (!st.all_same || overwrite);
        if frames_todo || videos_todo {
            foreign.extend(st.foreign);
            other.extend(st.other);
        }
        // An input with no output of its own at all (only videos asked, no sequence) is
        // neither done nor skipped.
        let counted = !frame_kinds.is_empty() || item.seq.is_some();
        keep.push((frames_todo || videos_todo, counted));
    }
    if !overwrite {
        provenance::refusal(out_dir, &foreign, &other)?;
    }
    let mut todo = Vec::new();
    let mut skipped = 0;
    let mut videos: Vec<(Arc<Sequence>, Vec<u64>)> = Vec::new();
    let mut at: HashMap<PathBuf, usize> = HashMap::new();
    for (item, (doing, counted)) in items.into_iter().zip(keep) {
        if !doing {
            skipped += usize::from(counted);
            continue;
        }
        if let Some(sf) = item
            .seq
            .as_ref()
            .filter(|sf| redo.get(&sf.seq.rel_stem) == Some(&true))
        {
            let i = *at.entry(sf.seq.rel_stem.clone()).or_insert_with(|| {
                videos.push((sf.seq.clone(), Vec::new()));
                videos.len() - 1
            });
            videos[i].1.push(sf.index);
        }
        todo.push(item);
    }
    Ok(Plan {
        todo,
        skipped,
        videos,
    })
}
