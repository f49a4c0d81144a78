//! Image files in: read with the bounded regular-file reader, checked on the header before
//! anything is decoded, decoded upright (EXIF orientation) to RGB8. Used by `infer` and
//! `eval --model`; errors say what is wrong with the file (the caller adds its path).

use std::path::Path;

use anyhow::{bail, Context, Result};
use planedepth::Image;

/// Image extensions picked up when walking directories and globs (case-insensitive), and
/// tried for KITTI frames.
pub const IMAGE_EXTENSIONS: [&str; 7] = ["png", "jpg", "jpeg", "webp", "bmp", "tif", "tiff"];

/// Decodes an image and turns it upright by its EXIF orientation (JPEG, WebP, TIFF): a phone
/// photo tagged "rotate 90°" is processed, and its outputs written, as it is seen.
pub fn decode_upright(bytes: &[u8]) -> image::ImageResult<image::DynamicImage> {
    decode_upright_exif(bytes).map(|(img, _)| img)
}

/// [`decode_upright`], and the raw EXIF block of the file when it has one (TIFF bytes, for
/// [`crate::exif::focal`]; a block that cannot be read counts as none).
pub fn decode_upright_exif(
    bytes: &[u8],
) -> image::ImageResult<(image::DynamicImage, Option<Vec<u8>>)> {
    use image::ImageDecoder;
    let mut decoder = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(image::ImageError::IoError)?
        .into_decoder()?;
    let exif = decoder.exif_metadata().ok().flatten();
    let orientation = decoder
        .orientation()
        .unwrap_or(image::metadata::Orientation::NoTransforms);
    let mut img = image::DynamicImage::from_decoder(decoder)?;
    img.apply_orientation(orientation);
    Ok((img, exif))
}

/// Whether a JPEG stream is complete: an end-of-image marker (`FF D9`) follows its last
/// start-of-scan marker (`FF DA`). The decoder fills a cut-off scan with grey instead of
/// failing; entropy-coded data cannot hold either marker (an `FF` byte there is stuffed).
pub fn jpeg_complete(bytes: &[u8]) -> bool {
    let last = |m: [u8; 2]| bytes.windows(2).rposition(|w| w == m);
    match (last([0xFF, 0xDA]), last([0xFF, 0xD9])) {
        (Some(sos), Some(eoi)) => eoi > sos,
        _ => false,
    }
}

/// Reads and decodes the image file `path` to RGB8, upright. The header's size is checked
/// against [`planedepth::MAX_FRAME_PIXELS`] and [`planedepth::MAX_ASPECT_RATIO`] before anything is
/// decoded.
pub fn read_image(path: &Path) -> Result<Image> {
    let (bytes, _, (w, h)) = read_header(path)?;
    // The size and aspect limits, from the header, before anything is decoded.
    planedepth::check_size(w as usize, h as usize).map_err(|e| anyhow::anyhow!("{e}"))?;
    decode_checked(&bytes)
}

/// [`read_image`], and the file's raw EXIF block when it has one.
pub fn read_image_exif(path: &Path) -> Result<(Image, Option<Vec<u8>>)> {
    let (bytes, _, (w, h)) = read_header(path)?;
    planedepth::check_size(w as usize, h as usize).map_err(|e| anyhow::anyhow!("{e}"))?;
    decode_checked_exif(&bytes)
}

/// Reads the image file `path` and its header: the file's bytes, its format and its size
/// (not zero; no size limit is checked here). A file that is empty, not an image, or a JPEG
/// cut off inside its scan is an error.
pub fn read_header(path: &Path) -> Result<(Vec<u8>, image::ImageFormat, (u32, u32))> {
    let bytes = planedepth_io::regular::read(path, planedepth_io::regular::MAX_IMAGE_BYTES)
        .map_err(|e| anyhow::anyhow!("{}", e.problem()))?;
    if bytes.is_empty() {
        bail!("is empty (0 bytes), not an image");
    }
    let reader = image::ImageReader::new(std::io::Cursor::new(&bytes))
        .with_guessed_format()
        .context("cannot read the file")?;
    let format = match reader.format() {
        None => {
            bail!("is not a PNG or JPEG image, nor WebP, BMP or TIFF (unrecognised content)")
        }
        Some(image::ImageFormat::Jpeg) if !jpeg_complete(&bytes) => {
            bail!(
                "is not a valid image (truncated JPEG: no end-of-image marker after its last scan)"
            )
        }
        Some(f) => f,
    };
    let (w, h) = reader
        .into_dimensions()
        .context("is not a valid image (bad header)")?;
    if w == 0 || h == 0 {
        bail!("has zero size ({w}x{h})");
    }
    Ok((bytes, format, (w, h)))
}

/// Decodes image bytes whose header was checked to RGB8, upright.
pub fn decode_checked(bytes: &[u8]) -> Result<Image> {
    decode_checked_exif(bytes).map(|(img, _)| img)
}

/// [`decode_checked`], and the raw EXIF block when the image has one.
pub fn decode_checked_exif(bytes: &[u8]) -> Result<(Image, Option<Vec<u8>>)> {
    let (img, exif) =
        decode_upright_exif(bytes).context("is not a valid image (truncated or corrupt data)")?;
    let rgb = img.into_rgb8();
    let image = Image {
        width: rgb.width() as usize,
        height: rgb.height() as usize,
        rgb: rgb.into_raw(),
    };
    Ok((image, exif))
}

#[cfg(test)]
mod tests {
    use super::jpeg_complete;

    #[test]
    fn a_jpeg_cut_inside_its_scan_is_incomplete() {
        // SOI, a thumbnail-like inner image (SOS..EOI), then the main scan.
        let mut full = vec![0xFF, 0xD8, 0xFF, 0xDA, 1, 2, 0xFF, 0xD9, 0xFF, 0xDA];
        full.extend_from_slice(&[7, 0xFF, 0x00, 9, 0xFF, 0xD9]);
        assert!(jpeg_complete(&full));
        assert!(!jpeg_complete(&full[..full.len() - 3]));
        assert!(!jpeg_complete(&full[..4]));
        let mut trailer = full.clone();
        trailer.extend_from_slice(b"appended data");
        assert!(jpeg_complete(&trailer));
    }
}
