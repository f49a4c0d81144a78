//! infer's photos in at their output size ([`crate::output_size`]): a frame whose outputs
//! are its own size is decoded as [`crate::decode::read_image`] does; a larger one is shrunk
//! while it is decoded, so memory follows the output, not the photo:
//!
//! - JPEG: decoded at 1/2, 1/4 or 1/8 scale in the DCT (the `jpeg-decoder` crate's
//!   `Decoder::scale`; the `image` crate's zune-jpeg has no scaled decoding), the largest
//!   reduction that still leaves both sides at least the output's, then area-averaged to the
//!   output size;
//! - PNG (not interlaced): decoded row by row and area-averaged as the rows come, holding
//!   only the output;
//! - any other (WebP, BMP, TIFF, interlaced PNG, CMYK or 16-bit JPEG, a JPEG needing full
//!   scale): decoded whole, then area-averaged; such decodes of frames over
//!   [`planedepth::MAX_FRAME_PIXELS`] run one at a time.
//!
//! The EXIF orientation is applied to the shrunk frame.

use std::path::Path;
use std::sync::Mutex;

use anyhow::{bail, Context, Result};
use image::metadata::Orientation;
use image::ImageDecoder;
use planedepth::Image;

use crate::output_size::{output_size, OutputSize, MAX_PHOTO_PIXELS};
use crate::resample::{to_rgb, AreaResize};

/// Held by a whole decode of a frame over [`planedepth::MAX_FRAME_PIXELS`].
static WHOLE_DECODE: Mutex<()> = Mutex::new(());

const CORRUPT: &str = "is not a valid image (truncated or corrupt data)";

/// Whether `o` swaps width and height.
fn swaps(o: Orientation) -> bool {
    use Orientation::*;
    matches!(o, Rotate90 | Rotate270 | Rotate90FlipH | Rotate270FlipH)
}

/// A decoded frame at its output size.
pub struct Photo {
    /// The frame, upright, at its output size.
    pub image: Image,
    /// The frame's own size, upright (what the camera's intrinsics refer to).
    pub full: (usize, usize),
    /// The file's raw EXIF block, when it has one ([`crate::exif::focal`]).
    pub exif: Option<Vec<u8>>,
}

/// Reads image file `path` for infer: checked on its header (at most
/// [`MAX_PHOTO_PIXELS`], the aspect limit), decoded upright at the size
/// [`output_size`] gives for `choice` (`network`: the model's input size).
pub fn read_photo(
    path: &Path,
    choice: Option<OutputSize>,
    network: (usize, usize),
) -> Result<Photo> {
    let (bytes, format, (w, h)) = crate::decode::read_header(path)?;
    let (w, h) = (w as usize, h as usize);
    if w as u64 * h as u64 <= planedepth::MAX_FRAME_PIXELS {
        planedepth::check_size(w, h).map_err(|e| anyhow::anyhow!("{e}"))?;
    } else if w.max(h) as u64 > planedepth::MAX_ASPECT_RATIO * w.min(h) as u64 {
        let e = planedepth::FrameProblem::TooElongated {
            width: w,
            height: h,
            limit: planedepth::MAX_ASPECT_RATIO,
        };
        bail!("{e}");
    }
    if w as u64 * h as u64 > MAX_PHOTO_PIXELS {
        output_size((w, h), choice, network)?; // the error
    }
    let mut reader = image::ImageReader::new(std::io::Cursor::new(&bytes)).with_guessed_format()?;
    // The default 512 MiB allocation limit would refuse a whole decode of a 200 MP photo
    // (600 MB as RGB8); the header checks above bound it.
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(MAX_PHOTO_PIXELS * 8);
    reader.limits(limits);
    let mut decoder = reader.into_decoder().context(CORRUPT)?;
    let orientation = decoder.orientation().unwrap_or(Orientation::NoTransforms);
    let exif = decoder.exif_metadata().ok().flatten();
    let upright = if swaps(orientation) { (h, w) } else { (w, h) };
    let out = output_size(upright, choice, network)?;
    if out == upright {
        drop(decoder);
        let (image, exif) = crate::decode::decode_checked_exif(&bytes)?;
        return Ok(Photo {
            image,
            full: upright,
            exif,
        });
    }
    // The output size before the orientation is applied.
    let target = if swaps(orientation) {
        (out.1, out.0)
    } else {
        out
    };
    let shrunk = match format {
        image::ImageFormat::Jpeg => jpeg_scaled(&bytes, (w, h), target)?,
        image::ImageFormat::Png => png_rows(&bytes, (w, h), target)?,
        _ => None,
    };
    let rgb = match shrunk {
        Some(rgb) => rgb,
        None => whole(decoder, (w, h), target)?,
    };
    let img = image::RgbImage::from_raw(target.0 as u32, target.1 as u32, rgb)
        .context("internal: the shrunk frame has the wrong size")?;
    let mut img = image::DynamicImage::ImageRgb8(img);
    img.apply_orientation(orientation);
    let rgb = img.into_rgb8();
    Ok(Photo {
        image: Image {
            width: rgb.width() as usize,
            height: rgb.height() as usize,
            rgb: rgb.into_raw(),
        },
        full: upright,
        exif,
    })
}

/// Area-averages the rows of an RGB8 buffer of `src` pixels to `dst`.
fn shrink(rgb: &[u8], src: (usize, usize), dst: (usize, usize)) -> Result<Vec<u8>> {
    let mut r = AreaResize::new(src, dst);
    for row in rgb.chunks_exact(3 * src.0) {
        r.push(row);
    }
    r.finish().context(CORRUPT)
}

/// The JPEG decoded at the smallest DCT scale (1/8, 1/4, 1/2) that keeps both sides at
/// least `target`'s, then shrunk; `None` when no reduction is possible or the colour type
/// is not grey or RGB (the whole decode handles those).
fn jpeg_scaled(
    bytes: &[u8],
    (w, h): (usize, usize),
    target: (usize, usize),
) -> Result<Option<Vec<u8>>> {
    let Some(d) = [8usize, 4, 2]
        .into_iter()
        .find(|d| w.div_ceil(*d) >= target.0 && h.div_ceil(*d) >= target.1)
    else {
        return Ok(None);
    };
    let mut dec = jpeg_decoder::Decoder::new(std::io::Cursor::new(bytes));
    dec.read_info().context(CORRUPT)?;
    let format = dec.info().map(|i| i.pixel_format);
    let channels = match format {
        Some(jpeg_decoder::PixelFormat::L8) => 1,
        Some(jpeg_decoder::PixelFormat::RGB24) => 3,
        _ => return Ok(None),
    };
    let (sw, sh) = dec
        .scale(w.div_ceil(d) as u16, h.div_ceil(d) as u16)
        .context(CORRUPT)?;
    let px = dec.decode().context(CORRUPT)?;
    let (sw, sh) = (sw as usize, sh as usize);
    if px.len() != channels * sw * sh {
        bail!(
            "{CORRUPT}: the scaled decode has {} bytes for {sw}x{sh}",
            px.len()
        );
    }
    let rgb = if channels == 3 {
        px
    } else {
        px.iter().flat_map(|&g| [g; 3]).collect()
    };
    Ok(Some(shrink(&rgb, (sw, sh), target)?))
}

/// The PNG decoded row by row into the shrink; `None` for an interlaced PNG.
fn png_rows(
    bytes: &[u8],
    (w, h): (usize, usize),
    target: (usize, usize),
) -> Result<Option<Vec<u8>>> {
    let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
    dec.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = dec.read_info().context(CORRUPT)?;
    if reader.info().interlaced {
        return Ok(None);
    }
    let channels = reader.output_color_type().0.samples();
    let mut r = AreaResize::new((w, h), target);
    let mut scratch = Vec::new();
    while let Some(row) = reader.next_row().context(CORRUPT)? {
        r.push(to_rgb(row.data(), channels, &mut scratch));
    }
    Ok(Some(r.finish().context(CORRUPT)?))
}

/// The whole frame decoded (one such decode at a time for frames over
/// [`planedepth::MAX_FRAME_PIXELS`]), then shrunk.
fn whole(
    decoder: impl ImageDecoder,
    (w, h): (usize, usize),
    target: (usize, usize),
) -> Result<Vec<u8>> {
    let big = w as u64 * h as u64 > planedepth::MAX_FRAME_PIXELS;
    let _one = big.then(|| WHOLE_DECODE.lock().unwrap_or_else(|e| e.into_inner()));
    let img = image::DynamicImage::from_decoder(decoder).context(CORRUPT)?;
    let rgb = img.into_rgb8();
    shrink(rgb.as_raw(), (w, h), target)
}
