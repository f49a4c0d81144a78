//! `planedepth eval`: the Eigen protocol of monodepth2's `evaluate_depth.py` and PlaneDepth's
//! `evaluate_depth_HR.py` (official-implementation.md §9) over a directory or `.npz` of
//! predictions, matched by name to a directory or `.npz` of ground truth.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::ValueEnum;
use planedepth_core::metrics::{self, Crop, EvalOptions, ImageResult, PredKind};
use planedepth_core::resize::axis_taps;
use rayon::prelude::*;

use crate::arrays::ArrayStore;

mod ground;
mod load;
mod report;
use ground::GroundDirs;
use planedepth_core::ground_metrics::GroundResult;

/// `--pred-kind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PredKindArg {
    /// Metric depth in metres.
    Depth,
    /// Disparity in pixels at the prediction's own width.
    Disparity,
}

/// `--crop`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CropArg {
    /// Garg/Eigen crop.
    Eigen,
    /// Whole image.
    None,
}

/// Arguments of `planedepth eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// Ground truth: a directory of 2-D `.npy` (metres, 0 = missing) or an `.npz`.
    #[arg(long)]
    pub gt: PathBuf,
    /// Predictions: a directory of 2-D `.npy` or an `.npz`, matched to the GT by name.
    #[arg(long)]
    pub pred: PathBuf,
    /// What the predictions hold.
    #[arg(long, value_enum, default_value = "depth")]
    pub pred_kind: PredKindArg,
    /// Evaluated region.
    #[arg(long, value_enum, default_value = "eigen")]
    pub crop: CropArg,
    /// Minimum depth (metres): GT must exceed it; predictions are clipped to it.
    #[arg(long, default_value_t = 1e-3)]
    pub min_depth: f64,
    /// Maximum depth (metres): GT must be below it; predictions are clipped to it.
    #[arg(long, default_value_t = 80.0)]
    pub max_depth: f64,
    /// Scale each prediction by median(gt)/median(pred) over the mask (monocular protocol).
    #[arg(long)]
    pub median_scaling: bool,
    /// Stereo baseline in metres (disparity predictions).
    #[arg(long, default_value_t = 0.54)]
    pub baseline: f64,
    /// Focal length divided by image width (disparity predictions).
    #[arg(long, default_value_t = 0.58)]
    pub fx_norm: f64,
    /// Write the mean metrics as JSON.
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
    #[arg(long, requires = "gt_ground")]
    pub pred_ground: Option<PathBuf>,
    /// True ground masks (with --pred-ground), same layout, at the GT depth's size.
    #[arg(long, requires = "pred_ground")]
    pub gt_ground: Option<PathBuf>,
}

/// The `--json` document (keys are a contract).
#[derive(Debug, serde::Serialize)]
struct Summary {
    abs_rel: f64,
    sq_rel: f64,
    rmse: f64,
    rmse_log: f64,
    a1: f64,
    a2: f64,
    a3: f64,
    n_images: usize,
    n_pixels: usize,
    #[serde(flatten)]
    ground: Option<ground::GroundJson>,
}

fn options(a: &EvalArgs) -> Result<EvalOptions> {
    if !(a.min_depth.is_finite()
        && a.max_depth.is_finite()
        && 0.0 <= a.min_depth
        && a.min_depth < a.max_depth)
    {
        bail!(
            "need 0 <= --min-depth < --max-depth, got {} and {}",
            a.min_depth,
            a.max_depth
        );
    }
    if !(a.baseline > 0.0 && a.fx_norm > 0.0 && a.baseline.is_finite() && a.fx_norm.is_finite()) {
        bail!("--baseline and --fx-norm must be positive");
    }
    Ok(EvalOptions {
        pred_kind: match a.pred_kind {
            PredKindArg::Depth => PredKind::Depth,
            PredKindArg::Disparity => PredKind::Disparity,
        },
        crop: match a.crop {
            CropArg::Eigen => Crop::Eigen,
            CropArg::None => Crop::None,
        },
        min_depth: a.min_depth,
        max_depth: a.max_depth,
        median_scaling: a.median_scaling,
        baseline: a.baseline,
        fx_norm: a.fx_norm,
    })
}

/// Matches GT and prediction names; any name present on one side only is an error.
fn matched_names(gt: &ArrayStore, pred: &ArrayStore) -> Result<Vec<String>> {
    let (g, p) = (gt.names()?, pred.names()?);
    let only = |a: &std::collections::BTreeSet<String>, b: &std::collections::BTreeSet<String>| {
        a.difference(b).cloned().collect::<Vec<_>>()
    };
    let (only_g, only_p) = (only(&g, &p), only(&p, &g));
    if !only_g.is_empty() || !only_p.is_empty() {
        let show = |v: &[String]| {
            let mut s = v.iter().take(5).cloned().collect::<Vec<_>>().join(", ");
            if v.len() > 5 {
                s.push_str(&format!(", ... ({} in all)", v.len()));
            }
            s
        };
        let mut msg = String::from("ground truth and predictions do not match by name:");
        if !only_g.is_empty() {
            msg.push_str(&format!(
                "\n  only in {}: {}",
                gt.path().display(),
                show(&only_g)
            ));
        }
        if !only_p.is_empty() {
            msg.push_str(&format!(
                "\n  only in {}: {}",
                pred.path().display(),
                show(&only_p)
            ));
        }
        bail!(msg);
    }
    Ok(g.into_iter().collect())
}

/// Per-thread readers and buffers, reused across images.
struct Worker {
    gt: load::Side,
    pred: load::Side,
    scratch: metrics::EvalScratch,
}

/// One image's depth metrics and, with ground masks, its ground metrics.
type Scored = (ImageResult, Option<GroundResult>);

fn eval_one(
    name: &str,
    w: &mut Worker,
    opts: &EvalOptions,
    ground: Option<&GroundDirs>,
) -> Result<Scored> {
    // The GT rows the crop keeps, then the prediction rows their resize taps read.
    let crop_rows = |h: usize, w: usize| match opts.crop {
        Crop::Eigen => {
            let (r0, r1, _, _) = metrics::eigen_crop(h, w);
            (r0, r1.min(h))
        }
        Crop::None => (0, h),
    };
    let (gh, gw, gwin) =
        w.gt.load(name, &format!("ground truth `{name}`"), crop_rows)?;
    let (r0, r1) = crop_rows(gh, gw);
    let pred_rows = |h: usize, _w: usize| {
        if ground.is_some() || r0 >= r1 {
            return (0, h);
        }
        let yt = axis_taps(h, gh);
        (yt[r0].0, yt[r1 - 1].1 + 1)
    };
    let (ph, pw, pwin) = w
        .pred
        .load(name, &format!("prediction `{name}`"), pred_rows)?;
    let what = format!("image `{name}`");
    let s = &mut w.scratch;
    let (g, p) = (w.gt.values((gh, gw), gwin), w.pred.values((ph, pw), pwin));
    use load::Values::{Decoded, Rows};
    let r = match (&g, &p) {
        (Rows(g), Rows(p)) => {
            metrics::evaluate_pixels_with((g, gw, gh), (p, pw, ph), opts, &what, s)
        }
        (Rows(g), Decoded(p)) => {
            metrics::evaluate_pixels_with((g, gw, gh), (*p, pw, ph), opts, &what, s)
        }
        (Decoded(g), Rows(p)) => {
            metrics::evaluate_pixels_with((*g, gw, gh), (p, pw, ph), opts, &what, s)
        }
        (Decoded(g), Decoded(p)) => {
            metrics::evaluate_pixels_with((*g, gw, gh), (*p, pw, ph), opts, &what, s)
        }
    };
    let r = r?;
    let Some(dirs) = ground else {
        return Ok((r, None));
    };
    let pred = w.pred.decoded(name, ph, pwin)?;
    let g = ground::evaluate(dirs, name, pred, (pw, ph), (gw, gh), opts)?;
    Ok((r, Some(g)))
}

/// Runs the command.
pub fn run(args: EvalArgs) -> Result<()> {
    let opts = options(&args)?;
    let gt = ArrayStore::open(&args.gt)?;
    let pred = ArrayStore::open(&args.pred)?;
    let names = matched_names(&gt, &pred)?;
    let ground = match (&args.pred_ground, &args.gt_ground) {
        (Some(p), Some(g)) => {
            let d = GroundDirs {
                pred: p.clone(),
                gt: g.clone(),
            };
            d.check(&names)?;
            Some(d)
        }
        (None, None) => None,
        _ => bail!("--pred-ground and --gt-ground must be given together"),
    };
    let pb = crate::progress::bar(names.len() as u64, "eval");
    let results: Vec<Result<Scored>> = names
        .par_iter()
        .with_min_len(8)
        .map_init(
            || -> Result<Worker> {
                Ok(Worker {
                    gt: load::Side::new(gt.reader()?),
                    pred: load::Side::new(pred.reader()?),
                    scratch: metrics::EvalScratch::default(),
                })
            },
            |worker, name| {
                let r = match worker {
                    Ok(w) => eval_one(name, w, &opts, ground.as_ref()),
                    Err(e) => Err(anyhow::anyhow!("{e:#}")),
                };
                pb.inc(1);
                r
            },
        )
        .collect();
    pb.finish_and_clear();
    let mut ok: Vec<(&String, Scored)> = Vec::new();
    let mut failed = Vec::new();
    for (name, r) in names.iter().zip(results) {
        match r {
            Ok(r) => ok.push((name, r)),
            Err(e) if args.keep_going => failed.push(format!("{e:#}")),
            Err(e) => return Err(e),
        }
    }
    if ok.is_empty() {
        bail!("no image could be evaluated");
    }
    let per: Vec<ImageResult> = ok.iter().map(|(_, (r, _))| *r).collect();
    let per_ground: Vec<GroundResult> = ok.iter().filter_map(|(_, (_, g))| *g).collect();
    let ground_summary = planedepth_core::ground_metrics::summarize(&per_ground);
    let (m, n_images, n_pixels) = metrics::mean_errors(&per);
    let summary = Summary {
        abs_rel: m.abs_rel,
        sq_rel: m.sq_rel,
        rmse: m.rmse,
        rmse_log: m.rmse_log,
        a1: m.a1,
        a2: m.a2,
        a3: m.a3,
        n_images,
        n_pixels,
        ground: ground_summary.map(ground::GroundJson::from),
    };
    if let Some(p) = &args.per_image {
        report::write_per_image(p, &ok, ground.is_some())?;
    }
    if let Some(p) = &args.json {
        let text = serde_json::to_string_pretty(&summary).context("cannot serialise metrics")?;
        crate::atomic::write_atomic(p, format!("{text}\n").as_bytes())?;
    }
    let scales: Vec<f64> = per.iter().map(|r| r.scale).collect();
    report::print_report(&summary, &opts, &scales, ground_summary.as_ref());
    if !failed.is_empty() {
        for f in &failed {
            eprintln!("failed: {f}");
        }
        bail!(
            "{} of {} images failed; the metrics above cover the other {n_images}",
            failed.len(),
            names.len()
        );
    }
    Ok(())
}
