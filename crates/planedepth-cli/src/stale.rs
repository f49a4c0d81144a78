//! Removing the temporary files and folders a killed run left behind: names of the exact
//! form `.pdtmp.<pid>.<n>` ([`TEMP_PREFIX`]) whose process is no longer running. A live
//! process's temporaries (a concurrent shard's) are kept, and no other name is touched.

use std::fs;
use std::path::Path;

use crate::atomic::TEMP_PREFIX;

/// The process id a temporary name carries, if it is one of ours.
fn temp_pid(name: &str) -> Option<u32> {
    let (pid, n) = name.strip_prefix(TEMP_PREFIX)?.split_once('.')?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if !digits(pid) || !digits(n) {
        return None;
    }
    pid.parse().ok()
}

fn alive(pid: u32) -> bool {
    pid == std::process::id() || Path::new("/proc").join(pid.to_string()).exists()
}

/// Removes stale temporaries directly in `dir` and, with `recursive`, in its sub-folders
/// (symlinks are not followed). Returns how many were removed; errors are ignored (a folder
/// that cannot be listed has nothing of ours to clean).
pub fn clean(dir: &Path, recursive: bool) -> usize {
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    if !Path::new("/proc/self").exists() {
        return 0; // no way to tell a dead process from a live one
    }
    let Ok(entries) = fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for e in entries.flatten() {
        let Ok(t) = e.file_type() else { continue };
        let name = e.file_name();
        let stale = name.to_str().and_then(temp_pid).is_some_and(|p| !alive(p));
        let path = e.path();
        if stale {
            let gone = if t.is_dir() {
                fs::remove_dir_all(&path)
            } else {
                fs::remove_file(&path)
            };
            removed += usize::from(gone.is_ok());
        } else if recursive && t.is_dir() {
            removed += clean(&path, true);
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn removes_dead_temporaries_only() {
        let d = tempfile::tempdir().unwrap();
        let dead = 4_000_000_000u32; // above any pid_max
        let mine = std::process::id();
        fs::create_dir_all(d.path().join("sub")).unwrap();
        for n in [
            format!("sub/.pdtmp.{dead}.0"),
            format!(".pdtmp.{dead}.1"),
            format!(".a.npy.tmp{dead}"),
            format!(".pdtmp.{dead}.x"),
            format!(".pdtmp.{mine}.3"),
            "keep.png".into(),
        ] {
            fs::write(d.path().join(n), b"x").unwrap();
        }
        fs::create_dir_all(d.path().join(format!(".pdtmp.{dead}.9/x"))).unwrap();
        assert_eq!(clean(d.path(), true), 3);
        let mut left: Vec<_> = fs::read_dir(d.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        left.sort();
        let mut want = vec![
            format!(".a.npy.tmp{dead}"),
            format!(".pdtmp.{dead}.x"),
            format!(".pdtmp.{mine}.3"),
            "keep.png".into(),
            "sub".into(),
        ];
        want.sort();
        assert_eq!(left, want);
        assert_eq!(fs::read_dir(d.path().join("sub")).unwrap().count(), 0);
    }
}
