//! Output stems that stay distinct: inputs whose stems collide but whose extensions differ
//! (`IMG_1.jpg` next to `IMG_1.png`) keep their extension in the output name
//! (`IMG_1.jpg_depth.npy`, `IMG_1.png_depth.npy`); every other input keeps its plain stem
//! (`IMG_2_depth.npy`). Collisions that extensions do not separate are an error.

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::path::{Path, PathBuf};

use anyhow::{bail, Result};

use super::inputs::InputItem;

/// The input's file extension as written (`jpg`, `JPG`), empty when it has none.
fn extension(p: &Path) -> OsString {
    p.extension().map(OsString::from).unwrap_or_default()
}

/// `rel_stem` with `.ext` appended to its file name (`a/IMG_1` → `a/IMG_1.jpg`).
fn with_extension(rel_stem: &Path, ext: &OsString) -> PathBuf {
    let mut name = rel_stem.file_name().unwrap_or_default().to_os_string();
    name.push(".");
    name.push(ext);
    rel_stem.with_file_name(name)
}

/// Gives the inputs whose output stems collide their extension in the stem, when that
/// separates them; errors when two inputs would still write the same outputs: the same stem
/// and the same extension (two paths of one name), extensions that differ only in case
/// (`x.PNG`, `x.png`: one name on a case-insensitive file system), or a stem that, with its
/// extension, meets another input's plain stem (`x.jpg` beside `x.jpg.png`). Inputs that
/// already failed (`problem`) are left as they are.
pub fn disambiguate(items: &mut [InputItem]) -> Result<()> {
    let mut by_stem: BTreeMap<PathBuf, Vec<usize>> = BTreeMap::new();
    for (i, it) in items.iter().enumerate() {
        if it.problem.is_none() {
            by_stem.entry(it.rel_stem.clone()).or_default().push(i);
        }
    }
    for (stem, group) in by_stem.iter().filter(|(_, g)| g.len() > 1) {
        let mut by_ext: BTreeMap<String, usize> = BTreeMap::new();
        for &i in group {
            let ext = extension(&items[i].path);
            let key = ext.to_string_lossy().to_lowercase();
            if let Some(j) = by_ext.insert(key, i) {
                let (a, b) = (&items[j].path, &items[i].path);
                if extension(a) == ext {
                    bail!(
                        "inputs {} and {} would write the same outputs ({}_*): two paths with \
                         one file name and extension; pass their common directory instead, or \
                         name only one of them",
                        a.display(),
                        b.display(),
                        stem.display()
                    );
                }
                bail!(
                    "inputs {} and {} differ only in the case of their extension: their \
                     outputs ({}_* and {}_*) would be one file on a case-insensitive file \
                     system; rename one of them",
                    a.display(),
                    b.display(),
                    with_extension(stem, &extension(a)).display(),
                    with_extension(stem, &ext).display()
                );
            }
        }
        for &i in group {
            let ext = extension(&items[i].path);
            items[i].rel_stem = with_extension(stem, &ext);
        }
    }
    let mut seen: BTreeMap<&Path, &Path> = BTreeMap::new();
    for it in items.iter().filter(|it| it.problem.is_none()) {
        if let Some(other) = seen.insert(&it.rel_stem, &it.path) {
            bail!(
                "inputs {} and {} would write the same outputs ({}_*): rename one of them",
                other.display(),
                it.path.display(),
                it.rel_stem.display()
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn item(path: &str, stem: &str) -> InputItem {
        InputItem::file(PathBuf::from(path), PathBuf::from(stem), None)
    }

    fn stems(items: &[InputItem]) -> Vec<String> {
        items
            .iter()
            .map(|i| i.rel_stem.display().to_string())
            .collect()
    }

    #[test]
    fn only_colliding_stems_keep_their_extension() {
        let mut v = vec![
            item("in/a/IMG_1.JPG", "a/IMG_1"),
            item("in/a/IMG_1.png", "a/IMG_1"),
            item("in/a/IMG_1.webp", "a/IMG_1"),
            item("in/a/IMG_2.png", "a/IMG_2"),
            item("in/b/IMG_1.png", "b/IMG_1"),
        ];
        disambiguate(&mut v).unwrap();
        assert_eq!(
            stems(&v),
            [
                "a/IMG_1.JPG",
                "a/IMG_1.png",
                "a/IMG_1.webp",
                "a/IMG_2",
                "b/IMG_1"
            ]
        );
        // The output name is the stem plus the kind's suffix.
        let p = super::super::outputs::output_path(
            Path::new("out"),
            &v[1].rel_stem,
            super::super::outputs::OutputKind::DepthNpy,
        );
        assert_eq!(p, PathBuf::from("out/a/IMG_1.png_depth.npy"));
    }

    #[test]
    fn clashes_that_extensions_do_not_separate_are_errors() {
        let case = |v: &mut Vec<InputItem>| disambiguate(v).unwrap_err().to_string();
        let e = case(&mut vec![item("d/x.PNG", "x"), item("d/x.png", "x")]);
        assert!(e.contains("only in the case"), "{e}");
        assert!(e.contains("x.PNG_*") && e.contains("x.png_*"), "{e}");
        let e = case(&mut vec![item("a/z.png", "z"), item("b/z.png", "z")]);
        assert!(e.contains("same outputs (z_*)"), "{e}");
        let e = case(&mut vec![
            item("d/x.jpg", "x"),
            item("d/x.png", "x"),
            item("d/x.jpg.png", "x.jpg"),
        ]);
        assert!(e.contains("same outputs (x.jpg_*)"), "{e}");
        // An input that already failed takes no name.
        let mut v = vec![item("d/x.png", "x"), item("d/x.jpg", "x")];
        v[1].problem = Some("cannot list".into());
        disambiguate(&mut v).unwrap();
        assert_eq!(stems(&v), ["x", "x"]);
    }
}
