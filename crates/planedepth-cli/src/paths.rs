//! Paths as the file system resolves them (shared by the commands' output checks).

use std::path::{Component, Path, PathBuf};

/// `p` made absolute with its symlinks resolved as far as it exists: the deepest existing
/// ancestor canonicalised, the rest appended (`.` dropped, `..` applied).
pub fn resolve(p: &Path) -> PathBuf {
    let mut abs = if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir().unwrap_or_default().join(p)
    };
    // A dangling symbolic link names the path it would create: follow it (a few hops).
    for _ in 0..16 {
        let dangling = std::fs::symlink_metadata(&abs).is_ok_and(|m| m.is_symlink())
            && std::fs::metadata(&abs).is_err();
        let Some(target) = dangling.then(|| std::fs::read_link(&abs).ok()).flatten() else {
            break;
        };
        abs = abs.parent().unwrap_or(Path::new("/")).join(target);
    }
    let mut base = abs.as_path();
    let mut rest: Vec<Component<'_>> = Vec::new();
    loop {
        if let Ok(c) = base.canonicalize() {
            let mut out = c;
            for comp in rest.iter().rev() {
                match comp {
                    Component::ParentDir => {
                        out.pop();
                    }
                    Component::CurDir => {}
                    other => out.push(other.as_os_str()),
                }
            }
            return out;
        }
        match (base.parent(), base.components().next_back()) {
            (Some(parent), Some(last)) => {
                rest.push(last);
                base = parent;
            }
            _ => return abs,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolve_follows_links_and_missing_tails() {
        let d = tempfile::tempdir().unwrap();
        let real = d.path().canonicalize().unwrap();
        std::fs::create_dir(real.join("a")).unwrap();
        std::os::unix::fs::symlink("/tmp", real.join("a/link")).unwrap();
        assert_eq!(resolve(&real.join("a/x/../y/./z")), real.join("a/y/z"));
        let tmp = Path::new("/tmp").canonicalize().unwrap();
        assert_eq!(resolve(&real.join("a/link/q")), tmp.join("q"));
        std::os::unix::fs::symlink("../b.json", real.join("a/dangling")).unwrap();
        assert_eq!(resolve(&real.join("a/dangling")), real.join("b.json"));
    }
}
