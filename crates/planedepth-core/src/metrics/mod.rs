//! The Eigen depth-evaluation protocol of monodepth2's `evaluate_depth.py` and PlaneDepth's
//! `evaluate_depth_HR.py`, per image:
//!
//! 1. the prediction's disparity (its inverse, for depth predictions) is resized to the
//!    ground-truth size with `cv2.resize` `INTER_LINEAR` semantics
//!    ([`crate::resize::sample_bilinear`]: only the mask pixels are sampled, bit-identical to
//!    [`crate::resize::resize_bilinear`] of the whole image);
//! 2. depth = 1/disp, times `baseline·fx_norm·W` for pixel disparities at prediction width `W`
//!    (PlaneDepth: `0.1·0.58·W/disp × 5.4`);
//! 3. mask = `min < gt < max`, and for [`Crop::Eigen`] the Garg/Eigen crop;
//! 4. optional median scaling `median(gt)/median(pred)` over the mask;
//! 5. the prediction is clipped to `[min, max]`;
//! 6. `compute_errors`: abs_rel, sq_rel, rmse, rmse_log, a1, a2, a3.
//!
//! The summary is the mean over images. Per-pixel depths are `f32` as in the official code;
//! the scaling, clipping and error sums are `f64`.

use serde::{Deserialize, Serialize};

use crate::camera::{KITTI_BASELINE_M, KITTI_FX_NORM};
use crate::resize::{axis_taps, sample_bilinear};
use crate::{Error, Result};

pub mod ground;
mod pixels;
pub use pixels::{push_set_bits, valid_bits, Pixels, ValidBits};

/// Which region of the ground truth is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Crop {
    /// Garg/Eigen crop: rows `[⌊0.40810811·H⌋, ⌊0.99189189·H⌋)`, columns
    /// `[⌊0.03594771·W⌋, ⌊0.96405229·W⌋)` (monodepth2 `--eval_split eigen`).
    Eigen,
    /// The whole image.
    None,
}

/// What the prediction arrays hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum PredKind {
    /// Metric depth in metres.
    Depth,
    /// Disparity in pixels at the prediction's own width (PlaneDepth's stereo evaluation).
    Disparity,
}

/// Protocol settings (defaults: PlaneDepth's `eval.sh`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalOptions {
    /// Depth or disparity predictions.
    pub pred_kind: PredKind,
    /// Evaluated region.
    pub crop: Crop,
    /// Smallest scored depth in metres ([`MIN_DEPTH`]).
    pub min_depth: f64,
    /// Largest scored depth in metres ([`MAX_DEPTH`]); predictions are clipped to it.
    pub max_depth: f64,
    /// Per-image median scaling (monodepth2's monocular evaluation; off for stereo).
    pub median_scaling: bool,
    /// Stereo baseline in metres (KITTI: 0.54).
    pub baseline: f64,
    /// Normalised focal length fx/W (KITTI: 0.58).
    pub fx_norm: f64,
}

/// Smallest depth scored by the Eigen protocol, metres (monodepth2 and official `MIN_DEPTH`).
pub const MIN_DEPTH: f64 = 1e-3;
/// Largest depth scored by the Eigen protocol, metres (monodepth2 and official `MAX_DEPTH`).
pub const MAX_DEPTH: f64 = 80.0;

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            pred_kind: PredKind::Depth,
            crop: Crop::Eigen,
            min_depth: MIN_DEPTH,
            max_depth: MAX_DEPTH,
            median_scaling: false,
            baseline: KITTI_BASELINE_M,
            fx_norm: KITTI_FX_NORM,
        }
    }
}

/// The seven standard errors (monodepth2 `compute_errors`), for one image or averaged.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Errors {
    /// mean(|gt − pred| / gt)
    pub abs_rel: f64,
    /// mean((gt − pred)² / gt)
    pub sq_rel: f64,
    /// sqrt(mean((gt − pred)²))
    pub rmse: f64,
    /// sqrt(mean((ln gt − ln pred)²))
    pub rmse_log: f64,
    /// fraction with max(gt/pred, pred/gt) < 1.25
    pub a1: f64,
    /// … < 1.25²
    pub a2: f64,
    /// … < 1.25³
    pub a3: f64,
}

/// The result for one image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageResult {
    /// The errors over the mask.
    pub errors: Errors,
    /// Number of evaluated pixels.
    pub n_pixels: usize,
    /// The median-scaling ratio applied (1 without `--median-scaling`).
    pub scale: f64,
}

/// The Garg/Eigen crop `(row0, row1, col0, col1)` (half-open) for an `h × w` ground truth,
/// `np.array([0.40810811·h, 0.99189189·h, 0.03594771·w, 0.96405229·w]).astype(np.int32)`.
pub fn eigen_crop(h: usize, w: usize) -> (usize, usize, usize, usize) {
    let (h, w) = (h as f64, w as f64);
    (
        (0.40810811 * h) as usize,
        (0.99189189 * h) as usize,
        (0.03594771 * w) as usize,
        (0.96405229 * w) as usize,
    )
}

/// monodepth2's `compute_errors(gt, pred)` over matched `f64` values (non-empty, positive).
pub fn compute_errors(gt: &[f64], pred: &[f64]) -> Errors {
    let n = gt.len() as f64;
    let mut e = Errors::default();
    let (mut sq, mut sq_log) = (0.0, 0.0);
    for (&g, &p) in gt.iter().zip(pred) {
        let thresh = (g / p).max(p / g);
        e.a1 += f64::from(u8::from(thresh < 1.25));
        e.a2 += f64::from(u8::from(thresh < 1.25 * 1.25));
        e.a3 += f64::from(u8::from(thresh < 1.25 * 1.25 * 1.25));
        let d = g - p;
        sq += d * d;
        let dl = g.ln() - p.ln();
        sq_log += dl * dl;
        e.abs_rel += d.abs() / g;
        e.sq_rel += d * d / g;
    }
    Errors {
        abs_rel: e.abs_rel / n,
        sq_rel: e.sq_rel / n,
        rmse: (sq / n).sqrt(),
        rmse_log: (sq_log / n).sqrt(),
        a1: e.a1 / n,
        a2: e.a2 / n,
        a3: e.a3 / n,
    }
}

/// `np.median` of `f64` values (mean of the two middle values for an even count).
pub fn median(values: &mut [f64]) -> f64 {
    let n = values.len();
    if n == 0 {
        return f64::NAN;
    }
    let (_, &mut hi, _) = values.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        hi
    } else {
        let lo = values[..n / 2]
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        (lo + hi) / 2.0
    }
}

fn invalid(what: &str, msg: String) -> Error {
    Error::InvalidValue {
        what: what.to_string(),
        msg,
    }
}

/// A borrowed row-major `height × width` image.
#[derive(Debug, Clone, Copy)]
pub struct ImageRef<'a> {
    /// `width * height` values.
    pub data: &'a [f32],
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
}

impl<'a> ImageRef<'a> {
    /// The image of `width * height` row-major `data`.
    pub const fn new(data: &'a [f32], width: usize, height: usize) -> Self {
        ImageRef {
            data,
            width,
            height,
        }
    }
}

/// Evaluates one prediction (`pred_h × pred_w`) against one ground truth (`gt_h × gt_w`,
/// metres, 0 = missing) with the protocol in the module doc. `what` names the image in
/// errors: a NaN, infinite or non-positive predicted depth inside the mask, or a mask with
/// no valid ground-truth pixel, is an error (never skipped).
pub fn evaluate_image(
    gt: ImageRef<'_>,
    pred: ImageRef<'_>,
    opts: &EvalOptions,
    what: &str,
) -> Result<ImageResult> {
    evaluate_image_with(gt, pred, opts, what, &mut EvalScratch::default())
}

/// Reusable buffers for [`evaluate_image_with`] (one per thread in batch evaluation).
#[derive(Debug, Default)]
pub struct EvalScratch {
    g: Vec<f64>,
    p: Vec<f64>,
    sort: Vec<f64>,
    cols: Vec<usize>,
}

/// [`evaluate_image`] with caller-owned scratch buffers (same results).
pub fn evaluate_image_with(
    gt: ImageRef<'_>,
    pred: ImageRef<'_>,
    opts: &EvalOptions,
    what: &str,
    scratch: &mut EvalScratch,
) -> Result<ImageResult> {
    let g = (gt.data, gt.width, gt.height);
    evaluate_pixels_with(g, (pred.data, pred.width, pred.height), opts, what, scratch)
}

/// [`evaluate_image_with`] over any [`Pixels`] storage, as `(values, width, height)` for
/// the ground truth and the prediction (same results, bit for bit).
pub fn evaluate_pixels_with<G: Pixels + ?Sized, P: Pixels + ?Sized>(
    gt: (&G, usize, usize),
    pred: (&P, usize, usize),
    opts: &EvalOptions,
    what: &str,
    scratch: &mut EvalScratch,
) -> Result<ImageResult> {
    check_sizes(gt, pred, what)?;
    let ((gt, gt_w, gt_h), (pred, pred_w, pred_h)) = (gt, pred);
    // The resized disparity is only needed where the mask holds, so it is sampled there
    // (bit-identical to resizing the whole image, see `resize::sample_bilinear`).
    let (xt, yt) = (axis_taps(pred_w, gt_w), axis_taps(pred_h, gt_h));
    let inverse = matches!(opts.pred_kind, PredKind::Depth);
    let value = |i: usize| {
        let v = pred.at(i);
        if inverse {
            1.0 / v
        } else {
            v
        }
    };
    let factor = match opts.pred_kind {
        PredKind::Depth => None,
        PredKind::Disparity => Some((opts.baseline * opts.fx_norm * pred_w as f64) as f32),
    };
    let (r0, r1, c0, c1) = match opts.crop {
        Crop::Eigen => eigen_crop(gt_h, gt_w),
        Crop::None => (0, gt_h, 0, gt_w),
    };
    let (g, p) = (&mut scratch.g, &mut scratch.p);
    g.clear();
    p.clear();
    let (r1, c1) = (r1.min(gt_h), c1.min(gt_w));
    let (lo, hi) = (opts.min_depth, opts.max_depth);
    let valid = |gv: f64| (gv > lo) & (gv < hi);
    // Two passes per row: collect the valid columns without branching (the valid pixels
    // of velodyne ground truth are sparse and scattered, so a branch would mispredict),
    // then sample the prediction at those only.
    let cols = &mut scratch.cols;
    if cols.len() < c1.saturating_sub(c0) + 2 {
        cols.resize(c1.saturating_sub(c0) + 2, 0);
    }
    let bits = valid_bits(lo, hi);
    for (r, &ty) in yt.iter().enumerate().take(r1).skip(r0) {
        let row = r * gt_w;
        let k = match &bits {
            Some(b) => gt.select_valid(row + c0, row + c1, b, cols),
            None => gt.select(row + c0, row + c1, |v| valid(v as f64), cols),
        };
        for &i in &cols[..k] {
            let (c, gv) = (i - row, gt.at(i) as f64);
            let inv = 1.0 / sample_bilinear(value, pred_w, xt[c], ty);
            let d = match factor {
                Some(f) => inv * f,
                None => inv,
            };
            if !(d.is_finite() && d > 0.0) {
                return Err(invalid(
                    what,
                    format!("predicted depth {d} at row {r}, column {c} (inside the evaluation mask) is not finite and positive"),
                ));
            }
            g.push(gv);
            p.push(d as f64);
        }
    }
    if scratch.g.is_empty() {
        return Err(invalid(
            what,
            "no ground-truth pixel inside the evaluation mask".to_string(),
        ));
    }
    Ok(scale_and_score(opts, scratch))
}

/// The sizes of `(values, width, height)` agree (and the prediction is not empty).
fn check_sizes<G: Pixels + ?Sized, P: Pixels + ?Sized>(
    (gt, gt_w, gt_h): (&G, usize, usize),
    (pred, pred_w, pred_h): (&P, usize, usize),
    what: &str,
) -> Result<()> {
    if gt_w.checked_mul(gt_h) != Some(gt.count()) {
        return Err(Error::Shape(format!(
            "{what}: {} ground-truth values for {gt_w}x{gt_h}",
            gt.count()
        )));
    }
    if pred_w == 0 || pred_h == 0 || pred_w.checked_mul(pred_h) != Some(pred.count()) {
        return Err(invalid(
            what,
            format!(
                "prediction has {} values for {pred_w}x{pred_h}",
                pred.count()
            ),
        ));
    }
    Ok(())
}

/// Median scaling (when asked), the clip to [min_depth, max_depth] and the errors of the
/// masked pixel pairs `scratch.g`, `scratch.p`.
fn scale_and_score(opts: &EvalOptions, scratch: &mut EvalScratch) -> ImageResult {
    let (g, p) = (&scratch.g, &mut scratch.p);
    let scale = if opts.median_scaling {
        let sort = &mut scratch.sort;
        sort.clear();
        sort.extend_from_slice(g);
        let mg = median(sort);
        sort.clear();
        sort.extend_from_slice(p);
        mg / median(sort)
    } else {
        1.0
    };
    for v in p.iter_mut() {
        *v = (*v * scale).clamp(opts.min_depth, opts.max_depth);
    }
    ImageResult {
        errors: compute_errors(g, p),
        n_pixels: g.len(),
        scale,
    }
}

/// The mean over images (`np.array(errors).mean(0)`), with the number of images and pixels.
pub fn mean_errors(results: &[ImageResult]) -> (Errors, usize, usize) {
    let n = results.len().max(1) as f64;
    let mut m = Errors::default();
    let mut px = 0;
    for r in results {
        let e = &r.errors;
        m.abs_rel += e.abs_rel;
        m.sq_rel += e.sq_rel;
        m.rmse += e.rmse;
        m.rmse_log += e.rmse_log;
        m.a1 += e.a1;
        m.a2 += e.a2;
        m.a3 += e.a3;
        px += r.n_pixels;
    }
    let e = Errors {
        abs_rel: m.abs_rel / n,
        sq_rel: m.sq_rel / n,
        rmse: m.rmse / n,
        rmse_log: m.rmse_log / n,
        a1: m.a1 / n,
        a2: m.a2 / n,
        a3: m.a3 / n,
    };
    (e, results.len(), px)
}
