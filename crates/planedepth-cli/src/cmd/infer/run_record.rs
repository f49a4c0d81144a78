//! The record of one run in `--out` (`provenance.rs` is its format): every output the run
//! writes is marked pending before the stream, and gets its settings set, its earlier entry
//! back, or no entry after it.

use std::path::Path;

use anyhow::{Context, Result};

use super::inputs;
use super::outputs::{self, OutputKind};
use super::provenance::{self, Record};
use crate::sequence::Sequence;

/// The sequences whose videos a run writes, with their frames' indices.
pub(super) type Videos = [(std::sync::Arc<Sequence>, Vec<u64>)];

/// Every output path the run writes, with its kind and the stem (a frame's or a
/// sequence's) whose completion makes it: per-frame kinds for each input of `todo`,
/// video kinds for each sequence of `videos`.
pub(super) fn run_outputs<'a>(
    out: &'a Path,
    todo: &'a [inputs::InputItem],
    videos: &'a Videos,
    kinds: &'a [OutputKind],
) -> impl Iterator<Item = (OutputKind, std::path::PathBuf, &'a Path, bool)> + 'a {
    let frames = todo.iter().flat_map(move |it| {
        kinds.iter().filter(|k| !k.is_video()).map(move |&k| {
            let p = outputs::output_path(out, &it.rel_stem, k);
            (k, p, it.rel_stem.as_path(), false)
        })
    });
    let seqs = videos.iter().flat_map(move |(seq, _)| {
        kinds.iter().filter(|k| k.is_video()).map(move |&k| {
            let p = outputs::output_path(out, &seq.rel_stem, k);
            (k, p, seq.rel_stem.as_path(), true)
        })
    });
    frames.chain(seqs)
}

/// Marks the outputs of `todo` and `videos` as being written (pending) in the record of
/// `out`, under the directory lock. Returns the record as it was, for [`finish_record`].
pub(super) fn start_record(
    out: &Path,
    todo: &[inputs::InputItem],
    videos: &Videos,
    kinds: &[OutputKind],
) -> Result<Record> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create output directory {}", out.display()))?;
    let _lock = provenance::lock(out)?;
    let before = Record::load(out)?;
    let mut rec = before.clone();
    for (_, path, _, _) in run_outputs(out, todo, videos, kinds) {
        rec.files.insert(provenance::key_of(out, &path), None);
    }
    rec.store(out)?;
    Ok(before)
}

/// Records what the stream wrote (also after a failure): the outputs of the inputs in
/// `written` (and the videos of the sequences in `written_videos`) get their kind's set;
/// an output not written gets back what the record said before the run (its file was not
/// replaced), or leaves the record when it is gone. The record is removed when it covers
/// no file.
pub(super) fn finish_record(
    out: &Path,
    (todo, videos): (&[inputs::InputItem], &Videos),
    (written, written_videos): (&[std::path::PathBuf], &[std::path::PathBuf]),
    sets: &provenance::Sets,
    before: &Record,
) -> Result<()> {
    let _lock = provenance::lock(out)?;
    let mut rec = Record::load(out)?;
    let written: std::collections::HashSet<&Path> = written.iter().map(|p| p.as_path()).collect();
    let written_videos: std::collections::HashSet<&Path> =
        written_videos.iter().map(|p| p.as_path()).collect();
    let kinds: Vec<OutputKind> = sets.keys().copied().collect();
    for (k, path, stem, video) in run_outputs(out, todo, videos, &kinds) {
        let Some(set) = sets.get(&k) else { continue };
        {
            let key = provenance::key_of(out, &path);
            let exists = std::fs::symlink_metadata(&path).is_ok();
            let done = if video {
                written_videos.contains(stem)
            } else {
                written.contains(stem)
            };
            if done {
                rec.sets.insert(set.id.clone(), set.value.clone());
                rec.files.insert(key, Some(set.id.clone()));
            } else {
                match before.files.get(&key) {
                    Some(old) if exists => {
                        if let Some(id) = old {
                            if let Some(v) = before.sets.get(id) {
                                rec.sets.insert(id.clone(), v.clone());
                            }
                        }
                        rec.files.insert(key, old.clone());
                    }
                    _ => {
                        rec.files.remove(&key);
                    }
                }
            }
        }
    }
    // Entries of this tool's files that are gone (removed by hand) describe nothing.
    rec.files
        .retain(|k, id| id.is_none() || std::fs::symlink_metadata(out.join(k)).is_ok());
    rec.store(out)
}
