//! Flip post-processing of disparity maps (official `evaluate_depth_HR.py --post_process`,
//! monodepth2 `batch_post_process_disparity`).
//!
//! `disp` is the prediction for the image, `disp_flipped` the raw prediction for the
//! horizontally flipped image (it is flipped back here). Maps are `H·W` row-major.

use crate::{Error, Result};

/// Flip post-processing: none, or how the prediction of the image is blended with the
/// flipped-back prediction of the flipped image. With the `clap` feature it is a command-line
/// value (`none`, `plain`, `edge`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum PostProcess {
    /// One forward pass, no flipped prediction.
    #[default]
    None,
    /// `½(d + flip(d_f))`: the official PlaneDepth rule (the edge mask is commented out there).
    Plain,
    /// monodepth2's blend: the mean in the middle, and near each side border the prediction
    /// that has no occlusion artefact there (a 5 %-of-width linear ramp).
    Edge,
}

impl PostProcess {
    /// Whether this rule needs the prediction of the flipped image.
    pub fn flips(self) -> bool {
        self != PostProcess::None
    }
}

/// Mirrors an `H·W` map left-right.
pub fn flip_horizontal(data: &[f32], height: usize, width: usize) -> Result<Vec<f32>> {
    check(data, height, width, "map")?;
    let mut out = data.to_vec();
    flip_rows(&mut out, width);
    Ok(out)
}

/// Mirrors every row of `width` values of `data` in place (a trailing partial row too);
/// with several channels stacked (`[C][H][W]`) it mirrors each image.
pub fn flip_rows(data: &mut [f32], width: usize) {
    if width > 0 {
        for row in data.chunks_mut(width) {
            row.reverse();
        }
    }
}

fn check(data: &[f32], height: usize, width: usize, what: &str) -> Result<()> {
    if data.len() != height * width {
        return Err(Error::Shape(format!(
            "{what} has {} values, expected {height}x{width}",
            data.len()
        )));
    }
    Ok(())
}

/// Left ramp weight of column `c` (monodepth2: `l_mask = 1 − clip(20·(l − 0.05), 0, 1)`
/// with `l = linspace(0, 1, W)`).
fn left_ramp(c: usize, width: usize) -> f32 {
    let l = if width > 1 {
        c as f64 / (width - 1) as f64
    } else {
        0.0
    };
    (1.0 - (20.0 * (l - 0.05)).clamp(0.0, 1.0)) as f32
}

/// Blends a prediction with the flipped-back prediction of the flipped image
/// ([`PostProcess::None`] returns `disp` as it is).
pub fn post_process(
    rule: PostProcess,
    disp: &[f32],
    disp_flipped: &[f32],
    height: usize,
    width: usize,
) -> Result<Vec<f32>> {
    check(disp, height, width, "disparity")?;
    check(disp_flipped, height, width, "flipped disparity")?;
    let mut out = vec![0f32; disp.len()];
    if width == 0 {
        return Ok(out);
    }
    let ramps: Vec<(f32, f32)> = (0..width)
        .map(|c| (left_ramp(c, width), left_ramp(width - 1 - c, width)))
        .collect();
    for ((o, d), f) in out
        .chunks_mut(width)
        .zip(disp.chunks(width))
        .zip(disp_flipped.chunks(width))
    {
        for c in 0..width {
            let l = d[c];
            let r = f[width - 1 - c];
            let m = 0.5 * (l + r);
            o[c] = match rule {
                PostProcess::None => l,
                PostProcess::Plain => m,
                PostProcess::Edge => {
                    let (lm, rm) = ramps[c];
                    rm * l + lm * r + (1.0 - lm - rm) * m
                }
            };
        }
    }
    Ok(out)
}
