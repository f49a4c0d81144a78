//! Keyed array files shared by `export-gt`, `eval` and `infer`: a directory of `NAME.npy`
//! files or an `.npz` archive of `NAME.npy` entries (what `np.save` / `np.savez` write).

use std::collections::BTreeSet;
use std::fs;
use std::io::{BufReader, Read, Seek, Write};
use std::path::{Path, PathBuf};

use crate::npy::{decode_f32, decode_f32_into, NpyArray};
use crate::{Error, Result};

/// Largest `.npy` entry read from an `.npz`: 256 MiB (64 million float32 values, 1.6 times a
/// 40-megapixel map). An entry that declares more is refused before anything is inflated:
/// deflate shrinks a constant array a thousandfold, so an 8 MB archive can hold a
/// 20000×20000 entry whose 1.6 GB (decoded twice, for ground truth and prediction) would
/// exhaust the memory of `eval` instead of being an error (docs/limits.md).
pub const MAX_ENTRY_BYTES: u64 = 256 << 20;

/// Largest `.npz` archive opened (its entries are read one at a time).
pub const MAX_ARCHIVE_BYTES: u64 = 1 << 40;

/// Most bytes reserved ahead of decompressing an `.npz` entry.
const RESERVE_LIMIT: u64 = 64 << 20;

/// True if `path` names an `.npz` archive (by extension).
pub fn is_npz(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npz"))
}

fn io_err<'p>(action: &'static str, path: &'p Path) -> impl FnOnce(std::io::Error) -> Error + 'p {
    move |source| Error::Io {
        action,
        path: path.to_path_buf(),
        source,
    }
}

/// A keyed collection of arrays on disk.
#[derive(Debug, Clone)]
pub enum ArrayStore {
    /// A directory of `NAME.npy` files.
    Dir(PathBuf),
    /// An `.npz` archive of `NAME.npy` entries.
    Npz(PathBuf),
}

impl ArrayStore {
    /// Opens `path`: an `.npz` file or a directory, which must exist.
    pub fn open(path: &Path) -> Result<Self> {
        if is_npz(path) && path.is_file() {
            Ok(ArrayStore::Npz(path.to_path_buf()))
        } else if path.is_dir() {
            Ok(ArrayStore::Dir(path.to_path_buf()))
        } else if path.exists() {
            Err(Error::NotAStore {
                path: path.to_path_buf(),
            })
        } else {
            Err(Error::NoSuchPath {
                path: path.to_path_buf(),
            })
        }
    }

    /// The path this store was opened from.
    pub fn path(&self) -> &Path {
        match self {
            ArrayStore::Dir(p) | ArrayStore::Npz(p) => p,
        }
    }

    /// The array names (file stems or archive keys), sorted; an empty store is an error.
    pub fn names(&self) -> Result<BTreeSet<String>> {
        let mut names = BTreeSet::new();
        match self {
            ArrayStore::Dir(dir) => {
                for entry in fs::read_dir(dir).map_err(io_err("list", dir))? {
                    let entry = entry.map_err(io_err("list", dir))?;
                    let raw = entry.file_name();
                    let Some(name) = raw.to_str() else {
                        if raw.as_encoded_bytes().ends_with(b".npy") {
                            return Err(Error::NonUtf8Name { path: entry.path() });
                        }
                        continue;
                    };
                    if let Some(stem) = name.strip_suffix(".npy") {
                        if !stem.is_empty() && !stem.starts_with('.') {
                            names.insert(stem.to_string());
                        }
                    }
                }
            }
            ArrayStore::Npz(p) => {
                let zip = open_zip(p)?;
                for name in zip.file_names() {
                    if let Some(stem) = name.strip_suffix(".npy") {
                        names.insert(stem.to_string());
                    }
                }
            }
        }
        if names.is_empty() {
            return Err(Error::EmptyStore {
                path: self.path().to_path_buf(),
            });
        }
        Ok(names)
    }

    /// A reader for this store (one per thread: an `.npz` reader holds an open archive).
    pub fn reader(&self) -> Result<ArrayReader> {
        Ok(match self {
            ArrayStore::Dir(d) => ArrayReader::Dir(d.clone()),
            ArrayStore::Npz(p) => ArrayReader::Npz(Box::new(open_zip(p)?), p.clone()),
        })
    }
}

fn open_zip(p: &Path) -> Result<zip::ZipArchive<BufReader<fs::File>>> {
    let (f, _) = crate::regular::open(p, MAX_ARCHIVE_BYTES)?;
    zip::ZipArchive::new(BufReader::new(f)).map_err(|source| Error::NotZip {
        what: p.display().to_string(),
        source,
    })
}

/// Reads arrays by name from an [`ArrayStore`].
pub enum ArrayReader {
    /// Reads `DIR/NAME.npy`.
    Dir(PathBuf),
    /// Reads entry `NAME.npy` of an open archive.
    Npz(Box<zip::ZipArchive<BufReader<fs::File>>>, PathBuf),
}

impl ArrayReader {
    /// Reads and decodes array `name`.
    pub fn read(&mut self, name: &str) -> Result<NpyArray> {
        let (mut bytes, mut data) = (Vec::new(), Vec::new());
        let shape = self.read_into(name, &mut bytes, &mut data)?;
        Ok(NpyArray { shape, data })
    }

    /// Reads array `name` into caller-owned buffers (`bytes`: the file, `data`: the values);
    /// returns its shape.
    pub fn read_into(
        &mut self,
        name: &str,
        bytes: &mut Vec<u8>,
        data: &mut Vec<f32>,
    ) -> Result<Vec<usize>> {
        let what = self.read_bytes(name, bytes)?;
        decode_f32_into(bytes, &what, data)
    }

    /// Reads the undecoded `.npy` bytes of array `name` into `bytes` (one read into a reused
    /// buffer); returns the name to use in errors (the file, or `archive[key]`).
    pub fn read_bytes(&mut self, name: &str, bytes: &mut Vec<u8>) -> Result<String> {
        bytes.clear();
        match self {
            ArrayReader::Dir(d) => {
                let p = d.join(format!("{name}.npy"));
                crate::regular::read_into(&p, crate::regular::MAX_ARRAY_BYTES, bytes)?;
                Ok(p.display().to_string())
            }
            ArrayReader::Npz(zip, p) => {
                let what = format!("{}[{name}]", p.display());
                read_npz_entry(zip, name, &what, bytes)?;
                Ok(what)
            }
        }
    }
}

fn read_npz_entry<R: Read + Seek>(
    zip: &mut zip::ZipArchive<R>,
    name: &str,
    what: &str,
    bytes: &mut Vec<u8>,
) -> Result<()> {
    let entry = zip
        .by_name(&format!("{name}.npy"))
        .map_err(|source| Error::NoEntry {
            what: what.to_string(),
            source,
        })?;
    bytes.clear();
    // The declared size is checked before inflating anything. It may also be a lie (found
    // by fuzzing: a 100-byte file declaring 2 GiB), so only a modest amount is reserved up
    // front, and no more than the declared size is ever inflated.
    let declared = entry.size();
    if declared > MAX_ENTRY_BYTES {
        return Err(Error::EntryTooLarge {
            what: what.to_string(),
            limit: MAX_ENTRY_BYTES,
        });
    }
    if bytes
        .try_reserve(declared.min(RESERVE_LIMIT) as usize)
        .is_err()
    {
        return Err(Error::EntryTooLarge {
            what: what.to_string(),
            limit: MAX_ENTRY_BYTES,
        });
    }
    entry
        .take(declared + 1)
        .read_to_end(bytes)
        .map_err(|source| Error::Decompress {
            what: what.to_string(),
            source,
        })?;
    if bytes.len() as u64 > declared {
        return Err(Error::EntryTooLarge {
            what: what.to_string(),
            limit: MAX_ENTRY_BYTES,
        });
    }
    Ok(())
}

/// Decodes every `.npy` entry of in-memory `.npz` bytes (for tests and fuzzing).
pub fn decode_npz(bytes: &[u8], what: &str) -> Result<Vec<(String, NpyArray)>> {
    let mut zip =
        zip::ZipArchive::new(std::io::Cursor::new(bytes)).map_err(|source| Error::NotZip {
            what: what.to_string(),
            source,
        })?;
    let names: Vec<String> = zip
        .file_names()
        .filter_map(|n| n.strip_suffix(".npy").map(str::to_string))
        .collect();
    let mut out = Vec::with_capacity(names.len());
    for name in names {
        let w = format!("{what}[{name}]");
        let mut bytes = Vec::new();
        read_npz_entry(&mut zip, &name, &w, &mut bytes)?;
        out.push((name, decode_f32(&bytes, &w)?));
    }
    Ok(out)
}

/// Writes `.npz` archives entry by entry (deflate level 1, readable by `np.load`).
///
/// An archive dropped before [`NpzWriter::finish`] (after an error) is abandoned as it is,
/// and once a write has failed (a full disk) nothing more is written: the zip writer's own
/// attempt to finalise the archive on drop would fail again and print a second message.
pub struct NpzWriter<W: Write + Seek> {
    /// Always `Some` until `finish` or `drop` takes it.
    zip: Option<zip::ZipWriter<Latch<W>>>,
}

/// A writer that stops at its first failure (of a write, a flush or a seek, which flushes a
/// buffered writer): that error is returned, and later writes and seeks only move a
/// virtual position.
struct Latch<W> {
    inner: W,
    /// The position (real until a failure, virtual after).
    pos: u64,
    failed: bool,
}

impl<W> Latch<W> {
    /// Records `r`'s failure, if any.
    fn watch<T>(&mut self, r: std::io::Result<T>) -> std::io::Result<T> {
        self.failed |= r.is_err();
        r
    }
}

impl<W: Write + Seek> Write for Latch<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.failed {
            self.pos += buf.len() as u64;
            return Ok(buf.len());
        }
        let n = self.inner.write(buf);
        let n = self.watch(n)?;
        self.pos += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if self.failed {
            return Ok(());
        }
        let r = self.inner.flush();
        self.watch(r)
    }
}

impl<W: Write + Seek> Seek for Latch<W> {
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        if !self.failed {
            let r = self.inner.seek(to);
            self.pos = self.watch(r)?;
            return Ok(self.pos);
        }
        self.pos = match to {
            std::io::SeekFrom::Start(n) => n,
            std::io::SeekFrom::Current(d) | std::io::SeekFrom::End(d) => {
                self.pos.saturating_add_signed(d)
            }
        };
        Ok(self.pos)
    }
}

impl<W: Write + Seek> Drop for NpzWriter<W> {
    fn drop(&mut self) {
        // An abandoned archive is left as it is (the zip writer's drop would finalise it).
        if let Some(zip) = self.zip.take() {
            std::mem::forget(zip);
        }
    }
}

fn finished() -> Error {
    Error::ZipWrite(zip::result::ZipError::Io(std::io::Error::other(
        "the archive is already finished",
    )))
}

impl<W: Write + Seek> NpzWriter<W> {
    /// Starts an archive on `w`.
    pub fn new(w: W) -> Self {
        let latch = Latch {
            inner: w,
            pos: 0,
            failed: false,
        };
        NpzWriter {
            zip: Some(zip::ZipWriter::new(latch)),
        }
    }

    /// Adds entry `NAME.npy` holding the encoded array `npy`.
    pub fn add(&mut self, name: &str, npy: &[u8]) -> Result<()> {
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .compression_level(Some(1))
            .large_file(npy.len() as u64 >= u32::MAX as u64);
        let zip = self.zip.as_mut().ok_or_else(finished)?;
        zip.start_file(format!("{name}.npy"), opts)?;
        zip.write_all(npy).map_err(|e| Error::ZipWrite(e.into()))?;
        Ok(())
    }

    /// Writes the central directory and returns the writer.
    pub fn finish(mut self) -> Result<W> {
        let zip = self.zip.take().ok_or_else(finished)?;
        let latch = zip.finish()?;
        if latch.failed {
            return Err(Error::ZipWrite(zip::result::ZipError::Io(
                std::io::Error::other("an earlier write failed"),
            )));
        }
        Ok(latch.inner)
    }
}

/// Writes `(name, npy bytes)` entries as an `.npz` through `w`.
pub fn write_npz<W: Write + Seek>(
    w: W,
    entries: impl IntoIterator<Item = (String, Vec<u8>)>,
) -> Result<W> {
    let mut npz = NpzWriter::new(w);
    for (name, bytes) in entries {
        npz.add(&name, &bytes)?;
    }
    npz.finish()
}
