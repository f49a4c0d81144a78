//! Collecting the frames to process: files, directories (recursive), globs and list files,
//! sorted and de-duplicated, then one deterministic `--shard K/N` slice of that list.
//!
//! Every input gets a relative output stem: a file named directly keeps only its stem; a file
//! found under a directory (or under a glob's literal prefix) keeps its sub-folders relative
//! to it; a relative path in a list file keeps its relative folders.

use std::collections::{BTreeMap, HashSet};
use std::os::unix::fs::MetadataExt;
use std::path::{Component, Path, PathBuf};

use anyhow::{bail, Context, Result};

pub use crate::cli::infer::Shard;

pub use crate::decode::IMAGE_EXTENSIONS;

/// What a directory without a single image holds at its top level, for the warning that says
/// what was skipped: `"2 files skipped (1 .gif, 1 .txt): not PNG, JPEG, WebP, BMP or TIFF"`.
pub fn skipped_summary(dir: &Path) -> String {
    let mut by_ext: BTreeMap<String, usize> = BTreeMap::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        let hidden = e.file_name().to_string_lossy().starts_with('.');
        if hidden || !p.is_file() {
            continue;
        }
        let ext = p
            .extension()
            .map(|x| format!(".{}", x.to_string_lossy().to_lowercase()))
            .unwrap_or_else(|| "no extension".into());
        *by_ext.entry(ext).or_default() += 1;
    }
    let n: usize = by_ext.values().sum();
    if n == 0 {
        return "it holds no files".into();
    }
    let kinds: Vec<String> = by_ext.iter().map(|(e, k)| format!("{k} {e}")).collect();
    format!(
        "{n} file{} skipped ({}): not PNG, JPEG, WebP, BMP or TIFF images nor MP4, MKV, MOV, WebM or AVI videos by extension",
        if n == 1 { "" } else { "s" },
        kinds.join(", ")
    )
}

/// One frame to process: an image file, a video file (before it is decoded), one decoded
/// frame of a video (`seq` and `pixels` set), or an image of an `--as-video` directory
/// (`seq` set).
#[derive(Debug, Clone, PartialEq)]
pub struct InputItem {
    /// The image file.
    pub path: PathBuf,
    /// Output stem relative to `--out`, without extension (e.g. `drive/0000000001`).
    pub rel_stem: PathBuf,
    /// Why this input already failed while the inputs were collected (a folder that cannot
    /// be listed): it is reported as one failure among the others.
    pub problem: Option<String>,
    /// Where the frame sits in its sequence (a frame of a video, or an image of an
    /// `--as-video` directory); `None` for a single image or a video file not yet decoded.
    pub seq: Option<crate::sequence::SeqFrame>,
    /// The decoded pixels of a video frame (not part of the item's equality).
    pub pixels: crate::video::FramePixels,
}

impl InputItem {
    /// An input file with output stem `rel_stem`, and the problem found while collecting it.
    pub fn file(path: PathBuf, rel_stem: PathBuf, problem: Option<String>) -> InputItem {
        InputItem {
            path,
            rel_stem,
            problem,
            seq: None,
            pixels: Default::default(),
        }
    }
}

/// Whether `p` is an input by its extension: an image, or a video (docs/video.md).
fn is_image(p: &Path) -> bool {
    let image = p
        .extension()
        .map(|e| IMAGE_EXTENSIONS.iter().any(|x| e.eq_ignore_ascii_case(x)))
        .unwrap_or(false);
    image || crate::video::is_video(p)
}

fn stem_of(p: &Path) -> PathBuf {
    PathBuf::from(p.file_stem().unwrap_or(p.as_os_str()))
}

/// `rel` with its extension removed, if it is a plain relative path (no `..`, no root).
fn clean_relative(rel: &Path) -> Option<PathBuf> {
    let ok = rel
        .components()
        .all(|c| matches!(c, Component::Normal(_) | Component::CurDir));
    if !ok || rel.file_name().is_none() {
        return None;
    }
    let parent = rel.parent().unwrap_or(Path::new(""));
    let parent: PathBuf = parent
        .components()
        .filter(|c| matches!(c, Component::Normal(_)))
        .collect();
    Some(parent.join(stem_of(rel)))
}

/// A folder's identity (device, inode), after following symlinks.
fn identity(p: &Path) -> Option<(u64, u64)> {
    std::fs::metadata(p).ok().map(|m| (m.dev(), m.ino()))
}

/// What a directory walk finds.
struct Walk {
    /// Folders already entered (a symlink loop ends at the second visit).
    seen: HashSet<(u64, u64)>,
    /// A folder never entered (the output directory).
    skip: Option<(u64, u64)>,
    /// Image files, and folders that could not be listed with the reason.
    found: Vec<(PathBuf, Option<String>)>,
}

impl Walk {
    /// Adds the images under `dir`: every folder is entered once (by identity, so symlink
    /// loops end), symlinks to files are followed, hidden names and the skipped folder are
    /// left out; a folder that cannot be listed is kept as a failed entry.
    fn dir(&mut self, dir: &Path) {
        let Some(id) = identity(dir) else { return };
        if Some(id) == self.skip || !self.seen.insert(id) {
            return;
        }
        let entries = match std::fs::read_dir(dir) {
            Ok(e) => e,
            Err(e) => {
                self.found.push((
                    dir.to_path_buf(),
                    Some(format!("cannot list the folder: {e}")),
                ));
                return;
            }
        };
        let mut subdirs = Vec::new();
        for e in entries {
            let e = match e {
                Ok(e) => e,
                Err(e) => {
                    let msg = format!("cannot list the folder: {e}");
                    self.found.push((dir.to_path_buf(), Some(msg)));
                    return;
                }
            };
            if e.file_name().to_string_lossy().starts_with('.') {
                continue; // hidden files, including our own in-flight temporaries
            }
            let p = e.path();
            if p.is_dir() {
                subdirs.push(p);
            } else if is_image(&p) {
                self.found.push((p, None));
            }
        }
        subdirs.sort();
        for d in subdirs {
            self.dir(&d);
        }
    }
}

fn has_glob_chars(s: &str) -> bool {
    s.contains(['*', '?', '['])
}

/// The literal directory prefix of a glob pattern (the part before the first metacharacter).
fn glob_base(pattern: &str) -> PathBuf {
    let mut base = PathBuf::new();
    for c in Path::new(pattern).components() {
        if has_glob_chars(&c.as_os_str().to_string_lossy()) {
            break;
        }
        base.push(c);
    }
    base
}

/// Adds one command-line or list entry: a directory (walked), a glob pattern (only when the
/// path does not exist and is UTF-8 with glob characters) or a single file. Any OS path works,
/// UTF-8 or not.
fn add_path(
    p: &Path,
    list_entry: bool,
    skip: Option<(u64, u64)>,
    items: &mut Vec<InputItem>,
) -> Result<()> {
    if p.is_dir() {
        let mut walk = Walk {
            seen: HashSet::new(),
            skip,
            found: Vec::new(),
        };
        walk.dir(p);
        if walk.found.is_empty() {
            let key = format!("empty directory {}", p.display());
            crate::warn::once(&key, || {
                format!(
                    "directory {} has no image: {}",
                    p.display(),
                    skipped_summary(p)
                )
            });
        }
        for (f, problem) in walk.found {
            let rel = f.strip_prefix(p).unwrap_or(&f).to_path_buf();
            let rel_stem = clean_relative(&rel).unwrap_or_else(|| stem_of(&f));
            items.push(InputItem::file(f, rel_stem, problem));
        }
        return Ok(());
    }
    let pattern = p.to_str().filter(|s| !p.exists() && has_glob_chars(s));
    if let Some(arg) = pattern {
        let base = glob_base(arg);
        let paths = glob::glob(arg).with_context(|| format!("bad glob pattern {arg:?}"))?;
        let mut n = 0;
        for entry in paths {
            let f = entry.with_context(|| format!("while expanding {arg:?}"))?;
            let hidden = f
                .file_name()
                .map(|n| n.to_string_lossy().starts_with('.'))
                .unwrap_or(false);
            if f.is_file() && is_image(&f) && !hidden {
                let rel = f.strip_prefix(&base).unwrap_or(&f).to_path_buf();
                let rel_stem = clean_relative(&rel).unwrap_or_else(|| stem_of(&f));
                items.push(InputItem::file(f, rel_stem, None));
                n += 1;
            }
        }
        if n == 0 {
            bail!("glob {arg:?} matches no PNG, JPEG, WebP, BMP or TIFF image nor MP4, MKV, MOV, WebM or AVI video");
        }
        return Ok(());
    }
    // A single file; a missing or unreadable one fails later, per item, so that
    // `--keep-going` can report it beside the others.
    let rel_stem = if list_entry && p.is_relative() {
        clean_relative(p).unwrap_or_else(|| stem_of(p))
    } else {
        stem_of(p)
    };
    items.push(InputItem::file(p.to_path_buf(), rel_stem, None));
    Ok(())
}

/// Whether `line` reads like a KITTI split line, `folder frame side` (`2011_09_26/... 5 l`).
fn looks_like_split_line(line: &str) -> bool {
    let f: Vec<&str> = line.split_whitespace().collect();
    f.len() == 3 && f[1].bytes().all(|b| b.is_ascii_digit()) && matches!(f[2], "l" | "r")
}

/// Reads a list file: one path per line (relative to the current directory), blank lines
/// and lines starting with `#` ignored. A KITTI split line (`folder frame side`) that is not
/// an existing path is refused with a message saying what the line looks like and what is
/// expected.
fn read_list(list: &Path) -> Result<Vec<String>> {
    let text = planedepth_io::regular::read_text(list)
        .with_context(|| format!("cannot read input list {}", list.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if looks_like_split_line(line) && !Path::new(line).exists() {
            bail!(
                "input list {}: line {} `{line}` looks like a KITTI split line (folder frame \
                 side), but --input-list takes one image path per line, e.g. \
                 ROOT/<folder>/image_02/data/<frame>.png (to score a split, use \
                 `planedepth eval --model M --kitti-root ROOT --split LIST`)",
                list.display(),
                i + 1
            );
        }
        out.push(line.to_string());
    }
    Ok(out)
}

/// Collects, sorts (by path) and de-duplicates all inputs, then applies the shard. A walked
/// directory never enters `skip` (the output directory, when it lies inside an input).
/// Inputs whose stems collide keep their extension in their output names
/// ([`super::stems::disambiguate`]). Errors when nothing is given, or when two inputs would
/// still write the same outputs.
/// With `as_video` (`--as-video`'s frame rate), the images of each folder of a directory
/// named are one sequence ([`crate::video::frames_dir`]), numbered before the shard.
pub fn collect(
    args: &[PathBuf],
    list: Option<&Path>,
    shard: Option<Shard>,
    skip: Option<&Path>,
    as_video: Option<f64>,
) -> Result<(Vec<InputItem>, usize)> {
    let skip = skip.and_then(identity);
    let mut items = Vec::new();
    let mut dirs = Vec::new();
    for a in args {
        if a.is_dir() {
            dirs.push(a.clone());
        }
        add_path(a, false, skip, &mut items)?;
    }
    if let Some(list) = list {
        for line in read_list(list)? {
            let p = Path::new(&line);
            if p.is_dir() {
                dirs.push(p.to_path_buf());
            }
            add_path(p, true, skip, &mut items)?;
        }
    }
    if items.is_empty() {
        bail!("no input images or videos: give files, directories, globs or --input-list");
    }
    items.sort_by(|a, b| a.path.cmp(&b.path));
    items.dedup_by(|a, b| a.path == b.path);
    super::stems::disambiguate(&mut items)?;
    if let Some(fps) = as_video {
        crate::video::frames_dir::mark(&mut items, &dirs, fps)?;
    }
    let total = items.len();
    if let Some(s) = shard {
        let r = s.range(total);
        items = items[r].to_vec();
    }
    Ok((items, total))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_everything_once() {
        for len in [0usize, 1, 7, 100] {
            let mut covered = Vec::new();
            for k in 0..3 {
                covered.extend(Shard { k, n: 3 }.range(len));
            }
            assert_eq!(covered, (0..len).collect::<Vec<_>>());
        }
        assert!("3/3".parse::<Shard>().is_err());
        assert!("1-3".parse::<Shard>().is_err());
        assert_eq!("1/3".parse::<Shard>(), Ok(Shard { k: 1, n: 3 }));
    }

    #[test]
    fn huge_shards_do_not_overflow() {
        let n = 4_611_686_018_427_387_904;
        assert_eq!(Shard { k: n - 1, n }.range(1), 0..1);
        assert_eq!(Shard { k: 0, n }.range(1), 0..0);
        assert_eq!(
            Shard {
                k: usize::MAX - 1,
                n: usize::MAX
            }
            .range(usize::MAX),
            usize::MAX - 1..usize::MAX
        );
    }

    #[test]
    fn walks_end_on_symlink_loops_and_skip_the_output() {
        let d = tempfile::tempdir().unwrap();
        let root = d.path().join("in");
        std::fs::create_dir_all(root.join("sub/out")).unwrap();
        for f in ["a.png", "sub/b.png", "sub/out/a_depth.png"] {
            std::fs::write(root.join(f), b"x").unwrap();
        }
        std::os::unix::fs::symlink(&root, root.join("sub/loop")).unwrap();
        std::os::unix::fs::symlink(root.join("a.png"), root.join("link.png")).unwrap();
        let arg = [root.clone()];
        let out = root.join("sub/out");
        let (items, total) = collect(&arg, None, None, Some(&out), None).unwrap();
        let stems: Vec<_> = items.iter().map(|i| i.rel_stem.clone()).collect();
        assert_eq!(total, 3);
        assert_eq!(stems, ["a", "link", "sub/b"].map(PathBuf::from));
        assert!(items.iter().all(|i| i.problem.is_none()));
    }

    #[test]
    fn directories_keep_subfolders_and_globs_their_base() {
        let d = tempfile::tempdir().unwrap();
        let root = d.path();
        std::fs::create_dir_all(root.join("a/b")).unwrap();
        for f in [
            "a/b/2.png",
            "a/1.JPG",
            "a/.hidden.png",
            "a/notes.txt",
            "z.png",
        ] {
            std::fs::write(root.join(f), b"x").unwrap();
        }
        let dir = root.join("a");
        let (items, total) = collect(&[dir], None, None, None, None).unwrap();
        assert_eq!(total, 2);
        let stems: Vec<_> = items.iter().map(|i| i.rel_stem.clone()).collect();
        assert_eq!(stems, vec![PathBuf::from("1"), PathBuf::from("b/2")]);
        let pat = PathBuf::from(format!("{}/**/*.png", root.display()));
        let (items, _) = collect(&[pat], None, Some(Shard { k: 1, n: 2 }), None, None).unwrap();
        assert_eq!(items.len(), 1);
        assert_eq!(items[0].rel_stem, PathBuf::from("z"));
        let clash = [root.join("z.png"), root.join("a/b/../../z.png")];
        assert!(collect(&clash, None, None, None, None)
            .unwrap_err()
            .to_string()
            .contains("same outputs"));
        // Same stem, other extension, in one folder: both, named with their extension.
        std::fs::write(root.join("z.jpg"), b"x").unwrap();
        let (items, _) = collect(&[root.to_path_buf()], None, None, None, None).unwrap();
        let stems: Vec<_> = items.iter().map(|i| i.rel_stem.clone()).collect();
        let want = ["a/1", "a/b/2", "z.jpg", "z.png"].map(PathBuf::from);
        assert_eq!(stems, want);
    }
}
