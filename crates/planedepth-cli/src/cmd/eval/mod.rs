//! `planedepth eval`: the Eigen protocol of monodepth2's `evaluate_depth.py` and PlaneDepth's
//! `evaluate_depth_HR.py` over a directory or `.npz` of
//! predictions, matched by name to a directory or `.npz` of ground truth.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::ValueEnum;
use planedepth_core::metrics::{self, Crop, EvalOptions, ImageResult, PredKind};
use planedepth_core::resize::axis_taps;
use rayon::prelude::*;

use crate::args::parse;
use crate::failures::Failures;
use crate::gate::{self, Doc, Gate};
use planedepth_core::postprocess::PostProcess;
use planedepth_io::store::ArrayStore;

mod ground;
mod load;
mod model;
mod report;
use ground::GroundDirs;
use planedepth_core::metrics::ground::GroundResult;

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
    pub pred_kind: Option<PredKindArg>,
    /// Evaluated region.
    #[arg(long, value_enum, default_value = "eigen")]
    pub crop: CropArg,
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
    pub gt_source: Option<GtSource>,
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
    /// Images per network call.
    #[arg(long, default_value_t = 4, value_parser = parse::at_least_one, help_heading = "One command (--model)")]
    pub batch: usize,
    /// Threads for decoding, scoring and ONNX Runtime (default: all cores).
    #[arg(long, value_parser = parse::threads, help_heading = "One command (--model)")]
    pub threads: Option<usize>,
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

/// `--gt-source`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum GtSource {
    /// Project the raw velodyne scans (Eigen raw).
    Velodyne,
    /// The KITTI depth annotations (`proj_depth/groundtruth`, Eigen improved).
    Improved,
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
    if a.min_depth >= a.max_depth {
        return crate::exit::usage(format!(
            "need 0 <= --min-depth < --max-depth, got {} and {}",
            a.min_depth, a.max_depth
        ));
    }
    Ok(EvalOptions {
        pred_kind: match a.pred_kind {
            Some(PredKindArg::Depth) => PredKind::Depth,
            Some(PredKindArg::Disparity) => PredKind::Disparity,
            None if a.model.is_some() => PredKind::Disparity,
            None => PredKind::Depth,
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

/// The suffixes `infer` gives its arrays (`NAME_depth.npy`, `NAME_disp.npy`), tried in this
/// order when the prediction names do not match the ground truth's as they are.
pub const INFER_SUFFIXES: [&str; 2] = ["_depth", "_disp"];

/// The suffix to append to a GT name to get its prediction's name: `""` when the names match
/// as they are, else the first of [`INFER_SUFFIXES`] that makes them match.
pub fn pred_suffix(
    g: &std::collections::BTreeSet<String>,
    p: &std::collections::BTreeSet<String>,
) -> &'static str {
    if g.is_subset(p) {
        return "";
    }
    INFER_SUFFIXES
        .into_iter()
        .find(|suffix| g.iter().all(|n| p.contains(&format!("{n}{suffix}"))))
        .unwrap_or("")
}

/// Matches GT and prediction names; any name present on one side only is an error. The
/// predictions may carry infer's suffix ([`pred_suffix`]); it is returned beside the names.
fn matched_names(gt: &ArrayStore, pred: &ArrayStore) -> Result<(Vec<String>, &'static str)> {
    let (g, p) = (gt.names()?, pred.names()?);
    let suffix = pred_suffix(&g, &p);
    let p: std::collections::BTreeSet<String> = if suffix.is_empty() {
        p
    } else {
        p.iter()
            .filter_map(|n| n.strip_suffix(suffix).map(str::to_string))
            .collect()
    };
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
    Ok((g.into_iter().collect(), suffix))
}

/// Per-thread readers and buffers, reused across images.
struct Worker {
    gt: load::Side,
    pred: load::Side,
    /// Appended to a GT name to get the prediction's (`_depth`/`_disp` for infer's arrays).
    pred_suffix: &'static str,
    scratch: metrics::EvalScratch,
}

/// One image's depth metrics and, with ground masks, its ground metrics.
type Scored = (ImageResult, Option<GroundResult>);

/// The GT rows the crop keeps.
fn crop_rows(opts: &EvalOptions, h: usize, w: usize) -> (usize, usize) {
    match opts.crop {
        Crop::Eigen => {
            let (r0, r1, _, _) = metrics::eigen_crop(h, w);
            (r0, r1.min(h))
        }
        Crop::None => (0, h),
    }
}

/// Scores a prediction held in any [`load::Values`] form against a loaded GT.
fn score_values(
    g: &load::Values<'_>,
    (gw, gh): (usize, usize),
    p: &load::Values<'_>,
    (pw, ph): (usize, usize),
    opts: &EvalOptions,
    what: &str,
    s: &mut metrics::EvalScratch,
) -> Result<ImageResult> {
    use load::Values::{Decoded, Rows};
    Ok(match (g, p) {
        (Rows(g), Rows(p)) => {
            metrics::evaluate_pixels_with((g, gw, gh), (p, pw, ph), opts, what, s)
        }
        (Rows(g), Decoded(p)) => {
            metrics::evaluate_pixels_with((g, gw, gh), (*p, pw, ph), opts, what, s)
        }
        (Decoded(g), Rows(p)) => {
            metrics::evaluate_pixels_with((*g, gw, gh), (p, pw, ph), opts, what, s)
        }
        (Decoded(g), Decoded(p)) => {
            metrics::evaluate_pixels_with((*g, gw, gh), (*p, pw, ph), opts, what, s)
        }
    }?)
}

fn eval_one(
    name: &str,
    w: &mut Worker,
    opts: &EvalOptions,
    ground: Option<&GroundDirs>,
) -> Result<Scored> {
    // The GT rows the crop keeps, then the prediction rows their resize taps read.
    let (gh, gw, gwin) = w.gt.load(name, &format!("ground truth `{name}`"), |h, w| {
        crop_rows(opts, h, w)
    })?;
    let (r0, r1) = crop_rows(opts, gh, gw);
    let pred_rows = |h: usize, _w: usize| {
        if ground.is_some() || r0 >= r1 {
            return (0, h);
        }
        let yt = axis_taps(h, gh);
        (yt[r0].0, yt[r1 - 1].1 + 1)
    };
    let pred_name = format!("{name}{}", w.pred_suffix);
    let (ph, pw, pwin) = w
        .pred
        .load(&pred_name, &format!("prediction `{name}`"), pred_rows)?;
    let what = format!("image `{name}`");
    let (g, p) = (w.gt.values((gh, gw), gwin), w.pred.values((ph, pw), pwin));
    let r = score_values(&g, (gw, gh), &p, (pw, ph), opts, &what, &mut w.scratch)?;
    let Some(dirs) = ground else {
        return Ok((r, None));
    };
    let pred = w.pred.decoded(&pred_name, ph, pwin)?;
    let g = ground::evaluate(dirs, name, pred, (pw, ph), (gw, gh), opts)?;
    Ok((r, Some(g)))
}

/// The baseline and allowances of the gate, read and checked before any work.
struct GateInput {
    base: Doc,
    allow: Option<Vec<(&'static str, f64)>>,
}

impl GateInput {
    fn load(args: &EvalArgs) -> Result<Option<GateInput>> {
        let allow = args
            .max_regress
            .as_deref()
            .map(gate::parse_allowances)
            .transpose()?;
        let Some(p) = &args.baseline_metrics else {
            return Ok(None);
        };
        let base = Doc::load(p, "--baseline-metrics")?;
        if let Some(a) = &allow {
            if let Some((m, _)) = a.iter().find(|(m, _)| base.get(m).is_none()) {
                bail!(
                    "--max-regress names `{m}`, which the baseline {} does not hold",
                    base.label
                );
            }
        }
        Ok(Some(GateInput { base, allow }))
    }

    /// Fails early when the run will evaluate another number of images.
    fn check_count(&self, n: usize) -> Result<()> {
        gate::check_same_set(&self.base, n as u64, None)
    }
}

/// What was scored: per image `(name, result)`, the failures (with --keep-going), the
/// number of images tried, and one line naming the inputs (for --summary-md).
struct Scoring {
    ok: Vec<(String, Scored)>,
    failed: Failures,
    tried: usize,
    source: String,
}

/// The `--pred` path: predictions read from files.
fn score_files(
    args: &EvalArgs,
    opts: &EvalOptions,
    gate_in: Option<&GateInput>,
) -> Result<Scoring> {
    let (Some(gt_path), Some(pred_path)) = (&args.gt, &args.pred) else {
        return crate::exit::usage("eval needs --gt and --pred, or --model");
    };
    let gt = ArrayStore::open(gt_path)?;
    let pred = ArrayStore::open(pred_path)?;
    let (names, pred_suffix) = matched_names(&gt, &pred)?;
    // infer's NAME_disp.npy holds disparities in input pixels: score them as such unless told.
    let disp_opts;
    let opts = if pred_suffix == "_disp" && args.pred_kind.is_none() {
        disp_opts = EvalOptions {
            pred_kind: PredKind::Disparity,
            ..*opts
        };
        &disp_opts
    } else {
        opts
    };
    if let Some(g) = gate_in {
        g.check_count(names.len())?;
    }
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
        _ => return crate::exit::usage("--pred-ground and --gt-ground must be given together"),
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
                    pred_suffix,
                    scratch: metrics::EvalScratch::default(),
                })
            },
            |worker, name| {
                let r = match worker {
                    Ok(w) => eval_one(name, w, opts, ground.as_ref()),
                    Err(e) => Err(anyhow::anyhow!("{e:#}")),
                };
                pb.inc(1);
                r
            },
        )
        .collect();
    pb.finish_and_clear();
    let mut ok = Vec::new();
    let mut failed = Failures::new(args.keep_going);
    for (name, r) in names.iter().zip(results) {
        if let Some(r) = failed.note(r)? {
            ok.push((name.clone(), r));
        }
    }
    Ok(Scoring {
        ok,
        failed,
        tried: names.len(),
        source: format!("`{}` against `{}`", pred_path.display(), gt_path.display()),
    })
}

/// Runs the command.
pub fn run(args: EvalArgs) -> Result<()> {
    let opts = options(&args)?;
    if args.model.is_none() && args.gt_ground.is_some() && args.pred_ground.is_none() {
        return crate::exit::usage("--pred-ground and --gt-ground must be given together");
    }
    let gate_in = GateInput::load(&args)?;
    let scoring = match &args.model {
        Some(m) => model::score(&args, m, &opts, gate_in.as_ref())?,
        None => score_files(&args, &opts, gate_in.as_ref())?,
    };
    let Scoring {
        ok,
        failed,
        tried,
        source,
    } = scoring;
    if ok.is_empty() {
        failed.print();
        bail!("no image could be evaluated");
    }
    let per: Vec<ImageResult> = ok.iter().map(|(_, (r, _))| *r).collect();
    let per_ground: Vec<GroundResult> = ok.iter().filter_map(|(_, (_, g))| *g).collect();
    let ground_summary = planedepth_core::metrics::ground::summarize(&per_ground);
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
    let value = serde_json::to_value(&summary).context("cannot serialise metrics")?;
    // Everything that can fail is checked before the first output file is written.
    let label = args
        .json
        .as_ref()
        .map_or("this run".to_string(), |p| p.display().to_string());
    let cur = Doc::from_json(&value, &label)?;
    let gate = match &gate_in {
        Some(g) => {
            gate::check_same_set(&g.base, n_images as u64, Some(n_pixels as u64))?;
            Some(Gate::new(&g.base, &cur, g.allow.as_deref())?)
        }
        None => None,
    };
    if let Some(p) = &args.per_image {
        report::write_per_image(p, &ok, ok.iter().any(|(_, (_, g))| g.is_some()))?;
    }
    let json_to_stdout = args.json.as_deref() == Some(std::path::Path::new("-"));
    if let Some(p) = args.json.as_ref().filter(|_| !json_to_stdout) {
        let text = serde_json::to_string_pretty(&summary).context("cannot serialise metrics")?;
        crate::atomic::write_atomic(p, format!("{text}\n").as_bytes())?;
    }
    if let Some(p) = &args.summary_md {
        let md = gate::eval_markdown(&source, &cur, gate.as_ref());
        crate::atomic::write_atomic(p, md.as_bytes())
            .with_context(|| format!("cannot write --summary-md {}", p.display()))?;
    }
    if json_to_stdout {
        // stdout holds only the JSON document; the gate's table goes to stderr.
        let text = serde_json::to_string_pretty(&summary).context("cannot serialise metrics")?;
        println!("{text}");
        if let Some(g) = &gate {
            eprint!("{}", g.text());
        }
    } else {
        let scales: Vec<f64> = per.iter().map(|r| r.scale).collect();
        report::print_report(&summary, &opts, &scales, ground_summary.as_ref());
        if let Some(g) = &gate {
            println!();
            print!("{}", g.text());
        }
    }
    failed.finish(|n| {
        format!("{n} of {tried} images failed; the metrics above cover the other {n_images}")
    })?;
    match gate {
        Some(g) => g.verdict(),
        None => Ok(()),
    }
}
