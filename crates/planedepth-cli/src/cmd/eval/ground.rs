//! `planedepth eval --pred-ground DIR --gt-ground DIR`: the ground metrics of
//! [`planedepth_core::metrics::ground`] (IoU, precision, recall, roughness) per image, with
//! the masks found by the depth files' names.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use planedepth_core::metrics::ground::{self as ground_metrics, GroundResult, GroundSummary};
use planedepth_core::metrics::EvalOptions;
use planedepth_io::image::{decode_mask_npy, decode_mask_png};
use planedepth_io::Grid;

/// The two mask directories.
#[derive(Debug, Clone)]
pub struct GroundDirs {
    /// Predicted masks (`--pred-ground`).
    pub pred: PathBuf,
    /// True masks (`--gt-ground`).
    pub gt: PathBuf,
}

/// The file names tried for image `name`, in order.
fn candidates(name: &str) -> [String; 4] {
    [
        format!("{name}.png"),
        format!("{name}.npy"),
        format!("{name}_ground.png"),
        format!("{name}_ground.npy"),
    ]
}

/// The mask file of image `name` in `dir`: the first of `NAME.png`, `NAME.npy`,
/// `NAME_ground.png`, `NAME_ground.npy` that exists.
pub fn find_mask(dir: &Path, name: &str) -> Option<PathBuf> {
    candidates(name)
        .iter()
        .map(|c| dir.join(c))
        .find(|p| p.is_file())
}

impl GroundDirs {
    /// Checks that both directories exist and hold a mask for every image, named
    /// `(ground truth, prediction)`; the error lists the names without one.
    pub fn check(&self, names: &[(&str, &str)]) -> Result<()> {
        for (flag, dir, side) in [
            ("--pred-ground", &self.pred, 1),
            ("--gt-ground", &self.gt, 0),
        ] {
            if !dir.is_dir() {
                bail!("{flag} {}: not a directory", dir.display());
            }
            let missing: Vec<&str> = names
                .iter()
                .map(|&(g, p)| if side == 0 { g } else { p })
                .filter(|n| find_mask(dir, n).is_none())
                .collect();
            if let Some(first) = missing.first() {
                let mut list = missing
                    .iter()
                    .take(5)
                    .copied()
                    .collect::<Vec<_>>()
                    .join(", ");
                if missing.len() > 5 {
                    list.push_str(&format!(", ... ({} in all)", missing.len()));
                }
                bail!(
                    "{flag} {}: no ground mask for {list} (looked for {} and the .npy / _ground variants)",
                    dir.display(),
                    dir.join(format!("{first}.png")).display()
                );
            }
        }
        Ok(())
    }
}

/// A ground mask (`true` = ground).
pub type Mask = Grid<bool>;

/// Reads a mask file: an 8-bit grayscale PNG (non-zero = ground) or a 2-D `.npy` of bool,
/// uint8, float32 or float64 (`> 0.5` = ground). Errors name the file.
pub fn read_mask(path: &Path) -> Result<Mask> {
    let what = path.display().to_string();
    let bytes = planedepth_io::regular::read(path, planedepth_io::regular::MAX_ARRAY_BYTES)?;
    let is_npy = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npy"));
    Ok(if is_npy {
        decode_mask_npy(&bytes, &what)?
    } else {
        decode_mask_png(&bytes, &what)?
    })
}

/// The ground metrics of image `name` (its true mask found by `gt_name`, its predicted one by
/// `name`): `pred` is its decoded prediction (`pred_w × pred_h`), the GT depth is
/// `gt_w × gt_h`, which the true mask must match; the predicted mask is resized to it by
/// nearest neighbour if needed.
pub fn evaluate(
    dirs: &GroundDirs,
    (gt_name, name): (&str, &str),
    pred: &[f32],
    pred_size: (usize, usize),
    gt_size: (usize, usize),
    opts: &EvalOptions,
) -> Result<GroundResult> {
    let locate = |dir: &Path, name: &str| {
        find_mask(dir, name).with_context(|| {
            format!(
                "{}: no ground mask for `{name}` (it disappeared?)",
                dir.display()
            )
        })
    };
    let (gt_path, pred_path) = (locate(&dirs.gt, gt_name)?, locate(&dirs.pred, name)?);
    score(
        name,
        &gt_path,
        || read_mask(&pred_path),
        pred,
        pred_size,
        gt_size,
        opts,
    )
}

/// [`evaluate`] with the true mask's file and the predicted mask given (read by
/// `pred_mask` after the true mask has been read and checked).
pub fn score(
    name: &str,
    gt_path: &Path,
    pred_mask: impl FnOnce() -> Result<Mask>,
    pred: &[f32],
    pred_size: (usize, usize),
    (gt_w, gt_h): (usize, usize),
    opts: &EvalOptions,
) -> Result<GroundResult> {
    let Grid {
        data: gt_mask,
        width: mw,
        height: mh,
    } = read_mask(gt_path)?;
    if (mw, mh) != (gt_w, gt_h) {
        bail!(
            "{}: shape mismatch: the true ground mask is {mw}x{mh} but the ground-truth depth of `{name}` is {gt_w}x{gt_h}",
            gt_path.display()
        );
    }
    let Grid {
        data: mut pred_mask,
        width: pw,
        height: ph,
    } = pred_mask()?;
    if (pw, ph) != (gt_w, gt_h) {
        pred_mask = ground_metrics::resize_mask_nearest(&pred_mask, pw, ph, gt_w, gt_h)?;
    }
    let what = format!("image `{name}`");
    let disp = ground_metrics::pred_disparity_px(pred, pred_size, (gt_w, gt_h), opts)
        .with_context(|| what.clone())?;
    Ok(GroundResult::compute(
        &pred_mask, &gt_mask, &disp, gt_w, gt_h, &what,
    )?)
}

/// The ground keys of the `--json` document (a contract).
#[derive(Debug, serde::Serialize)]
pub struct GroundJson {
    /// Mean per-image IoU.
    pub ground_iou: f64,
    /// Mean per-image precision.
    pub ground_precision: f64,
    /// Mean per-image recall.
    pub ground_recall: f64,
    /// Mean per-image roughness (`null` when no image has a pixel that qualifies).
    pub ground_roughness: Option<f64>,
    /// IoU over all pixels of all images.
    pub ground_iou_pooled: f64,
}

impl From<GroundSummary> for GroundJson {
    fn from(s: GroundSummary) -> Self {
        GroundJson {
            ground_iou: s.iou,
            ground_precision: s.precision,
            ground_recall: s.recall,
            ground_roughness: s.roughness,
            ground_iou_pooled: s.iou_pooled,
        }
    }
}

/// The per-image CSV header columns added by the ground metrics.
pub const CSV_COLUMNS: &str = ",ground_iou,ground_precision,ground_recall,ground_roughness,ground_pred_pixels,ground_gt_pixels,ground_inter_pixels";

/// The per-image CSV cells matching [`CSV_COLUMNS`] (an empty roughness when none).
pub fn csv_cells(r: &GroundResult) -> String {
    let rough = r.roughness.map(|v| v.to_string()).unwrap_or_default();
    format!(
        ",{},{},{},{rough},{},{},{}",
        r.iou, r.precision, r.recall, r.counts.pred, r.counts.gt, r.counts.inter
    )
}
