//! The output paths of `planedepth eval`, checked before any work: an output may not be an
//! input, the outputs must be distinct, `-` (stdout) is taken only by `--json`, and
//! `--save-pred` may not write into a ground-truth folder.

use std::os::unix::fs::MetadataExt;
use std::path::Path;

use anyhow::Result;

use super::EvalArgs;

use crate::paths::resolve;

/// Whether `a` and `b` name one file: the same resolved path, or the same inode.
fn same(a: &Path, b: &Path) -> bool {
    if resolve(a) == resolve(b) {
        return true;
    }
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => false,
    }
}

/// The inputs of the run, by flag.
fn inputs(a: &EvalArgs) -> Vec<(&'static str, &Path)> {
    let all = [
        ("--gt", a.gt.as_deref()),
        ("--pred", a.pred.as_deref()),
        ("--pred-ground", a.pred_ground.as_deref()),
        ("--gt-ground", a.gt_ground.as_deref()),
        ("--model", a.model.as_deref()),
        ("--kitti-root", a.kitti_root.as_deref()),
        ("--split", a.split.as_deref()),
        ("--gt-cache", a.gt_cache.as_deref()),
        ("--improved-root", a.improved_root.as_deref()),
        ("--baseline-metrics", a.baseline_metrics.as_deref()),
    ];
    all.into_iter()
        .filter_map(|(f, p)| p.map(|p| (f, p)))
        .collect()
}

/// Checks the output flags (usage errors, exit 2, naming both flags and the path).
pub(super) fn check(a: &EvalArgs) -> Result<()> {
    let dash = Path::new("-");
    for (flag, p) in [
        ("--per-image", a.per_image.as_deref()),
        ("--summary-md", a.summary_md.as_deref()),
        ("--save-pred", a.save_pred.as_deref()),
    ] {
        if p == Some(dash) {
            return crate::exit::usage(format!(
                "{flag} -: only --json writes to stdout; name a file"
            ));
        }
    }
    let mut outs: Vec<(&str, &Path)> = Vec::new();
    if let Some(p) = a.json.as_deref().filter(|p| *p != dash) {
        outs.push(("--json", p));
    }
    outs.extend(a.per_image.as_deref().map(|p| ("--per-image", p)));
    outs.extend(a.summary_md.as_deref().map(|p| ("--summary-md", p)));
    let ins = inputs(a);
    for (i, (flag, p)) in outs.iter().enumerate() {
        if p.is_dir() {
            return crate::exit::usage(format!("{flag} {}: is a directory", p.display()));
        }
        for (other, q) in &outs[..i] {
            if same(p, q) {
                return crate::exit::usage(format!(
                    "{other} and {flag} both write {}: give each its own file",
                    p.display()
                ));
            }
        }
        for (input, q) in &ins {
            if same(p, q) {
                return crate::exit::usage(format!(
                    "{flag} {} is the input {input} {}: an output may not replace an input",
                    p.display(),
                    q.display()
                ));
            }
            // Inside an input folder: no existing file replaced, no name the run reads.
            let arrays = matches!(
                *input,
                "--gt" | "--pred" | "--gt-ground" | "--pred-ground" | "--gt-cache"
            );
            if arrays && q.is_dir() && resolve(p).starts_with(resolve(q)) {
                let read_kind = p.extension().is_some_and(|e| {
                    ["npy", "npz", "png"]
                        .iter()
                        .any(|x| e.eq_ignore_ascii_case(x))
                });
                if read_kind || p.exists() {
                    return crate::exit::usage(format!(
                        "{flag} {} lies in the input folder {input} {}: an output may not \
                         replace or add to what the run reads; name a file elsewhere",
                        p.display(),
                        q.display()
                    ));
                }
            }
        }
    }
    if let Some(s) = &a.save_pred {
        let real = resolve(s);
        for (input, q) in &ins {
            let guarded = matches!(
                *input,
                "--gt" | "--gt-ground" | "--gt-cache" | "--pred-ground"
            );
            let q_real = resolve(q);
            if same(s, q) || (guarded && real.starts_with(&q_real)) {
                return crate::exit::usage(format!(
                    "--save-pred {} is inside the input {input} {}: the predictions would \
                     replace what this run reads; choose another folder",
                    s.display(),
                    q.display()
                ));
            }
        }
        if s.exists() && !s.is_dir() {
            return crate::exit::usage(format!("--save-pred {}: not a directory", s.display()));
        }
    }
    Ok(())
}

/// Refuses (without `--overwrite`) a `--save-pred` run that would replace files already
/// there: `DIR/NNNNNN.npy` (and `NNNNNN_ground.png` with ground masks) for `n` split lines.
pub(super) fn check_save_pred(a: &EvalArgs, n: usize, ground: bool) -> Result<()> {
    let Some(dir) = &a.save_pred else {
        return Ok(());
    };
    if a.overwrite || !dir.is_dir() {
        return Ok(());
    }
    let mut found = Vec::new();
    for i in 0..n {
        let mut names = vec![format!("{i:06}.npy")];
        if ground {
            names.push(format!("{i:06}_ground.png"));
        }
        for name in names {
            let p = dir.join(name);
            if std::fs::symlink_metadata(&p).is_ok() {
                found.push(p);
            }
        }
    }
    if let Some(first) = found.first() {
        anyhow::bail!(
            "--save-pred {}: {} of the files this run writes already exist, first {}: pass \
             --overwrite to replace them, or choose another folder",
            dir.display(),
            found.len(),
            first.display()
        );
    }
    Ok(())
}
