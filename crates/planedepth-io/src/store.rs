//! Keyed array files shared by `export-gt`, `eval` and `infer`: a directory of `NAME.npy`
//! files or an `.npz` archive of `NAME.npy` entries (what `np.save` / `np.savez` write).

use std::collections::BTreeSet;
use std::fs;
use std::io::{BufReader, Read, Seek, Write};
use std::path::{Path, PathBuf};

use crate::npy::{decode_f32, decode_f32_into, NpyArray};
use crate::{Error, Result};

/// Largest `.npy` entry read from an `.npz` (guards against zip bombs).
const MAX_ENTRY_BYTES: u64 = 1 << 31;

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
                    let name = entry.file_name().to_string_lossy().into_owned();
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
    let f = fs::File::open(p).map_err(io_err("open", p))?;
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
                fs::File::open(&p)
                    .and_then(|mut f| f.read_to_end(bytes))
                    .map_err(io_err("read", &p))?;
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
    // The declared size comes from the archive and may be a lie (found by fuzzing: a
    // 100-byte file declaring 2 GiB), so only a modest amount is reserved up front.
    bytes.reserve(entry.size().min(RESERVE_LIMIT) as usize);
    entry
        .take(MAX_ENTRY_BYTES + 1)
        .read_to_end(bytes)
        .map_err(|source| Error::Decompress {
            what: what.to_string(),
            source,
        })?;
    if bytes.len() as u64 > MAX_ENTRY_BYTES {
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
pub struct NpzWriter<W: Write + Seek> {
    zip: zip::ZipWriter<W>,
}

impl<W: Write + Seek> NpzWriter<W> {
    /// Starts an archive on `w`.
    pub fn new(w: W) -> Self {
        NpzWriter {
            zip: zip::ZipWriter::new(w),
        }
    }

    /// Adds entry `NAME.npy` holding the encoded array `npy`.
    pub fn add(&mut self, name: &str, npy: &[u8]) -> Result<()> {
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .compression_level(Some(1))
            .large_file(npy.len() as u64 >= u32::MAX as u64);
        self.zip.start_file(format!("{name}.npy"), opts)?;
        self.zip
            .write_all(npy)
            .map_err(|e| Error::ZipWrite(e.into()))?;
        Ok(())
    }

    /// Writes the central directory and returns the writer.
    pub fn finish(self) -> Result<W> {
        Ok(self.zip.finish()?)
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
