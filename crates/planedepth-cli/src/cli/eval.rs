//! The arguments of `planedepth eval` and the metric options they give.

use std::path::PathBuf;

use anyhow::Result;
use planedepth_core::metrics::{Crop, EvalOptions, PredKind};
use planedepth_core::postprocess::PostProcess;

use crate::cli::parse;
use crate::gt::Source;

/// Arguments of `planedepth eval`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("ground_pred").args(["pred_ground", "model"]).multiple(true)))]
pub struct EvalArgs {
    /// Ground truth: a directory of 2-D `.npy` (metres, 0 = missing) or an `.npz`. With
    /// --model: optional, named `NNNNNN` by split line (export-gt's output).
    #[arg(long, required_unless_present = "model")]
    pub gt: Option<PathBuf>,
    /// Predictions: a directory of 2-D `.npy` or an `.npz`, matched to the GT by name.
    #[arg(long, required_unless_present = "model", conflicts_with = "model")]
    pub pred: Option<PathBuf>,
    /// What the predictions hold (default: depth with --pred; disparity with --model, the
    /// PlaneDepth stereo protocol).
    #[arg(long, value_enum)]
    pub pred_kind: Option<PredKind>,
    /// Evaluated region.
    #[arg(long, value_enum, default_value = "eigen")]
    pub crop: Crop,
    /// Minimum depth (metres): GT must exceed it; predictions are clipped to it.
    #[arg(long, default_value_t = 1e-3, value_parser = parse::non_negative)]
    pub min_depth: f64,
    /// Maximum depth (metres): GT must be below it; predictions are clipped to it.
    #[arg(long, default_value_t = 80.0, value_parser = parse::positive)]
    pub max_depth: f64,
    /// Scale each prediction by median(gt)/median(pred) over the mask (monocular protocol).
    #[arg(long)]
    pub median_scaling: bool,
    /// Stereo baseline in metres (disparity predictions).
    #[arg(long, default_value_t = 0.54, value_parser = parse::positive)]
    pub baseline: f64,
    /// Focal length divided by image width (disparity predictions).
    #[arg(long, default_value_t = 0.58, value_parser = parse::positive)]
    pub fx_norm: f64,
    /// Write the mean metrics as JSON (`-`: to stdout, instead of the human report).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write one CSV row per image.
    #[arg(long)]
    pub per_image: Option<PathBuf>,
    /// Evaluate the images that work, list the ones that fail, exit non-zero.
    #[arg(long)]
    pub keep_going: bool,
    /// Predicted ground masks (with --gt-ground): a directory of `NAME.png` (8-bit, non-zero
    /// = ground) or `NAME.npy` (> 0.5 = ground), NAME the depth file name; `NAME_ground.png`
    /// (infer's output) is found too.
    #[arg(long, requires = "gt_ground", conflicts_with = "model")]
    pub pred_ground: Option<PathBuf>,
    /// True ground masks (with --pred-ground or --model), same layout, at the GT depth's
    /// size. With --model also the KITTI layout `DIR/<date>/<drive>/ground_mask/image_0c/`.
    #[arg(long, requires = "ground_pred")]
    pub gt_ground: Option<PathBuf>,

    /// Run this exported model on the split's frames and score them in one process.
    #[arg(long, requires_all = ["kitti_root", "split"], help_heading = "One command (--model)")]
    pub model: Option<PathBuf>,
    /// KITTI raw root holding the split's frames (`<date>/<drive>/image_02/data/`).
    #[arg(long, requires = "model", help_heading = "One command (--model)")]
    pub kitti_root: Option<PathBuf>,
    /// Split list (`date/drive frame side` per line), e.g. `splits/eigen/test_files.txt`.
    #[arg(long, requires = "model", help_heading = "One command (--model)")]
    pub split: Option<PathBuf>,
    /// Ground truth computed from the KITTI root when --gt is not given.
    #[arg(
        long,
        value_enum,
        requires = "model",
        conflicts_with = "gt",
        help_heading = "One command (--model)"
    )]
    pub gt_source: Option<Source>,
    /// Export the ground truth once into DIR/<split>-<source>-<hash>/ and reuse it.
    #[arg(
        long,
        value_name = "DIR",
        requires = "model",
        conflicts_with = "gt",
        help_heading = "One command (--model)"
    )]
    pub gt_cache: Option<PathBuf>,
    /// Root of the improved ground truth (default: the KITTI root).
    #[arg(long, requires = "model", help_heading = "One command (--model)")]
    pub improved_root: Option<PathBuf>,
    /// Improved-GT PNG value per metre: 256 (KITTI devkit); 255 is PlaneDepth's variant.
    #[arg(long, default_value_t = 256.0, value_parser = parse::positive_f32, help_heading = "One command (--model)")]
    pub png_scale: f32,
    /// Flip post-processing of the network output.
    #[arg(long, value_enum, default_value_t = PostProcess::None, help_heading = "One command (--model)")]
    pub post_process: PostProcess,
    /// Also write each prediction as DIR/NNNNNN.npy (and NNNNNN_ground.png with --gt-ground).
    #[arg(
        long,
        value_name = "DIR",
        requires = "model",
        help_heading = "One command (--model)"
    )]
    pub save_pred: Option<PathBuf>,
    /// Replace files already in --save-pred (default: refuse to run when one exists).
    #[arg(long, requires = "save_pred", help_heading = "One command (--model)")]
    pub overwrite: bool,
    /// Images per network call (default: 4 on the CPU, 16 on a GPU).
    #[arg(long, value_parser = parse::at_least_one, help_heading = "One command (--model)")]
    pub batch: Option<usize>,
    /// Threads for decoding, scoring and ONNX Runtime (default: all cores).
    #[arg(long, value_parser = parse::threads, help_heading = "One command (--model)")]
    pub threads: Option<usize>,
    /// Where the network runs: cpu, cuda[:N], tensorrt[:N], or auto (CUDA when it can be
    /// used, else the CPU, said on stderr). A GPU that cannot be used is an error, never a
    /// silent fall-back.
    #[arg(long, env = "PLANEDEPTH_DEVICE", default_value = "cpu", value_parser = parse::device, help_heading = "One command (--model)")]
    pub device: planedepth::Device,
    /// ONNX Runtime library (default: ORT_DYLIB_PATH, the repository's .venv, python3).
    #[arg(long, help_heading = "One command (--model)")]
    pub ort_lib: Option<PathBuf>,

    /// A previous `--json` output to gate against (exit 3 when a metric regresses).
    #[arg(long, value_name = "BASELINE.json", help_heading = "Regression gate")]
    pub baseline_metrics: Option<PathBuf>,
    /// Allowed worsening per metric, e.g. abs_rel=0.002,a1=0.003,ground_iou=0.005 (default:
    /// every metric both hold, allowance 0).
    #[arg(
        long,
        value_name = "METRIC=ALLOWANCE,...",
        requires = "baseline_metrics",
        help_heading = "Regression gate"
    )]
    pub max_regress: Option<String>,
    /// Write a markdown block for a CI job summary (metric row, deltas, pass/fail).
    #[arg(long, value_name = "FILE", help_heading = "Regression gate")]
    pub summary_md: Option<PathBuf>,
}

/// The metric options of the run (`--min-depth` < `--max-depth` or a usage error).
pub fn options(a: &EvalArgs) -> Result<EvalOptions> {
    if a.min_depth >= a.max_depth {
        return crate::exit::usage(format!(
            "need 0 <= --min-depth < --max-depth, got {} and {}",
            a.min_depth, a.max_depth
        ));
    }
    Ok(EvalOptions {
        pred_kind: match a.pred_kind {
            Some(kind) => kind,
            None if a.model.is_some() => PredKind::Disparity,
            None => PredKind::Depth,
        },
        crop: a.crop,
        min_depth: a.min_depth,
        max_depth: a.max_depth,
        median_scaling: a.median_scaling,
        baseline: a.baseline,
        fx_norm: a.fx_norm,
    })
}
