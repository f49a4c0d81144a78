//! Frames in: borrowed RGB8 pixels ([`FrameView`]), owned decoded images ([`Image`]), and
//! their network input, resized with the training loader's bicubic rule.

use planedepth_core::resize::bicubic;

use crate::error::{Error, FrameProblem, Result};

/// Largest frame accepted, pixels: 40 megapixels, above common camera frames. With every
/// output a frame needs about 86 bytes per pixel, so this bounds one frame near 3.4 GB
/// (docs/limits.md).
pub const MAX_FRAME_PIXELS: u64 = 40_000_000;

/// Most a frame's long side may exceed its short side, as a ratio: 32 (a 32:1 strip, far
/// beyond panoramas). The pictures (legend strips, panel tiles) and the resize to the
/// network scale with each side separately, so a frame within [`MAX_FRAME_PIXELS`] but of
/// 40,000,000×1 pixels would need tens of gigabytes; this bounds every side too (at most
/// about 35,800 pixels at 40 megapixels; docs/limits.md).
pub const MAX_ASPECT_RATIO: u64 = 32;

/// Checks a frame's size against [`MAX_FRAME_PIXELS`] and [`MAX_ASPECT_RATIO`] (the header
/// of an image file can be checked with this before anything is decoded).
pub fn check_size(width: usize, height: usize) -> std::result::Result<(), FrameProblem> {
    if width == 0 || height == 0 {
        return Err(FrameProblem::ZeroSize { width, height });
    }
    let (w, h) = (width as u64, height as u64);
    if w * h > MAX_FRAME_PIXELS {
        return Err(FrameProblem::TooLarge {
            width,
            height,
            limit: MAX_FRAME_PIXELS,
        });
    }
    if w.max(h) > MAX_ASPECT_RATIO * w.min(h) {
        return Err(FrameProblem::TooElongated {
            width,
            height,
            limit: MAX_ASPECT_RATIO,
        });
    }
    Ok(())
}

/// A borrowed RGB8 frame: `height` rows of `width` interleaved R, G, B bytes, each row
/// starting `stride` bytes after the previous one (a row may carry padding after its
/// `3 × width` bytes). Nothing is copied until the frame is resized for the network.
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a> {
    pixels: &'a [u8],
    width: usize,
    height: usize,
    stride: usize,
}

impl<'a> FrameView<'a> {
    /// A view of `pixels` with the given layout (checked when the frame is used).
    pub fn new(pixels: &'a [u8], width: usize, height: usize, stride: usize) -> Self {
        FrameView {
            pixels,
            width,
            height,
            stride,
        }
    }

    /// A view of tightly packed rows (`stride = 3 × width`).
    pub fn packed(pixels: &'a [u8], width: usize, height: usize) -> Self {
        FrameView::new(pixels, width, height, 3 * width)
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Bytes from one row to the next.
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// The `3 × width` bytes of row `y`, or `None` past the buffer (see [`FrameView::check`]).
    pub fn row(&self, y: usize) -> Option<&'a [u8]> {
        let start = y.checked_mul(self.stride)?;
        self.pixels.get(start..start.checked_add(3 * self.width)?)
    }

    /// Checks the layout: non-zero size within [`MAX_FRAME_PIXELS`] and
    /// [`MAX_ASPECT_RATIO`] ([`check_size`]), a stride of at least
    /// `3 × width`, and enough bytes for every row.
    pub fn check(&self) -> std::result::Result<(), FrameProblem> {
        let (width, height, stride) = (self.width, self.height, self.stride);
        check_size(width, height)?;
        let min = 3 * width;
        if stride < min {
            return Err(FrameProblem::Stride { stride, min });
        }
        let needed = stride * (height - 1) + min;
        if self.pixels.len() < needed {
            return Err(FrameProblem::Buffer {
                width,
                height,
                stride,
                needed,
                got: self.pixels.len(),
            });
        }
        Ok(())
    }

    /// The view of the `band` of this frame (rows and columns in this frame's pixels), or
    /// `None` when the band does not lie inside it.
    pub fn band(&self, band: crate::fit::Band) -> Option<FrameView<'a>> {
        if band.width == 0
            || band.height == 0
            || band.x.checked_add(band.width)? > self.width
            || band.y.checked_add(band.height)? > self.height
        {
            return None;
        }
        let start = band.y.checked_mul(self.stride)?.checked_add(3 * band.x)?;
        Some(FrameView {
            pixels: self.pixels.get(start..)?,
            width: band.width,
            height: band.height,
            stride: self.stride,
        })
    }

    /// The planar `[3][H][W]` copy in `[0, 1]` (`v / 255`), resized to `net_w × net_h` with
    /// the training loader's bicubic rule. `index` names the frame in errors.
    pub fn network_input(&self, net_w: usize, net_h: usize, index: usize) -> Result<Vec<f32>> {
        self.check()
            .map_err(|problem| Error::Frame { index, problem })?;
        let (w, h) = (self.width, self.height);
        let plane = w * h;
        let mut planar = vec![0f32; 3 * plane];
        for y in 0..h {
            // `check` made sure every row is in the buffer
            let row = self.row(y).unwrap_or(&[]);
            for (x, px) in row.chunks_exact(3).enumerate() {
                let i = y * w + x;
                for c in 0..3 {
                    planar[c * plane + i] = px[c] as f32 / 255.0;
                }
            }
        }
        Ok(bicubic::resize_image(&planar, 3, h, w, net_h, net_w)?)
    }
}

/// An owned, decoded RGB8 frame (tightly packed rows).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `height × width × 3` bytes, interleaved RGB (empty once a stream no longer needs
    /// the colours, see [`crate::StreamOptions::keep_images`]).
    pub rgb: Vec<u8>,
}

impl Image {
    /// The frame as a view.
    pub fn view(&self) -> FrameView<'_> {
        FrameView::packed(&self.rgb, self.width, self.height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_checks_name_the_problem() {
        let px = [0u8; 30];
        assert!(FrameView::packed(&px, 5, 2).check().is_ok());
        assert_eq!(
            FrameView::packed(&px, 0, 2).check(),
            Err(FrameProblem::ZeroSize {
                width: 0,
                height: 2
            })
        );
        assert_eq!(
            FrameView::new(&px, 5, 2, 14).check(),
            Err(FrameProblem::Stride {
                stride: 14,
                min: 15
            })
        );
        assert!(matches!(
            FrameView::packed(&px, 5, 3).check(),
            Err(FrameProblem::Buffer {
                needed: 45,
                got: 30,
                ..
            })
        ));
        // a padded last row may end early
        assert!(FrameView::new(&px, 4, 2, 16).check().is_ok());
    }

    #[test]
    fn stride_padding_is_ignored() {
        let packed: Vec<u8> = (0..24).map(|v| (v * 10) as u8).collect();
        let mut padded = Vec::new();
        for row in packed.chunks(12) {
            padded.extend_from_slice(row);
            padded.extend_from_slice(&[255, 255]);
        }
        let a = FrameView::packed(&packed, 4, 2)
            .network_input(4, 2, 0)
            .unwrap();
        let b = FrameView::new(&padded, 4, 2, 14)
            .network_input(4, 2, 0)
            .unwrap();
        assert_eq!(a, b);
        assert_eq!(a[0], 0.0);
        assert_eq!(a[8], 10.0 / 255.0);
    }
}
