//! The outputs of video frames in infer's record ([`crate::cmd::infer::provenance`]) and the
//! frame table `<stem>_frames.csv`.
//!
//! The frames of a video are not known before it is decoded, so the record cannot list them
//! before the stream as it does for image files. Instead, before a frame is handed to the
//! stream, its outputs (and those of the frames likely to follow, a growing chunk at a
//! time, so the record is rewritten O(log n) times per video rather than per frame) are
//! marked pending; after the stream each marked output gets its kind's settings set when
//! its frame was written, or goes back to what the record said before. A run killed
//! in between leaves pending entries, which a resume redoes. Before anything is decoded the
//! existing outputs of each video (found by name: `<stem>_<digits>_…`) are checked like an
//! image's: one not made by this tool, or made with other settings, refuses the run
//! without `--overwrite`.

use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde_json::Value;

use crate::cmd::infer::outputs::{self, OutputKind};
use crate::cmd::infer::provenance::{self, Made, Provenance, Record, Sets};

/// Suffix of the frame table.
pub const FRAMES_CSV: &str = "_frames.csv";

/// The output stem of frame `index` of the video with output stem `rel_stem`.
pub fn frame_stem(rel_stem: &Path, index: u64) -> PathBuf {
    let name = rel_stem.file_name().unwrap_or_default().to_string_lossy();
    rel_stem.with_file_name(format!("{name}_{index:06}"))
}

/// The frame table's path.
pub fn csv_path(out: &Path, rel_stem: &Path) -> PathBuf {
    let mut name = rel_stem.file_name().unwrap_or_default().to_os_string();
    name.push(FRAMES_CSV);
    out.join(rel_stem).with_file_name(name)
}

/// The existing files in `out` that are outputs of some frame of the video `rel_stem`
/// (`<stem>_<6 or more digits><kind suffix>` for a requested kind), with their kind.
pub fn existing_frame_outputs(
    out: &Path,
    rel_stem: &Path,
    kinds: &[OutputKind],
) -> Vec<(PathBuf, OutputKind)> {
    let dir = out.join(rel_stem);
    let dir = dir.parent().unwrap_or(out);
    let prefix = format!(
        "{}_",
        rel_stem.file_name().unwrap_or_default().to_string_lossy()
    );
    let mut found = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(rest) = name.strip_prefix(&prefix) else {
            continue;
        };
        let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
        if digits < 6 {
            continue;
        }
        if let Some(&k) = kinds.iter().find(|k| &rest[digits..] == k.suffix()) {
            found.push((e.path(), k));
        }
    }
    found.sort();
    found
}

/// One frame the run took from a video.
#[derive(Debug, Clone)]
pub struct Row {
    /// Frame number in decode order.
    pub index: u64,
    /// Presentation time, seconds.
    pub time_s: f64,
    /// The frame's output stem relative to `--out`.
    pub stem: PathBuf,
    /// Whether the frame went to the stream (false: its outputs were all there).
    pub sent: bool,
}

/// Writes `rows` as the frame table of a video: `frame,time_s,stem`, the stem being the
/// file-name stem of the frame's outputs beside the table.
pub fn write_csv(path: &Path, rows: &[&Row]) -> Result<()> {
    crate::atomic::write_atomic_with(path, |w| {
        writeln!(w, "frame,time_s,stem")?;
        for r in rows {
            let stem = r.stem.file_name().unwrap_or_default().to_string_lossy();
            writeln!(w, "{},{:.6},{stem}", r.index, r.time_s)?;
        }
        Ok(())
    })
}

/// What the record held for a key before this run marked it pending.
type Before = Option<(Option<String>, Option<Value>)>;

/// The pending marks of a run, and what they replaced.
#[derive(Default)]
pub struct Marks {
    /// Marked keys: their kind (`None`: a frame table) and what they replaced.
    keys: BTreeMap<String, (Option<OutputKind>, Before)>,
}

impl Marks {
    /// Marks `paths` (with their kinds; `None` for a frame table) pending in the record of
    /// `out`, under the directory lock.
    pub fn mark(&mut self, out: &Path, paths: &[(PathBuf, Option<OutputKind>)]) -> Result<()> {
        std::fs::create_dir_all(out)
            .with_context(|| format!("cannot create output directory {}", out.display()))?;
        let _lock = provenance::lock(out)?;
        let mut rec = Record::load(out)?;
        for (p, k) in paths {
            let key = provenance::key_of(out, p);
            if self.keys.contains_key(&key) {
                continue;
            }
            let before = rec.files.get(&key).map(|id| {
                let set = id.as_ref().and_then(|i| rec.sets.get(i)).cloned();
                (id.clone(), set)
            });
            self.keys.insert(key.clone(), (*k, before));
            rec.files.insert(key, None);
        }
        rec.store(out)
    }

    /// After the stream: the outputs of frames in `written` (output stems) and the tables
    /// in `tables` get their set, the other marks go back to what they replaced (or leave
    /// the record when their file is gone).
    pub fn finish(
        &self,
        out: &Path,
        written: &std::collections::HashSet<PathBuf>,
        tables: &[PathBuf],
        sets: &Sets,
        csv_set: &Provenance,
    ) -> Result<()> {
        if self.keys.is_empty() {
            return Ok(());
        }
        let _lock = provenance::lock(out)?;
        let mut rec = Record::load(out)?;
        let tables: HashMap<String, ()> = tables
            .iter()
            .map(|p| (provenance::key_of(out, p), ()))
            .collect();
        for (key, (kind, before)) in &self.keys {
            let path = out.join(key);
            let done_set = match kind {
                Some(k) => {
                    let stem = frame_stem_of(key, *k);
                    stem.filter(|s| written.contains(s))
                        .and_then(|_| sets.get(k))
                }
                None => tables.contains_key(key).then_some(csv_set),
            };
            if let Some(set) = done_set {
                rec.sets.insert(set.id.clone(), set.value.clone());
                rec.files.insert(key.clone(), Some(set.id.clone()));
                continue;
            }
            match before {
                Some((id, set)) if std::fs::symlink_metadata(&path).is_ok() => {
                    if let (Some(id), Some(v)) = (id, set) {
                        rec.sets.insert(id.clone(), v.clone());
                    }
                    rec.files.insert(key.clone(), id.clone());
                }
                _ => {
                    rec.files.remove(key);
                }
            }
        }
        rec.store(out)
    }
}

/// The output stem (relative to `--out`) of the record key of a frame output of `kind`.
fn frame_stem_of(key: &str, kind: OutputKind) -> Option<PathBuf> {
    key.strip_suffix(kind.suffix()).map(PathBuf::from)
}

/// What the record says of the existing output `path` of `kind`.
pub fn made(record: &Record, out: &Path, path: &Path, now: &Provenance) -> Made {
    record.made(&provenance::key_of(out, path), now)
}

/// Whether every output of the frame with output stem `stem` exists and was made with this
/// run's settings.
pub fn frame_done(
    record: &Record,
    out: &Path,
    stem: &Path,
    kinds: &[OutputKind],
    sets: &Sets,
) -> bool {
    kinds.iter().all(|&k| {
        let p = outputs::output_path(out, stem, k);
        std::fs::symlink_metadata(&p).is_ok()
            && sets
                .get(&k)
                .is_some_and(|now| made(record, out, &p, now) == Made::Same)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_of_frames_and_tables() {
        let s = frame_stem(Path::new("drive/clip"), 5);
        assert_eq!(s, PathBuf::from("drive/clip_000005"));
        assert_eq!(
            frame_stem(Path::new("c"), 1234567),
            PathBuf::from("c_1234567")
        );
        let p = outputs::output_path(Path::new("o"), &s, OutputKind::DepthNpy);
        assert_eq!(p, PathBuf::from("o/drive/clip_000005_depth.npy"));
        assert_eq!(
            csv_path(Path::new("o"), Path::new("drive/clip")),
            PathBuf::from("o/drive/clip_frames.csv")
        );
        assert_eq!(
            frame_stem_of("drive/clip_000005_depth.npy", OutputKind::DepthNpy),
            Some(PathBuf::from("drive/clip_000005"))
        );
        let d = tempfile::tempdir().unwrap();
        for f in [
            "clip_000001_depth.npy",
            "clip_12_depth.npy",
            "clip_000002.ply",
            "clipx_000001_depth.npy",
            "clip_frames.csv",
        ] {
            std::fs::write(d.path().join(f), b"x").unwrap();
        }
        let kinds = [OutputKind::DepthNpy, OutputKind::Ply];
        let found = existing_frame_outputs(d.path(), Path::new("clip"), &kinds);
        let names: Vec<_> = found
            .iter()
            .map(|(p, _)| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["clip_000001_depth.npy", "clip_000002.ply"]);
    }
}
