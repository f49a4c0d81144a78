//! The `--pred` path of `planedepth eval`: predictions read from files (a directory or an
//! `.npz`), matched by name to the ground truth and scored in parallel.

use anyhow::{bail, Result};
use planedepth_core::metrics::{self, Crop, EvalOptions, ImageResult, PredKind};
use planedepth_core::resize::axis_taps;
use planedepth_io::store::ArrayStore;
use rayon::prelude::*;

use super::ground::{self, GroundDirs};
use super::names::{self, Pair};
use super::{load, EvalArgs, GateInput, Scored, Scoring};
use crate::failures::Failures;

/// Pairs GT and prediction names ([`names`]); any name present on one side only is an
/// error. The predictions may carry infer's suffix ([`names::pred_suffix`]); it is returned
/// beside the pairs.
fn matched_names(gt: &ArrayStore, pred: &ArrayStore) -> Result<(Vec<Pair>, &'static str)> {
    let (g, p) = (gt.names()?, pred.names()?);
    let suffix = names::pred_suffix(&g, &p);
    let (pairs, only_g, only_p) = names::pairs(&g, &p, suffix);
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
    Ok((pairs, suffix))
}

/// Per-thread readers and buffers, reused across images.
struct Worker {
    gt: load::Side,
    pred: load::Side,
    scratch: metrics::EvalScratch,
}

/// The GT rows the crop keeps.
pub(super) fn crop_rows(opts: &EvalOptions, h: usize, w: usize) -> (usize, usize) {
    match opts.crop {
        Crop::Eigen => {
            let (r0, r1, _, _) = metrics::eigen_crop(h, w);
            (r0, r1.min(h))
        }
        Crop::None => (0, h),
    }
}

/// Scores a prediction held in any [`load::Values`] form against a loaded GT.
pub(super) fn score_values(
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
    pair: &Pair,
    w: &mut Worker,
    opts: &EvalOptions,
    ground: Option<&GroundDirs>,
) -> Result<Scored> {
    // The GT rows the crop keeps, then the prediction rows their resize taps read.
    let (name, gt_name) = (&pair.name, &pair.gt);
    let (gh, gw, gwin) =
        w.gt.load(gt_name, &format!("ground truth `{gt_name}`"), |h, w| {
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
    let pred_name = &pair.pred;
    let (ph, pw, pwin) = w
        .pred
        .load(pred_name, &format!("prediction `{name}`"), pred_rows)?;
    let what = format!("image `{name}`");
    let (g, p) = (w.gt.values((gh, gw), gwin), w.pred.values((ph, pw), pwin));
    let r = score_values(&g, (gw, gh), &p, (pw, ph), opts, &what, &mut w.scratch)?;
    let Some(dirs) = ground else {
        return Ok((r, None));
    };
    let pred = w.pred.decoded(pred_name, ph, pwin)?;
    let g = ground::evaluate(dirs, (gt_name, name), pred, (pw, ph), (gw, gh), opts)?;
    Ok((r, Some(g)))
}

/// The `--pred` path: predictions read from files.
pub(super) fn score_files(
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
            let both: Vec<(&str, &str)> = names
                .iter()
                .map(|p| (p.gt.as_str(), p.name.as_str()))
                .collect();
            d.check(&both)?;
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
            ok.push((name.name.clone(), r));
        }
    }
    Ok(Scoring {
        ok,
        failed,
        tried: names.len(),
        source: format!("`{}` against `{}`", pred_path.display(), gt_path.display()),
    })
}
