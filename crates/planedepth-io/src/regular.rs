//! The one way planedepth opens a file it reads: the path is followed through symlinks and
//! must be a regular file (a FIFO would block the reader forever, `/dev/zero` would never
//! end), no larger than a documented limit for its kind (docs/limits.md). The open itself
//! never blocks: it uses `O_NONBLOCK`, which a regular file ignores.

use std::fs::{File, OpenOptions};
use std::io::Read;
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;

use crate::{Error, Result};

/// Largest text file read (calibration, split and list files): 64 MiB.
pub const MAX_TEXT_BYTES: u64 = 64 << 20;
/// Largest image file read (PNG, JPEG): 512 MiB.
pub const MAX_IMAGE_BYTES: u64 = 512 << 20;
/// Largest array file read (`.npy`, velodyne `.bin`, one `.npz` entry): 2 GiB.
pub const MAX_ARRAY_BYTES: u64 = 1 << 31;
/// Largest model file opened (ONNX): 4 GiB.
pub const MAX_MODEL_BYTES: u64 = 1 << 32;

fn kind_of(t: std::fs::FileType) -> &'static str {
    if t.is_dir() {
        "a directory"
    } else if t.is_fifo() {
        "a FIFO (named pipe)"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    }
}

/// Opens `path` for reading if it is a regular file of at most `limit` bytes; returns the
/// file and its size.
pub fn open(path: &Path, limit: u64) -> Result<(File, u64)> {
    let io = |source| Error::Io {
        action: "read",
        path: path.to_path_buf(),
        source,
    };
    let file = OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    if !meta.file_type().is_file() {
        return Err(Error::NotRegular {
            path: path.to_path_buf(),
            kind: kind_of(meta.file_type()),
        });
    }
    if meta.len() > limit {
        return Err(Error::FileTooLarge {
            path: path.to_path_buf(),
            size: meta.len(),
            limit,
        });
    }
    Ok((file, meta.len()))
}

/// Reads the regular file `path` (see [`open`]) into `buf` (cleared first).
pub fn read_into(path: &Path, limit: u64, buf: &mut Vec<u8>) -> Result<()> {
    let (file, size) = open(path, limit)?;
    buf.clear();
    buf.reserve(size as usize);
    // `take` keeps a file that grows while it is read within the limit too.
    file.take(limit + 1)
        .read_to_end(buf)
        .map_err(|source| Error::Io {
            action: "read",
            path: path.to_path_buf(),
            source,
        })?;
    if buf.len() as u64 > limit {
        return Err(Error::FileTooLarge {
            path: path.to_path_buf(),
            size: buf.len() as u64,
            limit,
        });
    }
    Ok(())
}

/// Reads the regular file `path` (see [`open`]).
pub fn read(path: &Path, limit: u64) -> Result<Vec<u8>> {
    let mut buf = Vec::new();
    read_into(path, limit, &mut buf)?;
    Ok(buf)
}

/// Reads the regular text file `path` (at most [`MAX_TEXT_BYTES`]) as UTF-8, without a
/// leading byte-order mark.
pub fn read_text(path: &Path) -> Result<String> {
    let bytes = read(path, MAX_TEXT_BYTES)?;
    let text = String::from_utf8(bytes).map_err(|_| Error::NotUtf8 {
        path: path.to_path_buf(),
    })?;
    Ok(match text.strip_prefix('\u{feff}') {
        Some(rest) => rest.to_string(),
        None => text,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_fifos_devices_directories_and_big_files() {
        let d = std::env::temp_dir().join(format!("pd-regular-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let fifo = d.join("x.png");
        let _ = std::fs::remove_file(&fifo);
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if made.is_ok_and(|s| s.success()) {
            let e = read(&fifo, 10).unwrap_err().to_string();
            assert!(e.contains("x.png") && e.contains("FIFO"), "{e}");
        }
        let zero = d.join("zero.png");
        let _ = std::fs::remove_file(&zero);
        std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
        let e = read(&zero, 10).unwrap_err().to_string();
        assert!(
            e.contains("zero.png") && e.contains("character device"),
            "{e}"
        );
        assert!(read(&d, 10)
            .unwrap_err()
            .to_string()
            .contains("a directory"));
        let big = d.join("big.txt");
        std::fs::write(&big, b"\xef\xbb\xbfhello").unwrap();
        assert_eq!(read_text(&big).unwrap(), "hello");
        let e = read(&big, 3).unwrap_err().to_string();
        assert!(e.contains("big.txt") && e.contains("limit"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
