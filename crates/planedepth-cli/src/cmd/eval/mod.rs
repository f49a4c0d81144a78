//! `planedepth eval`: the Eigen protocol of monodepth2's `evaluate_depth.py` and PlaneDepth's
//! `evaluate_depth_HR.py` over a directory or `.npz` of
//! predictions, matched by name to a directory or `.npz` of ground truth.

use anyhow::{bail, Context, Result};
use planedepth_core::metrics::{self, ImageResult};

use crate::failures::Failures;
use crate::gate::{self, Doc, Gate};

mod files;
mod ground;
mod load;
mod model;
mod names;
mod paths;
mod report;
mod truth;
pub use crate::cli::eval::EvalArgs;
use files::{crop_rows, score_values};
pub use names::{pred_suffix, INFER_SUFFIXES};
use planedepth_core::metrics::ground::GroundResult;

/// One image's depth metrics and, with ground masks, its ground metrics.
type Scored = (ImageResult, Option<GroundResult>);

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
        for (m, _) in allow.iter().flatten() {
            gate::check_baseline_holds(&base, m)?;
        }
        if allow.is_none() && base.values.iter().all(|(_, v)| v.is_none()) {
            bail!(
                "--baseline-metrics {}: every metric is null: nothing to gate (a gate over no \
                 metric would pass on nothing)",
                base.label
            );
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

/// The run's summary from the per-image results.
fn summarise(ok: &[(String, Scored)]) -> (Summary, Option<metrics::ground::GroundSummary>) {
    let per: Vec<ImageResult> = ok.iter().map(|(_, (r, _))| *r).collect();
    let per_ground: Vec<GroundResult> = ok.iter().filter_map(|(_, (_, g))| *g).collect();
    let ground_summary = metrics::ground::summarize(&per_ground);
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
    (summary, ground_summary)
}

/// The files the run writes (`--per-image`, `--json FILE`, `--summary-md`), staged as
/// temporaries: they are moved into place together only when the run succeeds or the gate
/// fails (exit 3), and removed on any other error.
fn stage_files(
    args: &EvalArgs,
    s: &Scoring,
    summary: &Summary,
    cur: &Doc,
    gate: Option<&Gate>,
) -> Result<crate::atomic::Staged> {
    let mut staged = crate::atomic::Staged::default();
    if let Some(p) = &args.per_image {
        report::stage_per_image(
            &mut staged,
            p,
            &s.ok,
            s.ok.iter().any(|(_, (_, g))| g.is_some()),
        )?;
    }
    if let Some(p) = args
        .json
        .as_ref()
        .filter(|p| p.as_path() != std::path::Path::new("-"))
    {
        let text = serde_json::to_string_pretty(summary).context("cannot serialise metrics")?;
        staged.add(p, |w| {
            use std::io::Write;
            writeln!(w, "{text}").map_err(Into::into)
        })?;
    }
    if let Some(p) = &args.summary_md {
        let md = gate::eval_markdown(&s.source, cur, gate);
        staged
            .add(p, |w| {
                use std::io::Write;
                w.write_all(md.as_bytes()).map_err(Into::into)
            })
            .with_context(|| format!("cannot write --summary-md {}", p.display()))?;
    }
    Ok(staged)
}

/// Runs the command.
pub fn run(args: EvalArgs) -> Result<()> {
    let opts = crate::cli::eval::options(&args)?;
    if args.model.is_none() && args.gt_ground.is_some() && args.pred_ground.is_none() {
        return crate::exit::usage("--pred-ground and --gt-ground must be given together");
    }
    paths::check(&args)?;
    let gate_in = GateInput::load(&args)?;
    let scoring = match &args.model {
        Some(m) => model::score(&args, m, &opts, gate_in.as_ref())?,
        None => files::score_files(&args, &opts, gate_in.as_ref())?,
    };
    if scoring.ok.is_empty() {
        scoring.failed.print();
        bail!("no image could be evaluated");
    }
    let (summary, ground_summary) = summarise(&scoring.ok);
    let value = serde_json::to_value(&summary).context("cannot serialise metrics")?;
    // Everything that can fail is checked before the first output file is written.
    let label = args
        .json
        .as_ref()
        .map_or("this run".to_string(), |p| p.display().to_string());
    let cur = Doc::from_json(&value, &label)?;
    let (n_images, n_pixels) = (summary.n_images, summary.n_pixels);
    let gate = match &gate_in {
        Some(g) => {
            gate::check_same_set(&g.base, n_images as u64, Some(n_pixels as u64))?;
            Some(Gate::new(&g.base, &cur, g.allow.as_deref())?)
        }
        None => None,
    };
    let staged = stage_files(&args, &scoring, &summary, &cur, gate.as_ref())?;
    // Images that failed (--keep-going) make this an error: no file is written then.
    if scoring.failed.is_empty() {
        staged.commit()?;
    } else {
        drop(staged);
    }
    if args.json.as_deref() == Some(std::path::Path::new("-")) {
        // stdout holds only the JSON document; the gate's table goes to stderr.
        let text = serde_json::to_string_pretty(&summary).context("cannot serialise metrics")?;
        crate::stdout::print(format!("{text}\n"))?;
        if let Some(g) = &gate {
            crate::stdout::err_text(&g.text());
        }
    } else {
        let scales: Vec<f64> = scoring.ok.iter().map(|(_, (r, _))| r.scale).collect();
        let mut text = report::report(&summary, &opts, &scales, ground_summary.as_ref());
        if let Some(g) = &gate {
            text.push('\n');
            text.push_str(&g.text());
        }
        crate::stdout::print(text)?;
    }
    let tried = scoring.tried;
    scoring.failed.finish(|n| {
        format!("{n} of {tried} images failed; the metrics above cover the other {n_images}")
    })?;
    match gate {
        Some(g) => g.verdict(),
        None => Ok(()),
    }
}
