//! NumPy `.npy` arrays as bytes: the exchange format of `export-gt`, `eval` and `infer`
//! (monodepth2's `export_gt_depth.py` and PlaneDepth's `evaluate_depth_HR.py` store their
//! ground truth and predictions with `np.save`/`np.savez`).
//!
//! Writing produces format version 1.0, little-endian `'<f4'`, C order, with the header padded
//! to a multiple of 64 bytes as `numpy.lib.format` does. Reading accepts versions 1.0, 2.0 and
//! 3.0 with `'<f4'` or `'<f8'` (converted to `f32`) in C order; anything else is an error
//! naming `what`.

use crate::{Error, Result};

/// The magic string that starts every `.npy` file.
pub const MAGIC: &[u8; 6] = b"\x93NUMPY";

/// A decoded array: its shape and its values in C (row-major) order.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Dimensions, outermost first (`[]` for a 0-d scalar array).
    pub shape: Vec<usize>,
    /// `shape.iter().product()` values in C order.
    pub data: Vec<f32>,
}

impl NpyArray {
    /// Number of elements implied by the shape.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True when the array holds no elements.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

fn element_count(shape: &[usize]) -> Option<usize> {
    shape.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d))
}

/// Encodes `data` with shape `shape` as an NPY v1.0 file (`'<f4'`, C order), the bytes
/// `np.save` would write for a float32 array.
pub fn encode_f32(shape: &[usize], data: &[f32]) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    encode_f32_into(shape, data, &mut out)?;
    Ok(out)
}

/// The header bytes (magic, version 1.0, length, padded dict) that [`encode_f32`] writes
/// before the data of a `'<f4'` C-order array of shape `shape`; with `n` values the file is
/// this header followed by `4·n` little-endian data bytes.
pub fn f32_header(shape: &[usize]) -> Result<Vec<u8>> {
    let dims = match shape.len() {
        0 => String::new(),
        1 => format!("{},", shape[0]),
        _ => shape
            .iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join(", "),
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({dims}), }}");
    // magic(6) + version(2) + header_len(2) + header + '\n' must be a multiple of 64.
    let unpadded = 10 + header.len() + 1;
    let pad = (64 - unpadded % 64) % 64;
    header.extend(std::iter::repeat_n(' ', pad));
    header.push('\n');
    let header_len = u16::try_from(header.len()).map_err(|_| Error::HeaderTooLong {
        shape: shape.to_vec(),
    })?;
    let mut out = Vec::with_capacity(10 + header.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&header_len.to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    Ok(out)
}

/// [`encode_f32`] into a caller-owned buffer (cleared first), so batch writers can reuse
/// one allocation per thread.
pub fn encode_f32_into(shape: &[usize], data: &[f32], out: &mut Vec<u8>) -> Result<()> {
    let n = element_count(shape);
    if n != Some(data.len()) {
        return Err(Error::EncodeLength {
            shape: shape.to_vec(),
            needed: n,
            given: data.len(),
        });
    }
    let header = f32_header(shape)?;
    let start = header.len();
    out.clear();
    out.reserve(start + 4 * data.len());
    out.extend_from_slice(&header);
    out.resize(start + 4 * data.len(), 0);
    for (chunk, v) in out[start..].chunks_exact_mut(4).zip(data) {
        chunk.copy_from_slice(&v.to_le_bytes());
    }
    Ok(())
}

/// The three header fields this module understands.
struct Header {
    descr: String,
    fortran_order: bool,
    shape: Vec<usize>,
}

/// A tiny parser for the Python dict literal of an NPY header.
struct Lit<'a> {
    s: &'a [u8],
    i: usize,
}

impl<'a> Lit<'a> {
    fn ws(&mut self) {
        while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }

    fn eat(&mut self, c: u8) -> bool {
        self.ws();
        if self.s.get(self.i) == Some(&c) {
            self.i += 1;
            true
        } else {
            false
        }
    }

    fn string(&mut self) -> Option<String> {
        self.ws();
        let q = *self.s.get(self.i)?;
        if q != b'\'' && q != b'"' {
            return None;
        }
        let start = self.i + 1;
        let len = self.s.get(start..)?.iter().position(|&c| c == q)?;
        self.i = start + len + 1;
        String::from_utf8(self.s[start..start + len].to_vec()).ok()
    }

    fn word(&mut self) -> &'a [u8] {
        self.ws();
        let start = self.i;
        while self.i < self.s.len() && (self.s[self.i].is_ascii_alphanumeric()) {
            self.i += 1;
        }
        &self.s[start..self.i]
    }

    fn shape(&mut self) -> Option<Vec<usize>> {
        if !self.eat(b'(') {
            return None;
        }
        let mut dims = Vec::new();
        loop {
            if self.eat(b')') {
                return Some(dims);
            }
            let w = self.word();
            let w = w.strip_suffix(b"L").unwrap_or(w);
            let d: usize = std::str::from_utf8(w).ok()?.parse().ok()?;
            dims.push(d);
            if !self.eat(b',') {
                return self.eat(b')').then_some(dims);
            }
        }
    }
}

fn parse_header(text: &[u8], what: &str) -> Result<Header> {
    let bad = |m: &str| Error::NpyHeader {
        what: what.to_string(),
        problem: m.to_string(),
    };
    let mut p = Lit { s: text, i: 0 };
    if !p.eat(b'{') {
        return Err(bad("expected '{'"));
    }
    let (mut descr, mut fortran, mut shape) = (None, None, None);
    loop {
        if p.eat(b'}') {
            break;
        }
        let key = p.string().ok_or_else(|| bad("expected a quoted key"))?;
        if !p.eat(b':') {
            return Err(bad("expected ':'"));
        }
        match key.as_str() {
            "descr" => descr = Some(p.string().ok_or_else(|| bad("descr is not a string"))?),
            "fortran_order" => {
                fortran = Some(match p.word() {
                    b"True" => true,
                    b"False" => false,
                    _ => return Err(bad("fortran_order is not True/False")),
                })
            }
            "shape" => {
                shape = Some(
                    p.shape()
                        .ok_or_else(|| bad("shape is not a tuple of ints"))?,
                )
            }
            other => return Err(bad(&format!("unexpected key '{other}'"))),
        }
        if !p.eat(b',') {
            if p.eat(b'}') {
                break;
            }
            return Err(bad("expected ',' or '}'"));
        }
    }
    Ok(Header {
        descr: descr.ok_or_else(|| bad("missing 'descr'"))?,
        fortran_order: fortran.ok_or_else(|| bad("missing 'fortran_order'"))?,
        shape: shape.ok_or_else(|| bad("missing 'shape'"))?,
    })
}

/// Decodes an `.npy` file holding a little-endian float32 (`'<f4'`) or float64 (`'<f8'`)
/// array in C order; float64 values are rounded to `f32`. Errors name `what` (typically the
/// file name or the `.npz` key) and say what is wrong: bad magic, unsupported version,
/// dtype or order, malformed header, or a data size that does not match the shape.
pub fn decode_f32(bytes: &[u8], what: &str) -> Result<NpyArray> {
    let mut data = Vec::new();
    let shape = decode_f32_into(bytes, what, &mut data)?;
    Ok(NpyArray { shape, data })
}

/// The header of an `.npy` file and where its data starts: parsed from a prefix of the
/// file (at least the magic, version, length and header), so that readers can seek to the
/// rows they need instead of reading the whole file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NpyLayout {
    /// The dtype string (`descr`), e.g. `<f4`.
    pub descr: String,
    /// The array shape (in-place readers reject Fortran order, see [`parse_layout`]).
    pub shape: Vec<usize>,
    /// Byte offset of the first data value.
    pub data_offset: usize,
}

/// Parses the header of an `.npy` file from `prefix` (the first bytes of the file, at least
/// up to the end of the header). Rejects a bad magic, unsupported versions, malformed headers
/// and Fortran order, naming `what`; does not check the dtype or the data size.
pub fn parse_layout(prefix: &[u8], what: &str) -> Result<NpyLayout> {
    let (layout, fortran_order) = parse_layout_any_order(prefix, what)?;
    if fortran_order {
        return Err(Error::FortranOrder {
            what: what.to_string(),
        });
    }
    Ok(layout)
}

/// [`parse_layout`] that also accepts Fortran order: the layout and whether the data is in
/// Fortran (column-major) order.
pub fn parse_layout_any_order(prefix: &[u8], what: &str) -> Result<(NpyLayout, bool)> {
    let bytes = prefix;
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err(Error::NpyMagic {
            what: what.to_string(),
        });
    }
    let (major, minor) = (bytes[6], bytes[7]);
    let truncated = || Error::NpyTruncated {
        what: what.to_string(),
    };
    let (header_len, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10usize),
        2 | 3 => {
            let b = bytes.get(8..12).ok_or_else(truncated)?;
            (u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize, 12)
        }
        _ => {
            return Err(Error::NpyVersion {
                what: what.to_string(),
                major,
                minor,
            })
        }
    };
    let end = start
        .checked_add(header_len)
        .filter(|&e| e <= bytes.len())
        .ok_or_else(truncated)?;
    let header = parse_header(&bytes[start..end], what)?;
    let layout = NpyLayout {
        descr: header.descr,
        shape: header.shape,
        data_offset: end,
    };
    Ok((layout, header.fortran_order))
}

/// Reorders `data` of `shape` from Fortran (column-major) to C (row-major) order.
pub fn fortran_to_c<T: Copy>(data: &[T], shape: &[usize]) -> Vec<T> {
    let n = data.len();
    // Fortran strides: the first axis varies fastest.
    let mut strides = vec![1usize; shape.len()];
    for k in 1..shape.len() {
        strides[k] = strides[k - 1] * shape[k - 1];
    }
    let mut out = Vec::with_capacity(n);
    let mut index = vec![0usize; shape.len()];
    for _ in 0..n {
        let offset: usize = index.iter().zip(&strides).map(|(i, s)| i * s).sum();
        if let Some(&v) = data.get(offset) {
            out.push(v);
        }
        // Next C-order multi-index: the last axis varies fastest.
        for k in (0..shape.len()).rev() {
            index[k] += 1;
            if index[k] < shape[k] {
                break;
            }
            index[k] = 0;
        }
    }
    out
}

/// Checks that a file of `file_len` bytes with layout `l` holds exactly the data its shape
/// needs at `itemsize` bytes per value; returns the number of values.
pub fn check_data_len(
    l: &NpyLayout,
    itemsize: usize,
    file_len: usize,
    what: &str,
) -> Result<usize> {
    let n = element_count(&l.shape).ok_or_else(|| Error::ShapeTooLarge {
        what: what.to_string(),
        shape: l.shape.clone(),
    })?;
    let body = file_len.saturating_sub(l.data_offset);
    if n.checked_mul(itemsize) != Some(body) {
        return Err(Error::DataLength {
            what: what.to_string(),
            shape: l.shape.clone(),
            needed: n.saturating_mul(itemsize),
            found: body,
        });
    }
    Ok(n)
}

/// The item size of a float dtype this module decodes: 4 for `'<f4'`, 8 for `'<f8'`.
pub fn float_itemsize(descr: &str, what: &str) -> Result<usize> {
    match descr {
        "<f4" => Ok(4),
        "<f8" => Ok(8),
        d => Err(Error::Dtype {
            what: what.to_string(),
            role: "",
            descr: d.to_string(),
            expected: "'<f4' or '<f8'",
        }),
    }
}

/// Parses and checks an `.npy` file like [`decode_f32`]; returns the shape, the item size
/// (4 or 8) and the data bytes.
fn parse_f32_or_f64<'a>(
    bytes: &'a [u8],
    what: &str,
) -> Result<(Vec<usize>, usize, &'a [u8], bool)> {
    let (l, fortran) = parse_layout_any_order(bytes, what)?;
    let itemsize = float_itemsize(&l.descr, what)?;
    check_data_len(&l, itemsize, bytes.len(), what)?;
    Ok((l.shape, itemsize, &bytes[l.data_offset..], fortran))
}

/// Decodes a 2-D-or-more `.npy` mask: dtype bool (`'|b1'`), uint8 (`'|u1'`), float32 or
/// float64; a pixel is set when its value is `> 0.5` (for bool and uint8: non-zero; NaN is
/// not set). Returns the shape and the values in C order; errors name `what`.
pub fn decode_mask(bytes: &[u8], what: &str) -> Result<(Vec<usize>, Vec<bool>)> {
    let l = parse_layout(bytes, what)?;
    let itemsize = match l.descr.as_str() {
        "|b1" | "<b1" | "b1" | "|u1" | "<u1" | "u1" => 1,
        "<f4" => 4,
        "<f8" => 8,
        d => {
            return Err(Error::Dtype {
                what: what.to_string(),
                role: "mask ",
                descr: d.to_string(),
                expected: "bool, uint8, float32 or float64",
            })
        }
    };
    check_data_len(&l, itemsize, bytes.len(), what)?;
    let body = &bytes[l.data_offset..];
    let data = match itemsize {
        1 => body.iter().map(|&b| b != 0).collect(),
        4 => body
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]) > 0.5)
            .collect(),
        _ => body
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) > 0.5)
            .collect(),
    };
    Ok((l.shape, data))
}

/// The shape and raw little-endian data bytes of a float32 (`'<f4'`) `.npy` file, checked
/// like [`decode_f32`] but not decoded (readers can pick values with `f32::from_le_bytes`);
/// `None` for a valid float64 file, which needs [`decode_f32_into`].
pub fn f32_le_body<'a>(bytes: &'a [u8], what: &str) -> Result<Option<(Vec<usize>, &'a [u8])>> {
    let (shape, itemsize, body, fortran) = parse_f32_or_f64(bytes, what)?;
    if fortran {
        return Err(Error::FortranOrder {
            what: what.to_string(),
        });
    }
    Ok((itemsize == 4).then_some((shape, body)))
}

/// [`decode_f32`] into a caller-owned buffer (cleared first); returns the shape. A
/// Fortran-order array (`np.asfortranarray`, MATLAB exports) is returned in C order.
pub fn decode_f32_into(bytes: &[u8], what: &str, data: &mut Vec<f32>) -> Result<Vec<usize>> {
    let (shape, itemsize, body, fortran) = parse_f32_or_f64(bytes, what)?;
    let n = body.len() / itemsize;
    data.clear();
    data.reserve(n);
    if itemsize == 4 {
        data.extend(
            body.chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
        );
    } else {
        data.extend(
            body.chunks_exact(8).map(|c| {
                f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32
            }),
        );
    }
    if fortran {
        *data = fortran_to_c(data, &shape);
    }
    Ok(shape)
}
