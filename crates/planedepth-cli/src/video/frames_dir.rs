//! `--as-video`: the images of a directory (a KITTI drive's `image_02/data`) as one
//! sequence, in the order of their names.
//!
//! Every folder that directly holds images, among the directories named on the command
//! line or in `--input-list` (and their sub-folders), is one sequence: its images sorted by
//! name are frames 0, 1, …, at `--fps` frames per second. The sequence's stem (its videos
//! are `<stem>_color.mp4` … under `--out`) is the folder's path relative to the directory
//! named (`image_02/data` → `--out/image_02/data_color.mp4`, beside the folder of its
//! frames' outputs); for the named directory itself it is the directory's name, with the
//! names of its parents in front while the name is one of KITTI's layout names (`data`,
//! `image_00` … `image_03`): `…/2011_09_26_drive_0001_sync/image_02/data` →
//! `2011_09_26_drive_0001_sync_image_02_data`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{bail, Result};

use crate::cmd::infer::inputs::InputItem;
use crate::sequence::{SeqFrame, Sequence};

/// Frame rate of image sequences when `--fps` is not given (KITTI's camera rate).
pub const DEFAULT_FPS: f64 = 10.0;

/// Whether `name` says nothing of its sequence on its own (KITTI's layout folders).
fn generic(name: &str) -> bool {
    let n = name.to_ascii_lowercase();
    n == "data"
        || n.strip_prefix("image_0")
            .is_some_and(|d| d.len() == 1 && d.bytes().all(|b| b.is_ascii_digit()))
}

/// The stem of a named directory's own sequence (see the module docs).
pub fn dir_stem(dir: &Path) -> PathBuf {
    let real = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    let names: Vec<String> = real
        .components()
        .filter_map(|c| match c {
            std::path::Component::Normal(n) => Some(n.to_string_lossy().into_owned()),
            _ => None,
        })
        .collect();
    let mut parts: Vec<&str> = Vec::new();
    for n in names.iter().rev() {
        parts.push(n);
        if !generic(n) {
            break;
        }
    }
    parts.reverse();
    if parts.is_empty() {
        PathBuf::from("frames")
    } else {
        PathBuf::from(parts.join("_"))
    }
}

/// Marks the images of `items` found under one of `dirs` (the directories named) as frames
/// of their folder's sequence (items must be sorted by path). Errors when two sequences
/// would write the same videos.
pub fn mark(items: &mut [InputItem], dirs: &[PathBuf], fps: f64) -> Result<()> {
    // (directory named, folder below it) -> the items of that folder, in order.
    let mut groups: BTreeMap<(usize, PathBuf), Vec<usize>> = BTreeMap::new();
    for (i, it) in items.iter().enumerate() {
        // A video file in the directory is a sequence of its own.
        if it.problem.is_some() || it.seq.is_some() || super::is_video(&it.path) {
            continue;
        }
        let Some((d, rel)) = dirs
            .iter()
            .enumerate()
            .find_map(|(d, dir)| it.path.strip_prefix(dir).ok().map(|r| (d, r)))
        else {
            continue;
        };
        let folder = rel.parent().unwrap_or(Path::new("")).to_path_buf();
        groups.entry((d, folder)).or_default().push(i);
    }
    let mut stems: BTreeMap<PathBuf, PathBuf> = BTreeMap::new();
    for ((d, folder), members) in groups {
        let source = if folder.as_os_str().is_empty() {
            dirs[d].clone()
        } else {
            dirs[d].join(&folder)
        };
        let rel_stem: PathBuf = if folder.as_os_str().is_empty() {
            dir_stem(&dirs[d])
        } else {
            folder
                .components()
                .filter(|c| matches!(c, std::path::Component::Normal(_)))
                .collect()
        };
        if let Some(other) = stems.insert(rel_stem.clone(), source.clone()) {
            bail!(
                "--as-video: folders {} and {} would write the same videos ({}_*.mp4): pass \
                 one of them, or their common directory",
                other.display(),
                source.display(),
                rel_stem.display()
            );
        }
        let seq = Arc::new(Sequence {
            rel_stem,
            source,
            fps,
            frames: Some(members.len() as u64),
        });
        for (index, &i) in members.iter().enumerate() {
            items[i].seq = Some(SeqFrame {
                seq: seq.clone(),
                index: index as u64,
                time_s: index as f64 / fps,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stems_of_kitti_and_plain_folders() {
        let d = tempfile::tempdir().unwrap();
        let kitti = d.path().join("2011_09_26_drive_0001_sync/image_02/data");
        std::fs::create_dir_all(&kitti).unwrap();
        assert_eq!(
            dir_stem(&kitti),
            PathBuf::from("2011_09_26_drive_0001_sync_image_02_data")
        );
        let plain = d.path().join("clip_frames");
        std::fs::create_dir_all(&plain).unwrap();
        assert_eq!(dir_stem(&plain), PathBuf::from("clip_frames"));
        assert!(generic("Image_03") && !generic("image_10") && !generic("database"));
    }

    #[test]
    fn folders_become_sequences_in_name_order() {
        let dir = PathBuf::from("in");
        let item = |p: &str, stem: &str| InputItem::file(dir.join(p), PathBuf::from(stem), None);
        let mut items = vec![
            item("0000.png", "0000"),
            item("0001.png", "0001"),
            item("sub/a.png", "sub/a"),
        ];
        mark(&mut items, std::slice::from_ref(&dir), 5.0).unwrap();
        let s0 = items[0].seq.clone().unwrap();
        let s1 = items[1].seq.clone().unwrap();
        let s2 = items[2].seq.clone().unwrap();
        assert_eq!((s0.index, s1.index, s2.index), (0, 1, 0));
        assert_eq!(s1.time_s, 0.2);
        assert!(Arc::ptr_eq(&s0.seq, &s1.seq));
        assert_eq!(s0.seq.frames, Some(2));
        assert_eq!(s0.seq.rel_stem, PathBuf::from("in"));
        assert_eq!(s2.seq.rel_stem, PathBuf::from("sub"));
        assert_eq!(s2.seq.source, PathBuf::from("in/sub"));
    }
}
