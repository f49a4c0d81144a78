//! `flock(2)` on open files and folders (std's `File::lock` needs Rust 1.89; the MSRV is
//! 1.85): the writer's lock on its temporaries ([`crate::atomic`], [`crate::stale`]) and
//! infer's lock on `--out` while it changes its record.

use std::fs::File;
use std::io;
use std::os::fd::AsRawFd;

#[allow(unsafe_code)]
fn flock(file: &File, op: libc::c_int) -> io::Result<()> {
    loop {
        // SAFETY: flock(2) on the open descriptor `file` owns; no memory is passed.
        let rc = unsafe { libc::flock(file.as_raw_fd(), op) };
        if rc == 0 {
            return Ok(());
        }
        let e = io::Error::last_os_error();
        if e.kind() != io::ErrorKind::Interrupted {
            return Err(e);
        }
    }
}

/// Takes an exclusive lock on `file`, waiting for it (released when the last handle of the
/// open file closes).
pub fn lock(file: &File) -> io::Result<()> {
    flock(file, libc::LOCK_EX)
}

/// Takes an exclusive lock on `file` if no one holds one: `Ok(false)` when another open file
/// holds it.
pub fn try_lock(file: &File) -> io::Result<bool> {
    match flock(file, libc::LOCK_EX | libc::LOCK_NB) {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(false),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_lock_blocks_another_open_file() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("f");
        let a = File::create(&p).unwrap();
        lock(&a).unwrap();
        let b = File::open(&p).unwrap();
        assert!(!try_lock(&b).unwrap());
        drop(a);
        assert!(try_lock(&b).unwrap());
    }
}
