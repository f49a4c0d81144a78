//! PNG files: 16-bit grayscale KITTI depth (`value / scale` metres, 0 = invalid), 8-bit
//! grayscale ground masks (non-zero = ground), and the 2-D shape rules shared with `.npy`
//! arrays. Every size in this crate is given as width, then height.

use crate::npy::NpyArray;
use crate::{Error, Result};

/// A row-major 2-D image: `width · height` values.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid<T> {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// The values, row by row.
    pub data: Vec<T>,
}

/// `(width, height)` of a 2-D array shape `(H, W)`, squeezing leading singleton dimensions
/// (`[1, H, W]` → `[H, W]`); other shapes are a shape-mismatch error naming `what`.
pub fn shape_2d(shape: &[usize], what: &str) -> Result<(usize, usize)> {
    let mut s = shape;
    while s.len() > 2 && s[0] == 1 {
        s = &s[1..];
    }
    match *s {
        [h, w] if h > 0 && w > 0 => Ok((w, h)),
        _ => Err(Error::Not2d {
            what: what.to_string(),
            shape: shape.to_vec(),
        }),
    }
}

/// A decoded array as a 2-D [`Grid`] (see [`shape_2d`]).
pub fn as_2d(a: NpyArray, what: &str) -> Result<Grid<f32>> {
    let (width, height) = shape_2d(&a.shape, what)?;
    Ok(Grid {
        width,
        height,
        data: a.data,
    })
}

/// Decodes PNG bytes (with the `image` crate's default memory limits); an error names `what`.
pub fn decode_png(bytes: &[u8], what: &str) -> Result<image::DynamicImage> {
    let mut reader =
        image::ImageReader::with_format(std::io::Cursor::new(bytes), image::ImageFormat::Png);
    reader.limits(image::Limits::default());
    reader.decode().map_err(|source| Error::Png {
        what: what.to_string(),
        source,
    })
}

fn pixel_format(what: &str, expected: &'static str, img: &image::DynamicImage) -> Error {
    Error::PixelFormat {
        what: what.to_string(),
        expected,
        found: color_words(img.color()),
    }
}

/// A pixel format in words: `8-bit RGB`, `16-bit grey with alpha`, …
fn color_words(c: image::ColorType) -> String {
    use image::ColorType as C;
    let (bits, kind) = match c {
        C::L8 => ("8-bit", "grey"),
        C::La8 => ("8-bit", "grey with alpha"),
        C::Rgb8 => ("8-bit", "RGB"),
        C::Rgba8 => ("8-bit", "RGBA"),
        C::L16 => ("16-bit", "grey"),
        C::La16 => ("16-bit", "grey with alpha"),
        C::Rgb16 => ("16-bit", "RGB"),
        C::Rgba16 => ("16-bit", "RGBA"),
        C::Rgb32F => ("32-bit float", "RGB"),
        C::Rgba32F => ("32-bit float", "RGBA"),
        _ => return format!("a {}-channel format", c.channel_count()),
    };
    format!("{bits} {kind}")
}

/// Decodes a 16-bit grayscale PNG (KITTI depth annotations); any other pixel format is an
/// error naming `what`.
pub fn decode_png16(bytes: &[u8], what: &str) -> Result<Grid<u16>> {
    let img = decode_png(bytes, what)?;
    let (width, height) = (img.width() as usize, img.height() as usize);
    match img {
        image::DynamicImage::ImageLuma16(buf) => Ok(Grid {
            width,
            height,
            data: buf.into_raw(),
        }),
        other => Err(pixel_format(what, "a 16-bit grayscale PNG", &other)),
    }
}

/// Decodes an 8-bit grayscale PNG ground mask (non-zero = ground); any other pixel format is
/// an error naming `what`.
pub fn decode_mask_png(bytes: &[u8], what: &str) -> Result<Grid<bool>> {
    let img = decode_png(bytes, what)?;
    let (width, height) = (img.width() as usize, img.height() as usize);
    match img {
        image::DynamicImage::ImageLuma8(buf) => Ok(Grid {
            width,
            height,
            data: buf.into_raw().iter().map(|&v| v != 0).collect(),
        }),
        other => Err(pixel_format(
            what,
            "an 8-bit grayscale PNG ground mask",
            &other,
        )),
    }
}

/// Decodes a 2-D `.npy` ground mask (bool, uint8, float32 or float64; see
/// [`crate::npy::decode_mask`]).
pub fn decode_mask_npy(bytes: &[u8], what: &str) -> Result<Grid<bool>> {
    let (shape, data) = crate::npy::decode_mask(bytes, what)?;
    let (width, height) = shape_2d(&shape, what)?;
    Ok(Grid {
        width,
        height,
        data,
    })
}

/// Encodes a 16-bit grayscale PNG (used by tests and fixtures).
pub fn encode_png16(values: &[u16], width: usize, height: usize) -> Result<Vec<u8>> {
    let size_err = || Error::BufferSize {
        len: values.len(),
        unit: "values",
        width,
        height,
        kind: "PNG",
    };
    let (w, h) = (
        u32::try_from(width).map_err(|_| size_err())?,
        u32::try_from(height).map_err(|_| size_err())?,
    );
    let buf = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(w, h, values.to_vec())
        .ok_or_else(size_err)?;
    let mut out = std::io::Cursor::new(Vec::new());
    buf.write_to(&mut out, image::ImageFormat::Png)
        .map_err(Error::PngEncode)?;
    Ok(out.into_inner())
}
