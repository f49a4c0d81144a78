//! Array files shared by `export-gt`, `eval` and `infer`: a directory of `.npy` files or an
//! `.npz` archive (both keyed by name), and 16-bit KITTI depth PNGs.

use std::collections::BTreeSet;
use std::fs;
use std::io::{BufReader, Read, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use planedepth_core::npy::{decode_f32, decode_f32_into, NpyArray};

/// Largest `.npy` entry read from an `.npz` (guards against zip bombs).
const MAX_ENTRY_BYTES: u64 = 1 << 31;

/// Most bytes reserved ahead of decompressing an `.npz` entry.
const RESERVE_LIMIT: u64 = 64 << 20;

/// True if `path` names an `.npz` archive (by extension).
pub fn is_npz(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npz"))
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
            bail!(
                "{}: not a directory of .npy files or an .npz archive",
                path.display()
            )
        } else {
            bail!("{}: no such file or directory", path.display())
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
                let rd =
                    fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))?;
                for entry in rd {
                    let entry = entry.with_context(|| format!("cannot list {}", dir.display()))?;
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
            bail!("{}: contains no .npy arrays", self.path().display());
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
    let f = fs::File::open(p).with_context(|| format!("cannot open {}", p.display()))?;
    zip::ZipArchive::new(BufReader::new(f))
        .with_context(|| format!("{}: not a valid .npz (zip) archive", p.display()))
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
        Ok(decode_f32_into(bytes, &what, data)?)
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
                    .with_context(|| format!("cannot read {}", p.display()))?;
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

fn read_npz_entry<R: Read + std::io::Seek>(
    zip: &mut zip::ZipArchive<R>,
    name: &str,
    what: &str,
    bytes: &mut Vec<u8>,
) -> Result<()> {
    let entry = zip
        .by_name(&format!("{name}.npy"))
        .with_context(|| format!("{what}: no such entry"))?;
    bytes.clear();
    // The declared size comes from the archive and may be a lie (found by fuzzing: a
    // 100-byte file declaring 2 GiB), so only a modest amount is reserved up front.
    bytes.reserve(entry.size().min(RESERVE_LIMIT) as usize);
    entry
        .take(MAX_ENTRY_BYTES + 1)
        .read_to_end(bytes)
        .with_context(|| format!("{what}: cannot decompress"))?;
    if bytes.len() as u64 > MAX_ENTRY_BYTES {
        bail!("{what}: entry larger than {MAX_ENTRY_BYTES} bytes");
    }
    Ok(())
}

/// Decodes every `.npy` entry of in-memory `.npz` bytes (for tests and fuzzing).
pub fn decode_npz(bytes: &[u8], what: &str) -> Result<Vec<(String, NpyArray)>> {
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes))
        .with_context(|| format!("{what}: not a valid .npz (zip) archive"))?;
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
pub struct NpzWriter<W: Write + std::io::Seek> {
    zip: zip::ZipWriter<W>,
}

impl<W: Write + std::io::Seek> NpzWriter<W> {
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
        self.zip.write_all(npy)?;
        Ok(())
    }

    /// Writes the central directory and returns the writer.
    pub fn finish(self) -> Result<W> {
        Ok(self.zip.finish()?)
    }
}

/// Writes `(name, npy bytes)` entries as an `.npz` through `w`.
pub fn write_npz<W: Write + std::io::Seek>(
    w: W,
    entries: impl IntoIterator<Item = (String, Vec<u8>)>,
) -> Result<W> {
    let mut npz = NpzWriter::new(w);
    for (name, bytes) in entries {
        npz.add(&name, &bytes)?;
    }
    npz.finish()
}

/// Decodes PNG bytes (with the `image` crate's default memory limits); an error names `what`.
pub fn decode_png(bytes: &[u8], what: &str) -> Result<image::DynamicImage> {
    let mut reader =
        image::ImageReader::with_format(std::io::Cursor::new(bytes), image::ImageFormat::Png);
    reader.limits(image::Limits::default());
    reader
        .decode()
        .with_context(|| format!("{what}: cannot decode PNG"))
}

/// Decodes a 16-bit grayscale PNG (KITTI depth annotations) into `(values, width, height)`;
/// any other pixel format is an error naming `what`.
pub fn decode_png16(bytes: &[u8], what: &str) -> Result<(Vec<u16>, usize, usize)> {
    let img = decode_png(bytes, what)?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    match img {
        image::DynamicImage::ImageLuma16(buf) => Ok((buf.into_raw(), w, h)),
        other => bail!(
            "{what}: expected a 16-bit grayscale PNG, found {:?}",
            other.color()
        ),
    }
}

/// Encodes a 16-bit grayscale PNG (used by tests and fixtures).
pub fn encode_png16(values: &[u16], width: usize, height: usize) -> Result<Vec<u8>> {
    let buf = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(
        width as u32,
        height as u32,
        values.to_vec(),
    )
    .context("PNG buffer size does not match width x height")?;
    let mut out = std::io::Cursor::new(Vec::new());
    buf.write_to(&mut out, image::ImageFormat::Png)?;
    Ok(out.into_inner())
}

/// `(height, width)` of a 2-D array shape, squeezing leading singleton dimensions; other
/// shapes are a shape-mismatch error naming `what`.
pub fn shape_2d(shape: &[usize], what: &str) -> Result<(usize, usize)> {
    let mut s = shape;
    while s.len() > 2 && s[0] == 1 {
        s = &s[1..];
    }
    match *s {
        [h, w] if h > 0 && w > 0 => Ok((h, w)),
        _ => bail!("{what}: shape mismatch: expected a 2-D (H, W) array, found shape {shape:?}"),
    }
}

/// Reads a 2-D array, squeezing leading singleton dimensions (`[1, H, W]` → `[H, W]`);
/// returns `(data, width, height)`. Other shapes are a shape-mismatch error naming `what`.
pub fn as_2d(a: NpyArray, what: &str) -> Result<(Vec<f32>, usize, usize)> {
    let (h, w) = shape_2d(&a.shape, what)?;
    Ok((a.data, w, h))
}
