//! Reading one image's ground truth and prediction for `planedepth eval`, with as little
//! I/O as possible: a float32 `.npy` in a directory is read only at the rows the evaluation
//! uses (the Eigen crop's rows of the GT; the rows its bilinear taps touch in the
//! prediction), straight into a reused buffer, and its values are read in place from the
//! bytes. Other arrays (float64, `.npz` entries) are read whole and decoded. The checks and
//! error messages are those of reading the whole file.

use std::fs;
use std::os::unix::fs::FileExt;
use std::path::Path;

use anyhow::{Context, Result};
use planedepth_io::image::shape_2d;
use planedepth_io::le::LeF32Rows;
use planedepth_io::npy;
use planedepth_io::store::ArrayReader;

/// Bytes read first to find the header (numpy writes 64- or 128-byte headers).
const PREFIX: usize = 4096;

/// One side's reader and buffers, reused across images.
pub struct Side {
    reader: ArrayReader,
    bytes: Vec<u8>,
    prefix: Vec<u8>,
    data: Vec<f32>,
    /// What names this array in errors (the file, or `archive[key]`).
    pub what: String,
}

/// The values of a loaded array: a window of rows of little-endian bytes, or decoded.
pub enum Values<'a> {
    /// Rows read in place ([`LeF32Rows`]).
    Rows(LeF32Rows<'a>),
    /// Decoded (rounded to f32).
    Decoded(&'a [f32]),
}

/// A loaded array's `(height, width)` and, for a row window, its rows `[r0, r1)`.
pub type Loaded = (usize, usize, Option<(usize, usize)>);

/// Reads `len` bytes at `offset` of `f` into `buf` (resized; only growth zero-fills, so a
/// buffer reused for same-sized reads costs no memset).
fn read_at(f: &fs::File, offset: u64, len: usize, buf: &mut Vec<u8>) -> std::io::Result<()> {
    buf.resize(len, 0);
    f.read_exact_at(buf, offset)
}

impl Side {
    /// A side reading from `reader`.
    pub fn new(reader: ArrayReader) -> Self {
        Side {
            reader,
            bytes: Vec::new(),
            prefix: Vec::new(),
            data: Vec::new(),
            what: String::new(),
        }
    }

    /// Loads array `name`; `rows(h, w)` gives the half-open row range the caller will read
    /// (the others may be skipped). Returns `(height, width)` after squeezing leading
    /// singleton dimensions; `label` names the array in shape errors.
    pub fn load(
        &mut self,
        name: &str,
        label: &str,
        rows: impl Fn(usize, usize) -> (usize, usize),
    ) -> Result<Loaded> {
        if let ArrayReader::Dir(d) = &self.reader {
            let p = d.join(format!("{name}.npy"));
            self.what = p.display().to_string();
            if let Some(loaded) = self.load_rows(&p, label, &rows)? {
                return Ok(loaded);
            }
        }
        self.what = self.reader.read_bytes(name, &mut self.bytes)?;
        let shape = npy::decode_f32_into(&self.bytes, &self.what, &mut self.data)?;
        let (w, h) = shape_2d(&shape, label)?;
        Ok((h, w, None))
    }

    /// The window path of [`Side::load`]; `None` when the file is not float32 (or its header
    /// is unusually long), so the caller reads and decodes it whole.
    fn load_rows(
        &mut self,
        p: &Path,
        label: &str,
        rows: &impl Fn(usize, usize) -> (usize, usize),
    ) -> Result<Option<Loaded>> {
        let what = &self.what;
        let (f, len) = planedepth_io::regular::open(p, planedepth_io::regular::MAX_ARRAY_BYTES)?;
        let len = len as usize;
        read_at(&f, 0, len.min(PREFIX), &mut self.prefix)
            .with_context(|| format!("cannot read {what}"))?;
        let layout = match npy::parse_layout(&self.prefix, what) {
            Ok(l) => l,
            // Fortran order is decoded whole (and reordered) by the caller.
            Err(planedepth_io::Error::FortranOrder { .. }) => return Ok(None),
            Err(_) if len > PREFIX => return Ok(None),
            Err(e) => return Err(e.into()),
        };
        if layout.descr != "<f4" {
            return Ok(None);
        }
        npy::check_data_len(&layout, 4, len, what)?;
        let (w, h) = shape_2d(&layout.shape, label)?;
        let (r0, r1) = rows(h, w);
        let (r0, r1) = (r0.min(h), r1.min(h).max(r0.min(h)));
        let offset = layout.data_offset + 4 * r0 * w;
        read_at(&f, offset as u64, 4 * (r1 - r0) * w, &mut self.bytes)
            .with_context(|| format!("cannot read {what}"))?;
        Ok(Some((h, w, Some((r0, r1)))))
    }

    /// The values loaded by the last [`Side::load`] (which returned `window` and the size).
    pub fn values(&self, (h, w): (usize, usize), window: Option<(usize, usize)>) -> Values<'_> {
        match window {
            Some((r0, _)) => Values::Rows(LeF32Rows {
                bytes: &self.bytes,
                first: r0 * w,
                count: h * w,
            }),
            None => Values::Decoded(&self.data),
        }
    }

    /// The whole decoded array of the last load (`h` rows), reading the file again if the
    /// window did not hold every row.
    pub fn decoded(
        &mut self,
        name: &str,
        h: usize,
        window: Option<(usize, usize)>,
    ) -> Result<&[f32]> {
        match window {
            Some((0, r1)) if r1 == h => {
                self.data.clear();
                self.data.extend(
                    self.bytes
                        .chunks_exact(4)
                        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
                );
            }
            Some(_) => {
                self.what = self.reader.read_bytes(name, &mut self.bytes)?;
                npy::decode_f32_into(&self.bytes, &self.what, &mut self.data)?;
            }
            None => {}
        }
        Ok(&self.data)
    }
}
