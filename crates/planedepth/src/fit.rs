//! How a frame is fitted to the network's input: squashed whole (the official behaviour),
//! or a band of the model's aspect cut out of it ([`Fit::Crop`]), so that the geometry the
//! network sees is not stretched.
//!
//! A band keeps the frame's pixel coordinates: the maps of a cropped frame are placed back
//! at the band's rows (or columns) of the full-size maps, with NaN outside it, and the
//! metric conversion uses the camera of the full frame (its `fx` in input pixels, its
//! principal point). Disparity inside the band is `d_net · band_width / W_net` input pixels.

use crate::error::{Error, Result};
use crate::frame::FrameView;

/// How a frame of any aspect is fitted to the network's input size.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Fit {
    /// The whole frame resized to the network size, whatever its aspect (official).
    #[default]
    Squash,
    /// The band of the model's aspect: for a frame taller than the model's aspect (a 4:3
    /// photo under a 640×192 model) the full width and `W·H_net/W_net` rows, placed by `y`
    /// (0 = top, 1 = bottom, 0.5 = centred); for a frame wider than the model's aspect the
    /// full height and `H·W_net/H_net` columns, centred (`y` does not apply).
    Crop {
        /// Where the band lies between the top (0) and the bottom (1) of the frame.
        y: f32,
    },
}

impl Fit {
    /// A crop placed at `y`, which must lie in `[0, 1]`.
    pub fn crop(y: f32) -> Result<Fit> {
        if (0.0..=1.0).contains(&y) {
            Ok(Fit::Crop { y })
        } else {
            Err(Error::Camera {
                message: format!("the crop position {y} is not in [0, 1] (0 = top, 1 = bottom)"),
            })
        }
    }

    /// The band of a `w × h` frame that goes to a `net_w × net_h` network.
    pub fn band(&self, w: usize, h: usize, net_w: usize, net_h: usize) -> Band {
        let full = Band {
            x: 0,
            y: 0,
            width: w,
            height: h,
        };
        let Fit::Crop { y } = *self else {
            return full;
        };
        let (nw, nh) = (net_w.max(1) as u128, net_h.max(1) as u128);
        let (w128, h128) = (w as u128, h as u128);
        if w128 * nh <= h128 * nw {
            // Taller than the model (or equal): full width, rows placed by `y`.
            let bh = ((w128 * nh + nw / 2) / nw).clamp(1, h128.max(1)) as usize;
            let bh = bh.min(h);
            let top = ((h - bh) as f64 * y.clamp(0.0, 1.0) as f64).round() as usize;
            Band {
                y: top.min(h - bh),
                height: bh,
                ..full
            }
        } else {
            // Wider than the model: full height, columns centred.
            let bw = ((h128 * nw + nh / 2) / nh).clamp(1, w128.max(1)) as usize;
            let bw = bw.min(w);
            Band {
                x: (w - bw) / 2,
                width: bw,
                ..full
            }
        }
    }
}

/// The part of a frame the network sees, in the frame's pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Band {
    /// First column.
    pub x: usize,
    /// First row.
    pub y: usize,
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
}

impl Band {
    /// Whether the band is the whole `w × h` frame.
    pub fn is_whole(&self, w: usize, h: usize) -> bool {
        *self
            == Band {
                x: 0,
                y: 0,
                width: w,
                height: h,
            }
    }

    /// Places the `width × height` map `m` of the band into a `w × h` map filled with NaN.
    pub fn place(&self, m: &[f32], w: usize, h: usize) -> Vec<f32> {
        let mut out = vec![f32::NAN; w * h];
        for (r, row) in m.chunks_exact(self.width.max(1)).enumerate() {
            let y = self.y + r;
            if y >= h || r >= self.height {
                break;
            }
            let start = y * w + self.x;
            if let Some(dst) = out.get_mut(start..start + row.len()) {
                dst.copy_from_slice(row);
            }
        }
        out
    }
}

/// The network input of frame `index` fitted by `fit` to the network size `net`, and the
/// band of the frame it holds.
pub(crate) fn fitted_input(
    f: &FrameView<'_>,
    fit: Fit,
    net: (usize, usize),
    index: usize,
) -> Result<(Vec<f32>, Band)> {
    f.check()
        .map_err(|problem| Error::Frame { index, problem })?;
    let band = fit.band(f.width(), f.height(), net.0, net.1);
    let view = if band.is_whole(f.width(), f.height()) {
        *f
    } else {
        f.band(band).ok_or_else(|| Error::Network {
            message: format!("internal: the band {band:?} is not inside frame {index}"),
        })?
    };
    Ok((view.network_input(net.0, net.1, index)?, band))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bands_of_tall_wide_and_model_shaped_frames() {
        let c = Fit::Crop { y: 0.5 };
        // 4:3 under 640×192: full width, 1200 rows of 3000, centred.
        assert_eq!(
            c.band(4000, 3000, 640, 192),
            Band {
                x: 0,
                y: 900,
                width: 4000,
                height: 1200
            }
        );
        assert_eq!(Fit::Crop { y: 0.0 }.band(4000, 3000, 640, 192).y, 0);
        assert_eq!(Fit::Crop { y: 1.0 }.band(4000, 3000, 640, 192).y, 1800);
        // Wider than 10:3: full height, centred columns.
        assert_eq!(
            c.band(2000, 300, 640, 192),
            Band {
                x: 500,
                y: 0,
                width: 1000,
                height: 300
            }
        );
        // The model's aspect: the whole frame, as squash.
        assert!(c.band(1280, 384, 640, 192).is_whole(1280, 384));
        assert!(Fit::Squash.band(4000, 3000, 640, 192).is_whole(4000, 3000));
        // Tiny frames keep at least one row.
        assert_eq!(c.band(1, 32, 640, 192).height, 1);
        assert!(Fit::crop(1.5).is_err() && Fit::crop(f32::NAN).is_err());
    }

    #[test]
    fn place_puts_the_band_back() {
        let b = Band {
            x: 1,
            y: 1,
            width: 2,
            height: 1,
        };
        let m = b.place(&[5.0, 6.0], 3, 3);
        assert_eq!(m[4], 5.0);
        assert_eq!(m[5], 6.0);
        assert_eq!(m.iter().filter(|v| v.is_nan()).count(), 7);
    }
}
