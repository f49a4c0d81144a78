//! Removing the temporary files and folders a killed run left behind: names of the exact
//! form `.pdtmp.<pid>.<n>` ([`TEMP_PREFIX`]) whose writer is provably gone. The process id in
//! the name is never trusted (a live run in another PID namespace, a container sharing the
//! folder, has a pid this one cannot see): every writer holds an exclusive `flock` on its
//! temporary file or folder from creation to rename ([`crate::atomic::create_locked`]), so
//! one whose lock this process can take has no live writer. It is removed while the lock is
//! held; a writer that created the name just before (and had not locked it yet) finds its
//! name gone once it holds the lock, and takes another. No other name is touched.

use std::fs;
use std::path::Path;

use crate::atomic::TEMP_PREFIX;

/// Whether `name` is one of ours: `.pdtmp.<digits>.<digits>`.
fn is_temp_name(name: &str) -> bool {
    let Some((pid, n)) = name
        .strip_prefix(TEMP_PREFIX)
        .and_then(|r| r.split_once('.'))
    else {
        return false;
    };
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    digits(pid) && digits(n)
}

/// Removes the temporary at `path` if its writer's lock can be taken (then it has none).
fn remove_if_unlocked(path: &Path, is_dir: bool) -> bool {
    use std::os::unix::fs::OpenOptionsExt;
    let Ok(f) = fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOFOLLOW)
        .open(path)
    else {
        return false;
    };
    if !crate::flock::try_lock(&f).unwrap_or(false) {
        return false; // a live writer, whatever its pid
    }
    // Removed while the lock is held (a writer about to lock it then sees its name gone).
    let gone = if is_dir {
        fs::remove_dir_all(path)
    } else {
        fs::remove_file(path)
    };
    drop(f);
    gone.is_ok()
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
    let Ok(entries) = fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for e in entries.flatten() {
        let Ok(m) = fs::symlink_metadata(e.path()) else {
            continue;
        };
        let t = m.file_type();
        let path = e.path();
        let ours = e.file_name().to_str().is_some_and(is_temp_name);
        if ours && (t.is_dir() || t.is_file()) {
            removed += usize::from(remove_if_unlocked(&path, t.is_dir()));
        } else if recursive && t.is_dir() && !ours {
            removed += clean(&path, true);
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn removes_unlocked_temporaries_only_whatever_their_pid() {
        let d = tempfile::tempdir().unwrap();
        let dead = 4_000_000_000u32; // above any pid_max
        let mine = std::process::id();
        fs::create_dir_all(d.path().join("sub")).unwrap();
        for n in [
            format!("sub/.pdtmp.{dead}.0"),
            format!(".pdtmp.{dead}.1"),
            format!(".a.npy.tmp{dead}"),
            format!(".pdtmp.{dead}.x"),
            // Our own pid, but unlocked: the pid is not what decides.
            format!(".pdtmp.{mine}.3"),
            "keep.png".into(),
        ] {
            fs::write(d.path().join(n), b"x").unwrap();
        }
        // A live writer, whatever its pid says: the lock is held.
        let (live, held) = crate::atomic::create_locked(&d.path().join("x.png")).unwrap();
        let (live_dir, held_dir) = crate::atomic::create_locked_dir(&d.path().join("y")).unwrap();
        fs::create_dir_all(d.path().join(format!(".pdtmp.{dead}.9/x"))).unwrap();
        assert_eq!(clean(d.path(), true), 4);
        let mut left: Vec<_> = fs::read_dir(d.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        left.sort();
        let name = |p: &Path| p.file_name().unwrap().to_str().unwrap().to_string();
        let mut want = vec![
            format!(".a.npy.tmp{dead}"),
            format!(".pdtmp.{dead}.x"),
            name(&live),
            name(&live_dir),
            "keep.png".into(),
            "sub".into(),
        ];
        want.sort();
        assert_eq!(left, want);
        assert_eq!(fs::read_dir(d.path().join("sub")).unwrap().count(), 0);
        drop((held, held_dir));
        assert_eq!(
            clean(d.path(), false),
            2,
            "the locks are gone with their writer"
        );
    }
}
