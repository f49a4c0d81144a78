//! The training data loader's image resize, reproduced bit-for-bit in spirit (to float
//! rounding): PyTorch `F.interpolate(img, (H, W), mode="bicubic", align_corners=True)`
//! followed by `clamp(0, 1)`. This is what the official `datasets/mono_dataset.py` applies to
//! every frame (`planedepth_train.data.resize_image`), so `planedepth infer` feeds the network
//! exactly the kind of input it was trained on.
//!
//! Definition (ATen `upsample_bicubic2d`, `align_corners=True`): for an output index `o` along
//! an axis of input length `n_in` and output length `n_out`, the source coordinate is
//! `x = o * (n_in - 1) / (n_out - 1)` (0 when `n_out == 1`), `i = floor(x)`, `t = x - i`, and
//! the value is `sum_{k=-1..2} w_k(t) * src[clamp(i + k, 0, n_in - 1)]` with Keys' cubic
//! convolution kernel, `A = -0.75`. The 2-D resize is separable (width, then height).

use rayon::prelude::*;

use crate::error::{Error, Result};

/// Keys' cubic convolution constant used by PyTorch (`upsample_bicubic2d`, `A = -0.75`).
pub const CUBIC_A: f32 = -0.75;

/// The four cubic convolution weights for the taps at `i-1, i, i+1, i+2` given the
/// fractional offset `t` in `[0, 1)` (ATen `get_cubic_upsample_coefficients`).
pub fn cubic_weights(t: f32) -> [f32; 4] {
    let a = CUBIC_A;
    // |x| <= 1: ((A + 2) x - (A + 3)) x^2 + 1 ; 1 < |x| < 2: ((A x - 5A) x + 8A) x - 4A
    let near = |x: f32| ((a + 2.0) * x - (a + 3.0)) * x * x + 1.0;
    let far = |x: f32| ((a * x - 5.0 * a) * x + 8.0 * a) * x - 4.0 * a;
    [far(t + 1.0), near(t), near(1.0 - t), far(2.0 - t)]
}

/// Per output index: the four clamped source indices and their weights along one axis.
fn axis_taps(n_in: usize, n_out: usize) -> Vec<([usize; 4], [f32; 4])> {
    let scale = if n_out > 1 {
        (n_in as f32 - 1.0) / (n_out as f32 - 1.0)
    } else {
        0.0
    };
    let last = n_in as isize - 1;
    (0..n_out)
        .map(|o| {
            let x = scale * o as f32;
            let i = x.floor();
            let t = x - i;
            let i = i as isize;
            let idx = [-1isize, 0, 1, 2].map(|k| (i + k).clamp(0, last) as usize);
            (idx, cubic_weights(t))
        })
        .collect()
}

/// Bicubic resize (`align_corners=True`, no clamping) of a planar `[channels][in_h][in_w]`
/// buffer to `[channels][out_h][out_w]`, parallel over output rows.
///
/// Errors when the buffer length does not match the shape or a size is zero.
pub fn resize_bicubic(
    src: &[f32],
    channels: usize,
    in_h: usize,
    in_w: usize,
    out_h: usize,
    out_w: usize,
) -> Result<Vec<f32>> {
    if channels == 0 || in_h == 0 || in_w == 0 || out_h == 0 || out_w == 0 {
        return Err(Error::InvalidArgument(format!(
            "bicubic resize of {channels}x{in_h}x{in_w} to {out_h}x{out_w}: sizes must be positive"
        )));
    }
    if src.len() != channels * in_h * in_w {
        return Err(Error::Shape(format!(
            "bicubic resize: buffer has {} values, expected {channels}x{in_h}x{in_w}",
            src.len()
        )));
    }
    if in_h == out_h && in_w == out_w {
        // align_corners=True at scale 1 maps every pixel onto itself with weights (0,1,0,0).
        return Ok(src.to_vec());
    }
    let xt = axis_taps(in_w, out_w);
    let yt = axis_taps(in_h, out_h);
    // Pass 1: along the width, [c][in_h][out_w].
    let mut tmp = vec![0.0f32; channels * in_h * out_w];
    tmp.par_chunks_mut(out_w)
        .zip(src.par_chunks(in_w))
        .for_each(|(dst, row)| {
            for (d, (idx, w)) in dst.iter_mut().zip(&xt) {
                *d = w[0] * row[idx[0]]
                    + w[1] * row[idx[1]]
                    + w[2] * row[idx[2]]
                    + w[3] * row[idx[3]];
            }
        });
    // Pass 2: along the height, [c][out_h][out_w].
    let mut out = vec![0.0f32; channels * out_h * out_w];
    out.par_chunks_mut(out_w).enumerate().for_each(|(r, dst)| {
        let c = r / out_h;
        let (idx, w) = &yt[r % out_h];
        let plane = &tmp[c * in_h * out_w..(c + 1) * in_h * out_w];
        let rows = idx.map(|i| &plane[i * out_w..(i + 1) * out_w]);
        for (x, d) in dst.iter_mut().enumerate() {
            *d = w[0] * rows[0][x] + w[1] * rows[1][x] + w[2] * rows[2][x] + w[3] * rows[3][x];
        }
    });
    Ok(out)
}

/// The training loader's resize (`planedepth_train.data.resize_image`, official
/// `mono_dataset.py`): [`resize_bicubic`] then clamp to `[0, 1]`.
pub fn resize_image(
    src: &[f32],
    channels: usize,
    in_h: usize,
    in_w: usize,
    out_h: usize,
    out_w: usize,
) -> Result<Vec<f32>> {
    let mut out = resize_bicubic(src, channels, in_h, in_w, out_h, out_w)?;
    out.par_iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_sum_to_one_and_interpolate() {
        for t in [0.0f32, 0.25, 0.5, 0.9] {
            let w = cubic_weights(t);
            assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        }
        assert_eq!(cubic_weights(0.0), [0.0, 1.0, 0.0, 0.0]);
    }

    #[test]
    fn linear_ramp_is_reproduced_inside() {
        // Cubic convolution reproduces linear functions away from the clamped border.
        let src: Vec<f32> = (0..8).map(|x| x as f32 / 7.0).collect();
        let out = resize_bicubic(&src, 1, 1, 8, 1, 15).unwrap_or_default();
        assert_eq!(out.len(), 15);
        for (o, v) in out.iter().enumerate().skip(2).take(11) {
            assert!((v - o as f32 / 14.0).abs() < 1e-6, "{o}: {v}");
        }
    }

    #[test]
    fn rejects_bad_shapes() {
        assert!(resize_bicubic(&[0.0; 5], 1, 2, 3, 4, 4).is_err());
        assert!(resize_bicubic(&[], 1, 0, 3, 4, 4).is_err());
    }
}
