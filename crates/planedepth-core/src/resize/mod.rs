//! Bilinear resizing of `f32` images with OpenCV's `cv2.resize(..., INTER_LINEAR)`
//! convention, which the evaluation scripts of monodepth2 (`evaluate_depth.py`) and PlaneDepth
//! (`evaluate_depth_HR.py`) use to bring the predicted disparity to the ground-truth size
//! (the first step of their evaluation).
//!
//! Pixel centres are aligned (`align_corners=False`): destination pixel `d` samples source
//! coordinate `s = (d + 0.5)·scale − 0.5` with `scale = 1/(dst/src)`, computed in `f64`,
//! `sx = floor(s)` and the weight `s − sx` rounded to `f32`. This is what OpenCV 5.1 does
//! (measured agreement with `cv2.resize`: ~3e-6 relative at KITTI sizes); OpenCV 4.x rounds
//! `s` to `float` first, which moves weights by up to ~6e-5 at 1280 px. Coordinates below 0
//! clamp to the first pixel and those at or past the last pixel to the last, with weight 0
//! (the unused neighbour then does not contribute at all). Each output is
//! `(1−β)·((1−α)·a + α·b) + β·((1−α)·c + α·d)` in `f32` (horizontal pass, then vertical).

pub mod bicubic;

use rayon::prelude::*;

use crate::{Error, Result};

/// Per-destination-index `(i0, i1, w)` along one axis (OpenCV's `xofs`/`alpha`): destination
/// `d` blends source `i0` and `i1` as `(1−w)·s[i0] + w·s[i1]` ([`lerp`]). `src` and `dst`
/// must be positive.
pub fn axis_taps(src: usize, dst: usize) -> Vec<(usize, usize, f32)> {
    let scale = 1.0 / (dst as f64 / src as f64);
    (0..dst)
        .map(|d| {
            let f = (d as f64 + 0.5) * scale - 0.5;
            let s = f.floor();
            let mut w = (f - s) as f32;
            let mut i0 = s as i64;
            if i0 < 0 {
                i0 = 0;
                w = 0.0;
            }
            if i0 >= src as i64 - 1 {
                i0 = src as i64 - 1;
                w = 0.0;
            }
            let i0 = i0 as usize;
            (i0, (i0 + 1).min(src - 1), w)
        })
        .collect()
}

/// `(1−w)·p + w·q`, or exactly `p` when `w = 0` (so a non-finite unused neighbour does not
/// leak in through `0·∞`).
#[inline]
pub fn lerp(p: f32, q: f32, w: f32) -> f32 {
    if w == 0.0 {
        p
    } else {
        p * (1.0 - w) + q * w
    }
}

/// One destination pixel of [`resize_bilinear`] (bit-identical), for sparse use: `value(i)`
/// gives source pixel `i` (row-major), `tx`/`ty` are the column/row taps of the destination
/// pixel from [`axis_taps`].
#[inline]
pub fn sample_bilinear(
    value: impl Fn(usize) -> f32,
    src_w: usize,
    tx: (usize, usize, f32),
    ty: (usize, usize, f32),
) -> f32 {
    let (x0, x1, a) = tx;
    let (y0, y1, b) = ty;
    let h0 = lerp(value(y0 * src_w + x0), value(y0 * src_w + x1), a);
    if b == 0.0 {
        return h0;
    }
    let h1 = lerp(value(y1 * src_w + x0), value(y1 * src_w + x1), a);
    lerp(h0, h1, b)
}

/// Resizes a row-major `src_h × src_w` image to `dst_h × dst_w` with OpenCV `INTER_LINEAR`
/// semantics (see the module doc). Rows are computed in parallel. Errors if a size is zero
/// or `src.len() != src_w·src_h`.
pub fn resize_bilinear(
    src: &[f32],
    src_w: usize,
    src_h: usize,
    dst_w: usize,
    dst_h: usize,
) -> Result<Vec<f32>> {
    let mut out = Vec::new();
    resize_bilinear_into(src, src_w, src_h, dst_w, dst_h, &mut out)?;
    Ok(out)
}

/// [`resize_bilinear`] into a caller-owned buffer (overwritten with `dst_w·dst_h` values).
pub fn resize_bilinear_into(
    src: &[f32],
    src_w: usize,
    src_h: usize,
    dst_w: usize,
    dst_h: usize,
    out: &mut Vec<f32>,
) -> Result<()> {
    if src_w == 0 || src_h == 0 || dst_w == 0 || dst_h == 0 {
        return Err(Error::InvalidArgument(format!(
            "cannot resize {src_w}x{src_h} to {dst_w}x{dst_h}: sizes must be positive"
        )));
    }
    if src_w.checked_mul(src_h) != Some(src.len()) {
        return Err(Error::Shape(format!(
            "{} values for a {src_w}x{src_h} image",
            src.len()
        )));
    }
    let xt = axis_taps(src_w, dst_w);
    let yt = axis_taps(src_h, dst_h);
    out.clear();
    out.resize(dst_w * dst_h, 0.0);
    let hpass = |row: &[f32], buf: &mut [f32]| {
        for (b, &(x0, x1, a)) in buf.iter_mut().zip(&xt) {
            *b = lerp(row[x0], row[x1], a);
        }
    };
    out.par_chunks_mut(dst_w).zip(yt.par_iter()).for_each_init(
        || (vec![0.0f32; dst_w], vec![0.0f32; dst_w]),
        |(h0, h1), (dst_row, &(y0, y1, b))| {
            hpass(&src[y0 * src_w..(y0 + 1) * src_w], h0);
            hpass(&src[y1 * src_w..(y1 + 1) * src_w], h1);
            for ((o, &p), &q) in dst_row.iter_mut().zip(h0.iter()).zip(h1.iter()) {
                *o = lerp(p, q, b);
            }
        },
    );
    Ok(())
}
