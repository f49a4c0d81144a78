//! Where `eval --model` takes each frame's ground truth: `--gt` (arrays named `NNNNNN`), the
//! `--gt-cache` directory (exported once with [`crate::gt::export`], keyed by a hash of the
//! split, source, roots and PNG scale), or per frame in memory ([`GtFrames`]).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use planedepth_core::kitti::SplitEntry;
use planedepth_io::store::ArrayStore;

use super::model::name_of;
use super::EvalArgs;
use crate::gt::{self, ExportOptions, GtFrames, Source};

/// Where each frame's ground truth comes from.
pub(super) enum Truth {
    /// Arrays named `NNNNNN` (`--gt`, or the `--gt-cache` directory).
    Store(ArrayStore),
    /// Computed per frame (no `--gt`, no cache).
    Memory(GtFrames),
}

/// A short stable hash (FNV-1a, 64 bits) for the GT cache key.
fn fnv1a(parts: &[&[u8]]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for part in parts {
        for &b in part.iter().chain(&[0xff]) {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

/// The cache directory of a split's GT: `DIR/<split stem>-<source>-<hash>`, the hash over
/// the split's text, the source, the roots and the PNG scale.
fn cache_dir(
    dir: &Path,
    split: &Path,
    text: &str,
    source: Source,
    roots: (&Path, &Path),
    png_scale: f32,
) -> PathBuf {
    let canon = |p: &Path| {
        p.canonicalize()
            .unwrap_or_else(|_| p.to_path_buf())
            .display()
            .to_string()
    };
    let src = match source {
        Source::Velodyne => "velodyne",
        Source::Improved => "improved",
    };
    let (root, improved) = (canon(roots.0), canon(roots.1));
    let scale = png_scale.to_bits().to_le_bytes();
    let key = match source {
        Source::Velodyne => fnv1a(&[text.as_bytes(), src.as_bytes(), root.as_bytes()]),
        Source::Improved => fnv1a(&[text.as_bytes(), src.as_bytes(), improved.as_bytes(), &scale]),
    };
    let stem = split
        .file_stem()
        .map_or("split".into(), |s| s.to_string_lossy().into_owned());
    dir.join(format!("{stem}-{src}-{key:016x}"))
}

/// Checks that `store` holds exactly the arrays `000000 .. n-1`.
fn check_names(store: &ArrayStore, n: usize, flag: &str) -> Result<()> {
    let have = store.names()?;
    let want: BTreeSet<String> = (0..n).map(name_of).collect();
    if have != want {
        let list = |v: Vec<&String>, total: usize| match v.first() {
            None => "none".to_string(),
            Some(first) => crate::warn::first_and_more(first, total),
        };
        let missing = list(
            want.difference(&have).take(1).collect(),
            want.difference(&have).count(),
        );
        let extra = list(
            have.difference(&want).take(1).collect(),
            have.difference(&want).count(),
        );
        bail!(
            "{flag} {}: holds {} arrays but the split has {n} lines (expected 000000 .. {}; missing {missing}, unexpected {extra})",
            store.path().display(),
            have.len(),
            name_of(n.saturating_sub(1))
        );
    }
    Ok(())
}

/// The ground truth for the run: `--gt`, the `--gt-cache` directory (exported once with
/// `export-gt`), or per-frame in memory.
pub(super) fn truth(
    args: &EvalArgs,
    root: &Path,
    split_path: &Path,
    split: &[SplitEntry],
) -> Result<(Truth, Option<PathBuf>)> {
    let source = args.gt_source.unwrap_or(Source::Velodyne);
    if let Some(gt) = &args.gt {
        let store = ArrayStore::open(gt).with_context(|| format!("--gt {}", gt.display()))?;
        check_names(&store, split.len(), "--gt")?;
        return Ok((Truth::Store(store), None));
    }
    let Some(cache) = &args.gt_cache else {
        let improved = args.improved_root.as_deref();
        let frames = GtFrames::new(source, root, improved, args.png_scale, split)?;
        return Ok((Truth::Memory(frames), None));
    };
    let text = planedepth_io::regular::read_text(split_path)
        .with_context(|| format!("cannot read {}", split_path.display()))?;
    let improved = args.improved_root.clone().unwrap_or(root.to_path_buf());
    let dir = cache_dir(
        cache,
        split_path,
        &text,
        source,
        (root, &improved),
        args.png_scale,
    );
    let complete = dir.is_dir()
        && ArrayStore::open(&dir)
            .and_then(|s| s.names())
            .is_ok_and(|n| n.len() == split.len());
    if complete {
        crate::errln!("ground truth from the cache {}", dir.display());
    } else {
        std::fs::create_dir_all(cache)
            .with_context(|| format!("--gt-cache {}: cannot create it", cache.display()))?;
        gt::export(&ExportOptions {
            kitti_root: root.to_path_buf(),
            split: split_path.to_path_buf(),
            out: dir.clone(),
            source,
            improved_root: Some(improved),
            png_scale: args.png_scale,
            overwrite: true,
            keep_going: false,
        })
        .context("--gt-cache: exporting the ground truth")?;
    }
    let store = ArrayStore::open(&dir)?;
    check_names(&store, split.len(), "--gt-cache")?;
    Ok((Truth::Store(store), Some(dir)))
}
