//! PNG encoding of the generator's arrays (`kitti_writer.write_png`): noisy RGB images,
//! 16-bit depth (KITTI improved GT, metres x 256) and 8-bit masks / class ids.
//!
//! Encoded by the `png` crate in one IDAT stream. `level` keeps the meaning of the
//! generator's `--png-level`: 0 stores the data uncompressed (no filter), 1 is fdeflate's
//! ultra-fast coder, 2..=9 zlib-style deflate at that level (flate2 / miniz_oxide).
//! Single-channel maps (mostly flat) are never stored: they use level max(level, 1).

use numpy::{PyArray2, PyArray3, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::arrays::value_error;

/// The scanline filter at `level` >= 1: Paeth on every row. Measured on a generated frame
/// with fdeflate (docs/synth.md "Speed"), it gives the smallest noisy RGB images and depth
/// maps of the five fixed filters at about the speed of Sub/Up; per-row adaptive selection
/// is 0.6% smaller on RGB and 15% slower.
const FILTER: png::Filter = png::Filter::Paeth;

/// Pixel layout of an array to encode.
#[derive(Clone, Copy)]
enum Kind {
    Grey8,
    Grey16,
    Rgb8,
}

/// PNG bytes of `data` (row-major, big-endian samples for 16 bit), `w` x `h` pixels.
fn encode(
    data: &[u8],
    w: u32,
    h: u32,
    kind: Kind,
    level: u8,
    filter: png::Filter,
) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::with_capacity(data.len() / 2 + 1024);
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        let (colour, depth) = match kind {
            Kind::Grey8 => (png::ColorType::Grayscale, png::BitDepth::Eight),
            Kind::Grey16 => (png::ColorType::Grayscale, png::BitDepth::Sixteen),
            Kind::Rgb8 => (png::ColorType::Rgb, png::BitDepth::Eight),
        };
        enc.set_color(colour);
        enc.set_depth(depth);
        let level = match kind {
            Kind::Rgb8 => level,
            _ => level.max(1),
        };
        let (deflate, filter) = match level {
            0 => (
                png::DeflateCompression::NoCompression,
                png::Filter::NoFilter,
            ),
            1 => (png::DeflateCompression::FdeflateUltraFast, filter),
            n => (png::DeflateCompression::Level(n), filter),
        };
        enc.set_deflate_compression(deflate);
        enc.set_filter(filter);
        let mut writer = enc.write_header()?;
        writer.write_image_data(data)?;
        writer.finish()?;
    }
    Ok(out)
}

fn parse_filter(name: Option<&str>, default: png::Filter) -> PyResult<png::Filter> {
    Ok(match name {
        None => default,
        Some("none") => png::Filter::NoFilter,
        Some("sub") => png::Filter::Sub,
        Some("up") => png::Filter::Up,
        Some("avg") => png::Filter::Avg,
        Some("paeth") => png::Filter::Paeth,
        Some("adaptive") => png::Filter::Adaptive,
        Some(other) => {
            return Err(value_error(format!(
                "encode_png: unknown filter {other:?} (none, sub, up, avg, paeth, adaptive)"
            )))
        }
    })
}

/// encode_png(array, level=1, filter=None) -> bytes: the PNG file of a uint8 (H, W) grey,
/// uint16 (H, W) grey (written big-endian, as PNG stores 16-bit samples) or uint8 (H, W, 3)
/// RGB C-contiguous array. `level` 0..=9 as the generator's `--png-level` (0 stored, 1
/// fdeflate ultra-fast, 2..=9 deflate); `filter` overrides the scanline filter (none, sub,
/// up, avg, paeth, adaptive; default paeth). TypeError for another dtype
/// or number of dimensions, ValueError for a bad shape, level, filter or a non-contiguous
/// array. The GIL is released while encoding.
#[pyfunction]
#[pyo3(signature = (array, level = 1, filter = None))]
pub fn encode_png<'py>(
    py: Python<'py>,
    array: &Bound<'py, PyAny>,
    level: u8,
    filter: Option<&str>,
) -> PyResult<Bound<'py, PyBytes>> {
    if level > 9 {
        return Err(value_error(format!(
            "encode_png: level must be 0..=9, got {level}"
        )));
    }
    let contiguous = |ok: bool| -> PyResult<()> {
        if ok {
            Ok(())
        } else {
            Err(value_error("encode_png: array must be C-contiguous"))
        }
    };
    let dims = |shape: &[usize]| -> PyResult<(u32, u32)> {
        let h = u32::try_from(shape[0]).ok().filter(|&v| v > 0);
        let w = u32::try_from(shape[1]).ok().filter(|&v| v > 0);
        match (w, h) {
            (Some(w), Some(h)) => Ok((w, h)),
            _ => Err(value_error(format!(
                "encode_png: array has shape ({}, {}), expected a non-empty image",
                shape[0], shape[1]
            ))),
        }
    };
    let (bytes, w, h, kind): (Vec<u8>, u32, u32, Kind) = if let Ok(a) = array.cast::<PyArray2<u8>>()
    {
        let a = a.readonly();
        contiguous(a.is_c_contiguous())?;
        let (w, h) = dims(a.shape())?;
        (a.as_slice()?.to_vec(), w, h, Kind::Grey8)
    } else if let Ok(a) = array.cast::<PyArray2<u16>>() {
        let a = a.readonly();
        contiguous(a.is_c_contiguous())?;
        let (w, h) = dims(a.shape())?;
        let be = a.as_slice()?.iter().flat_map(|v| v.to_be_bytes()).collect();
        (be, w, h, Kind::Grey16)
    } else if let Ok(a) = array.cast::<PyArray3<u8>>() {
        let a = a.readonly();
        let shape = a.shape();
        if shape[2] != 3 {
            return Err(value_error(format!(
                "encode_png: uint8 array has shape ({}, {}, {}), expected (H, W) or (H, W, 3)",
                shape[0], shape[1], shape[2]
            )));
        }
        contiguous(a.is_c_contiguous())?;
        let (w, h) = dims(shape)?;
        (a.as_slice()?.to_vec(), w, h, Kind::Rgb8)
    } else {
        let desc = |attr: &str| -> String {
            array
                .getattr(attr)
                .and_then(|v| v.str().map(|s| s.to_string()))
                .unwrap_or_else(|_| "?".into())
        };
        let ty = array.get_type().name().map(|s| s.to_string());
        return Err(PyTypeError::new_err(format!(
            "encode_png: expected a uint8 (H, W), uint16 (H, W) or uint8 (H, W, 3) numpy \
                 array (native byte order), got {} dtype {} shape {}",
            ty.unwrap_or_else(|_| "?".into()),
            desc("dtype"),
            desc("shape")
        )));
    };
    let filter = parse_filter(filter, FILTER)?;
    let png = py
        .detach(|| encode(&bytes, w, h, kind, level, filter))
        .map_err(|e| value_error(format!("encode_png: {e}")))?;
    Ok(PyBytes::new(py, &png))
}
