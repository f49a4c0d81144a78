//! How `eval --pred` pairs prediction arrays with ground-truth arrays, by name.
//!
//! A prediction matches the ground truth of the same name, with infer's suffix
//! (`NAME_depth`, `NAME_disp`) where the names do not match as they are. Where infer kept an
//! input's extension in its output name (`IMG_1.jpg_depth.npy` beside `IMG_1.png_depth.npy`,
//! docs/infer.md), the prediction `IMG_1.jpg` also matches the ground truth `IMG_1` (by stem)
//! when no ground truth is named `IMG_1.jpg` itself: both are scored against it, each
//! reported under its own name.

use std::collections::{BTreeMap, BTreeSet};

use crate::decode::IMAGE_EXTENSIONS;

/// The suffixes `infer` gives its arrays (`NAME_depth.npy`, `NAME_disp.npy`), tried in this
/// order when the prediction names do not match the ground truth's as they are.
pub const INFER_SUFFIXES: [&str; 2] = ["_depth", "_disp"];

/// One image to score.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pair {
    /// The name it is reported under: the ground truth's, or the prediction's where the two
    /// differ by an image extension (`IMG_1.jpg`).
    pub name: String,
    /// The ground-truth array's name.
    pub gt: String,
    /// The prediction array's name, with its suffix (`IMG_1.jpg_depth`).
    pub pred: String,
}

/// `name` without a trailing image extension (`IMG_1.jpg` → `IMG_1`), if it has one.
fn image_stem(name: &str) -> Option<&str> {
    let (stem, ext) = name.rsplit_once('.')?;
    let known = IMAGE_EXTENSIONS.iter().any(|x| ext.eq_ignore_ascii_case(x));
    (known && !stem.is_empty()).then_some(stem)
}

/// The ground-truth name prediction `base` (its name without infer's suffix) belongs to:
/// the same name, else its name without an image extension.
fn gt_of<'a>(base: &'a str, g: &BTreeSet<String>) -> Option<&'a str> {
    if g.contains(base) {
        return Some(base);
    }
    image_stem(base).filter(|s| g.contains(*s))
}

/// The predictions' bases under `suffix` (names that end with it, the suffix removed).
fn bases<'a>(p: &'a BTreeSet<String>, suffix: &str) -> Vec<&'a str> {
    p.iter().filter_map(|n| n.strip_suffix(suffix)).collect()
}

/// Whether every ground-truth name has a prediction under `suffix`.
fn covers(g: &BTreeSet<String>, p: &BTreeSet<String>, suffix: &str) -> bool {
    let hit: BTreeSet<&str> = bases(p, suffix)
        .iter()
        .filter_map(|b| gt_of(b, g))
        .collect();
    hit.len() == g.len()
}

/// The suffix to append to a GT name to get its prediction's name: `""` when the names match
/// as they are, else the first of [`INFER_SUFFIXES`] that makes them match.
pub fn pred_suffix(g: &BTreeSet<String>, p: &BTreeSet<String>) -> &'static str {
    if covers(g, p, "") {
        return "";
    }
    INFER_SUFFIXES
        .into_iter()
        .find(|suffix| covers(g, p, suffix))
        .unwrap_or("")
}

/// The pairs to score, sorted by reported name, and the names found on one side only
/// (ground truth, predictions), for the error.
pub fn pairs(
    g: &BTreeSet<String>,
    p: &BTreeSet<String>,
    suffix: &str,
) -> (Vec<Pair>, Vec<String>, Vec<String>) {
    let mut out: BTreeMap<String, Pair> = BTreeMap::new();
    let mut only_p = Vec::new();
    let mut hit: BTreeSet<&str> = BTreeSet::new();
    for base in bases(p, suffix) {
        let Some(gt) = gt_of(base, g) else {
            only_p.push(base.to_string());
            continue;
        };
        hit.insert(gt);
        let pair = Pair {
            name: base.to_string(),
            gt: gt.to_string(),
            pred: format!("{base}{suffix}"),
        };
        out.insert(pair.name.clone(), pair);
    }
    let only_g = g
        .iter()
        .filter(|n| !hit.contains(n.as_str()))
        .cloned()
        .collect();
    (out.into_values().collect(), only_g, only_p)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(v: &[&str]) -> BTreeSet<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn predictions_with_an_extension_match_by_stem() {
        let g = set(&["IMG_1", "IMG_2"]);
        let p = set(&["IMG_1.jpg_depth", "IMG_1.png_depth", "IMG_2_depth"]);
        assert_eq!(pred_suffix(&g, &p), "_depth");
        let (v, only_g, only_p) = pairs(&g, &p, "_depth");
        let got: Vec<(&str, &str, &str)> = v
            .iter()
            .map(|x| (x.name.as_str(), x.gt.as_str(), x.pred.as_str()))
            .collect();
        assert_eq!(
            got,
            [
                ("IMG_1.jpg", "IMG_1", "IMG_1.jpg_depth"),
                ("IMG_1.png", "IMG_1", "IMG_1.png_depth"),
                ("IMG_2", "IMG_2", "IMG_2_depth"),
            ]
        );
        assert!(only_g.is_empty() && only_p.is_empty());
    }

    #[test]
    fn a_ground_truth_named_with_the_extension_wins() {
        // GT per input file: each prediction pairs with its own.
        let g = set(&["IMG_1", "IMG_1.png"]);
        let p = set(&["IMG_1.png_depth", "IMG_1_depth"]);
        let (v, only_g, only_p) = pairs(&g, &p, pred_suffix(&g, &p));
        let got: Vec<(&str, &str)> = v.iter().map(|x| (x.gt.as_str(), x.pred.as_str())).collect();
        assert_eq!(
            got,
            [("IMG_1", "IMG_1_depth"), ("IMG_1.png", "IMG_1.png_depth")]
        );
        assert!(only_g.is_empty() && only_p.is_empty());
        // An extension that is not an image's does not match by stem.
        let (g, p) = (set(&["a"]), set(&["a.txt_depth", "a_disp"]));
        assert_eq!(pred_suffix(&g, &p), "_disp");
        let (_, only_g, only_p) = pairs(&g, &p, "_depth");
        assert_eq!((only_g, only_p), (vec!["a".into()], vec!["a.txt".into()]));
        // Plain names as they are.
        let (g, p) = (set(&["a", "b"]), set(&["a", "b", "c"]));
        assert_eq!(pred_suffix(&g, &p), "");
        let (v, _, only_p) = pairs(&g, &p, "");
        assert_eq!((v.len(), only_p), (2, vec!["c".to_string()]));
    }
}
