//! Ground-segmentation and ground-smoothness metrics for the paper's orthogonal-plane claim
//! (PlaneDepth §3.1 and Fig. "Predicted Ground": the ground planes give a segmented,
//! smooth ground): a predicted ground mask is compared with the true ground mask
//! (IoU, precision, recall), and the roughness of the predicted disparity is measured inside
//! the true ground region. These are not in the official code; they are this project's
//! measure of the claim (`planedepth eval --pred-ground --gt-ground`, docs/evaluation.md).
//!
//! All metrics are over every pixel of the frame: no Eigen crop and no depth-validity mask.

use crate::{Error, Result};

/// Pixel counts of one (predicted, true) mask pair: `|P|`, `|G|` and `|P ∩ G|`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MaskCounts {
    /// Predicted ground pixels `|P|`.
    pub pred: u64,
    /// True ground pixels `|G|`.
    pub gt: u64,
    /// Pixels in both `|P ∩ G|`.
    pub inter: u64,
}

/// `num / den`, or 1 when `den = 0` (an empty set is a perfect match).
fn ratio_or_one(num: u64, den: u64) -> f64 {
    if den == 0 {
        1.0
    } else {
        num as f64 / den as f64
    }
}

impl MaskCounts {
    /// Counts `pred` against `gt` (same length, row-major masks of one image).
    pub fn of(pred: &[bool], gt: &[bool]) -> Result<Self> {
        if pred.len() != gt.len() {
            return Err(Error::Shape(format!(
                "predicted ground mask has {} pixels, true ground mask {}",
                pred.len(),
                gt.len()
            )));
        }
        let mut c = MaskCounts::default();
        for (&p, &g) in pred.iter().zip(gt) {
            c.pred += u64::from(p);
            c.gt += u64::from(g);
            c.inter += u64::from(p & g);
        }
        Ok(c)
    }

    /// `|P ∪ G| = |P| + |G| − |P ∩ G|`.
    pub fn union(&self) -> u64 {
        self.pred + self.gt - self.inter
    }

    /// Sums the counts of several images (for the pooled IoU).
    pub fn add(&mut self, other: &MaskCounts) {
        self.pred += other.pred;
        self.gt += other.gt;
        self.inter += other.inter;
    }

    /// `|P ∩ G| / |P ∪ G|`; 1 when both masks are empty.
    pub fn iou(&self) -> f64 {
        ratio_or_one(self.inter, self.union())
    }

    /// `|P ∩ G| / |P|`; 1 when nothing is predicted as ground (no false positive).
    pub fn precision(&self) -> f64 {
        ratio_or_one(self.inter, self.pred)
    }

    /// `|P ∩ G| / |G|`; 1 when the image has no true ground.
    pub fn recall(&self) -> f64 {
        ratio_or_one(self.inter, self.gt)
    }
}

/// The source index of destination index `d` for nearest-neighbour resizing with pixel
/// centres aligned: `floor((d + 0.5)·src/dst)`, computed exactly in integers as
/// `((2d + 1)·src) div (2·dst)` (always `< src`). `src`, `dst` > 0.
pub fn nearest_index(d: usize, src: usize, dst: usize) -> usize {
    ((2 * d + 1) * src) / (2 * dst)
}

/// Resizes a row-major `src_h × src_w` mask to `dst_h × dst_w` with [`nearest_index`] on
/// both axes. Errors if a size is zero or `src.len() != src_w·src_h`.
pub fn resize_mask_nearest(
    src: &[bool],
    src_w: usize,
    src_h: usize,
    dst_w: usize,
    dst_h: usize,
) -> Result<Vec<bool>> {
    if src_w == 0 || src_h == 0 || dst_w == 0 || dst_h == 0 {
        return Err(Error::InvalidArgument(format!(
            "cannot resize a {src_w}x{src_h} mask to {dst_w}x{dst_h}: sizes must be positive"
        )));
    }
    if src_w.checked_mul(src_h) != Some(src.len()) {
        return Err(Error::Shape(format!(
            "{} mask values for a {src_w}x{src_h} image",
            src.len()
        )));
    }
    let cols: Vec<usize> = (0..dst_w).map(|c| nearest_index(c, src_w, dst_w)).collect();
    let mut out = Vec::with_capacity(dst_w * dst_h);
    for r in 0..dst_h {
        let row = &src[nearest_index(r, src_h, dst_h) * src_w..][..src_w];
        out.extend(cols.iter().map(|&c| row[c]));
    }
    Ok(out)
}

/// Ground roughness of one image: the mean, over the true-ground pixels `(r, c)` whose right
/// `(r, c+1)` and lower `(r+1, c)` neighbours are also true ground, of the L2 norm of the
/// forward-difference gradient of the predicted disparity `disp` (pixels):
/// `sqrt(dx² + dy²)` with `dx = D[r][c+1] − D[r][c]`, `dy = D[r+1][c] − D[r][c]`, in `f64`,
/// summed in row-major order. `disp` and `gt` are row-major `height × width`. Returns
/// `Ok(None)` when no pixel qualifies, and an error naming `what` if a disparity used is
/// not finite. A planar ramp `D = a·row + b·col` gives exactly `sqrt(a² + b²)`.
pub fn ground_roughness(
    disp: &[f64],
    gt: &[bool],
    width: usize,
    height: usize,
    what: &str,
) -> Result<Option<f64>> {
    let n = width.checked_mul(height);
    if n != Some(disp.len()) || n != Some(gt.len()) {
        return Err(Error::Shape(format!(
            "{what}: {} disparities and {} mask pixels for {width}x{height}",
            disp.len(),
            gt.len()
        )));
    }
    let (mut sum, mut count) = (0.0f64, 0u64);
    for r in 0..height.saturating_sub(1) {
        let (row, below) = (r * width, (r + 1) * width);
        for c in 0..width - 1 {
            let i = row + c;
            if !(gt[i] && gt[i + 1] && gt[below + c]) {
                continue;
            }
            let (d, dr, dd) = (disp[i], disp[i + 1], disp[below + c]);
            if !(d.is_finite() && dr.is_finite() && dd.is_finite()) {
                return Err(Error::InvalidValue {
                    what: what.to_string(),
                    msg: format!(
                        "predicted disparity near row {r}, column {c} (inside the true ground) is not finite"
                    ),
                });
            }
            let (dx, dy) = (dr - d, dd - d);
            sum += (dx * dx + dy * dy).sqrt();
            count += 1;
        }
    }
    Ok((count > 0).then(|| sum / count as f64))
}

/// The ground metrics of one image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundResult {
    /// The pixel counts (for pooling over images).
    pub counts: MaskCounts,
    /// [`MaskCounts::iou`].
    pub iou: f64,
    /// [`MaskCounts::precision`].
    pub precision: f64,
    /// [`MaskCounts::recall`].
    pub recall: f64,
    /// [`ground_roughness`]; `None` when no pixel qualifies.
    pub roughness: Option<f64>,
}

impl GroundResult {
    /// The metrics of one image from its masks (same size, row-major `height × width`) and
    /// its predicted disparity in pixels at that size.
    pub fn compute(
        pred_mask: &[bool],
        gt_mask: &[bool],
        disp: &[f64],
        width: usize,
        height: usize,
        what: &str,
    ) -> Result<Self> {
        let counts = MaskCounts::of(pred_mask, gt_mask)?;
        Ok(GroundResult {
            counts,
            iou: counts.iou(),
            precision: counts.precision(),
            recall: counts.recall(),
            roughness: ground_roughness(disp, gt_mask, width, height, what)?,
        })
    }
}

/// The summary over images: the means of the per-image IoU, precision and recall; the mean
/// roughness over the images that have one (`None` if none has); and the pooled IoU
/// `Σ|P ∩ G| / Σ|P ∪ G|` over all pixels of all images.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundSummary {
    /// Mean per-image IoU.
    pub iou: f64,
    /// Mean per-image precision.
    pub precision: f64,
    /// Mean per-image recall.
    pub recall: f64,
    /// Mean per-image roughness over the images with at least one qualifying pixel.
    pub roughness: Option<f64>,
    /// IoU of the pooled counts.
    pub iou_pooled: f64,
    /// Images with a roughness value.
    pub n_roughness: usize,
}

/// Summarises per-image results ([`GroundSummary`]); `None` for an empty list.
pub fn summarize(results: &[GroundResult]) -> Option<GroundSummary> {
    if results.is_empty() {
        return None;
    }
    let n = results.len() as f64;
    let mean = |f: fn(&GroundResult) -> f64| results.iter().map(f).sum::<f64>() / n;
    let mut pooled = MaskCounts::default();
    for r in results {
        pooled.add(&r.counts);
    }
    let rough: Vec<f64> = results.iter().filter_map(|r| r.roughness).collect();
    Some(GroundSummary {
        iou: mean(|r| r.iou),
        precision: mean(|r| r.precision),
        recall: mean(|r| r.recall),
        roughness: (!rough.is_empty()).then(|| rough.iter().sum::<f64>() / rough.len() as f64),
        iou_pooled: pooled.iou(),
        n_roughness: rough.len(),
    })
}

/// The predicted disparity in pixels at the ground-truth width, per ground-truth pixel, for
/// [`ground_roughness`]: the prediction (`pred_h × pred_w`) is brought to the GT size and to
/// a depth exactly as steps 1–2 of [`crate::metrics`] do it (`f32`: bilinear resize of the
/// disparity, or of `1/depth` for depth predictions, then `depth = 1/disp`, times
/// `baseline·fx_norm·pred_w` for disparities), then `D = baseline·fx_norm·gt_w / depth` in
/// `f64`. No median scaling and no clipping are applied.
pub fn pred_disparity_px(
    pred: &[f32],
    (pred_w, pred_h): (usize, usize),
    (gt_w, gt_h): (usize, usize),
    opts: &crate::metrics::EvalOptions,
) -> Result<Vec<f64>> {
    use crate::metrics::PredKind;
    let src: Vec<f32> = match opts.pred_kind {
        PredKind::Depth => pred.iter().map(|&v| 1.0 / v).collect(),
        PredKind::Disparity => pred.to_vec(),
    };
    let resized = crate::resize::resize_bilinear(&src, pred_w, pred_h, gt_w, gt_h)?;
    let factor = match opts.pred_kind {
        PredKind::Depth => None,
        PredKind::Disparity => Some((opts.baseline * opts.fx_norm * pred_w as f64) as f32),
    };
    let k = opts.baseline * opts.fx_norm * gt_w as f64;
    Ok(resized
        .iter()
        .map(|&s| {
            let inv = 1.0 / s;
            let depth = factor.map_or(inv, |f| inv * f);
            k / depth as f64
        })
        .collect())
}
