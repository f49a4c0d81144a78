//! `planedepth eval --model M.onnx --kitti-root ROOT --split SPLIT`: the network runs on the
//! split's frames and every frame is scored as its batch comes out, in one process, with no
//! prediction files. It is the same prediction as `infer` (the library's stream, the same
//! resize to the input size, the same default KITTI camera), the same ground truth as
//! `export-gt` (the same per-frame functions of [`crate::gt`], or its files) and the same
//! metric functions as `eval --pred`, so its numbers equal the three-step path infer →
//! export-gt → eval bit for bit (tests/test_eval_model.py).

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{anyhow, bail, Context, Result};
use planedepth::{
    Camera, Image, Job, Maps, Prediction, Predictor, RuntimeOptions, Stage, StageTimes,
    StreamOptions,
};
use planedepth_core::kitti::{self, SplitEntry};
use planedepth_core::metrics::{self, EvalOptions, PredKind};

use super::truth::{truth, Truth};
use super::{crop_rows, ground, load, score_values, EvalArgs, GateInput, Scored, Scoring};
use crate::decode::IMAGE_EXTENSIONS;
use crate::gt::{self, Source};
use crate::render::{self, OutputKind};

/// One split line to score: its index (the array name `NNNNNN`) and its image.
struct SplitFrame {
    index: usize,
    path: PathBuf,
}

/// Per-worker buffers, reused across frames (made on a worker's first frame).
#[derive(Default)]
struct Worker {
    gt: Option<load::Side>,
    export: gt::Scratch,
    scratch: metrics::EvalScratch,
}

/// The array name of split line `i` (0-based), as `export-gt` writes it.
pub(super) fn name_of(i: usize) -> String {
    format!("{i:06}")
}

/// The image of split entry `e`: `ROOT/<date>/<drive>/image_0c/data/<frame>.{png,jpg,jpeg}`.
fn image_path(root: &Path, e: &SplitEntry) -> std::result::Result<PathBuf, PathBuf> {
    let base = root
        .join(&e.folder)
        .join(e.side.image_dir())
        .join("data")
        .join(e.frame_name());
    IMAGE_EXTENSIONS
        .iter()
        .map(|x| base.with_extension(x))
        .find(|p| p.is_file())
        .ok_or_else(|| base.with_extension("png"))
}

/// The true ground mask of split line `i`: `DIR/NNNNNN{.png,.npy,_ground.png,_ground.npy}`,
/// else the KITTI layout `DIR/<date>/<drive>/ground_mask/image_0c/<frame>.png`.
fn gt_mask_path(dir: &Path, i: usize, e: &SplitEntry) -> Option<PathBuf> {
    ground::find_mask(dir, &name_of(i)).or_else(|| {
        let p = dir
            .join(&e.folder)
            .join("ground_mask")
            .join(e.side.image_dir())
            .join(format!("{}.png", e.frame_name()));
        p.is_file().then_some(p)
    })
}

/// Everything the per-frame sink needs.
struct Ctx<'a> {
    opts: &'a EvalOptions,
    truth: &'a Truth,
    split: &'a [SplitEntry],
    gt_masks: Option<&'a [PathBuf]>,
    save_pred: Option<&'a Path>,
    /// The `--gt-cache` folder in use: its entries must have each frame's size.
    cache: Option<PathBuf>,
    results: Mutex<Vec<Option<Scored>>>,
    progress: &'a indicatif::ProgressBar,
    network_size: (usize, usize),
}

impl Job for Ctx<'_> {
    type Item = SplitFrame;
    type Error = anyhow::Error;
    type State = Worker;

    fn load(&self, item: &SplitFrame) -> Result<Image> {
        let image = crate::decode::read_image(&item.path)?;
        let (mw, mh) = self.network_size;
        crate::frame_warnings::aspect(&item.path, image.width, image.height, mw, mh);
        Ok(image)
    }

    fn done(
        &self,
        w: &mut Worker,
        item: &SplitFrame,
        _: &Image,
        prediction: Prediction,
        times: &StageTimes,
    ) -> Result<()> {
        // infer's default camera (no --intrinsics / --calib): the KITTI stereo convention.
        let (iw, ih) = (prediction.input_width, prediction.input_height);
        crate::frame_warnings::kitti_focal(&Camera::Kitti, &item.path, iw, ih);
        self.frame_done(w, item.index, prediction, times)
    }

    fn progress(&self, finished: u64) {
        self.progress.inc(finished);
    }
}

impl Ctx<'_> {
    /// Resizes frame `idx`'s prediction to its input, scores it and stores its result.
    fn frame_done(
        &self,
        w: &mut Worker,
        idx: usize,
        prediction: Prediction,
        times: &StageTimes,
    ) -> Result<()> {
        let name = name_of(idx);
        if w.gt.is_none() {
            if let Truth::Store(s) = self.truth {
                w.gt = Some(load::Side::new(s.reader()?));
            }
        }
        let ground_wanted = self.gt_masks.is_some();
        let maps = Maps {
            ground: ground_wanted,
            confidence: false,
        };
        let full = times.time(Stage::Compose, || prediction.at_input_size(maps))?;
        let pred: &[f32] = match self.opts.pred_kind {
            PredKind::Depth => &full.depth_m,
            PredKind::Disparity => &full.disparity,
        };
        let (pw, ph) = (full.width, full.height);
        if let Some(dir) = self.save_pred {
            let npy = planedepth_io::npy::encode_f32(&[ph, pw], pred)?;
            crate::atomic::write_atomic(&dir.join(format!("{name}.npy")), &npy)?;
            if ground_wanted {
                let frame = render::Frame::new(&full, &[]);
                let png = render::encode(OutputKind::Ground, &frame, "", &Default::default())?;
                crate::atomic::write_atomic(&dir.join(format!("{name}_ground.png")), &png)?;
            }
        }
        let scored = self.score(idx, &name, pred, (pw, ph), &full.ground_prob, w)?;
        let mut results = self
            .results
            .lock()
            .map_err(|_| anyhow!("a worker panicked"))?;
        if let Some(slot) = results.get_mut(idx) {
            *slot = Some(scored);
        }
        Ok(())
    }

    fn score(
        &self,
        idx: usize,
        name: &str,
        pred: &[f32],
        (pw, ph): (usize, usize),
        ground_prob: &[f32],
        w: &mut Worker,
    ) -> Result<Scored> {
        let what = format!("image `{name}`");
        let p = load::Values::Decoded(pred);
        let (r, (gw, gh)) = match (self.truth, w.gt.as_mut()) {
            (Truth::Store(_), Some(side)) => {
                let opts = self.opts;
                let label = format!("ground truth `{name}`");
                let (gh, gw, gwin) = side.load(name, &label, |h, w| crop_rows(opts, h, w))?;
                if let Some(dir) = &self.cache {
                    if (gw, gh) != (pw, ph) {
                        bail!(
                            "--gt-cache {}: entry `{name}` is {gw}x{gh} but its frame is                              {pw}x{ph}: the cache does not belong to these frames; remove it                              to export it again",
                            dir.display()
                        );
                    }
                }
                let g = side.values((gh, gw), gwin);
                let r = score_values(&g, (gw, gh), &p, (pw, ph), opts, &what, &mut w.scratch)?;
                (r, (gw, gh))
            }
            (Truth::Memory(frames), _) => {
                let e = self
                    .split
                    .get(idx)
                    .with_context(|| format!("internal: no split line {idx}"))?;
                let (gh, gw) = frames.frame(idx, e, &mut w.export)?;
                let g = load::Values::Decoded(&w.export.depth);
                let r = score_values(&g, (gw, gh), &p, (pw, ph), self.opts, &what, &mut w.scratch)?;
                (r, (gw, gh))
            }
            (Truth::Store(_), None) => bail!("internal: no ground-truth reader"),
        };
        let Some(masks) = self.gt_masks else {
            return Ok((r, None));
        };
        let gt_path = masks
            .get(idx)
            .with_context(|| format!("internal: no ground mask for {name}"))?;
        let pred_mask = || {
            Ok(planedepth_io::Grid {
                width: pw,
                height: ph,
                data: ground_prob.iter().map(|&g| g > 0.5).collect(),
            })
        };
        let g = ground::score(
            name,
            gt_path,
            pred_mask,
            pred,
            (pw, ph),
            (gw, gh),
            self.opts,
        )?;
        Ok((r, Some(g)))
    }
}

/// Runs `--model` on the split and scores every frame.
pub(super) fn score(
    args: &EvalArgs,
    model: &Path,
    opts: &EvalOptions,
    gate_in: Option<&GateInput>,
) -> Result<Scoring> {
    let (Some(root), Some(split_path)) = (&args.kitti_root, &args.split) else {
        return crate::exit::usage("--model needs --kitti-root and --split");
    };
    let split_name = split_path.display().to_string();
    let text = planedepth_io::regular::read_text(split_path)
        .with_context(|| format!("cannot read --split {split_name}"))?;
    let split = kitti::parse_split(&text, &split_name)?;
    if split.is_empty() {
        bail!("{split_name}: the split list is empty");
    }
    if let Some(g) = gate_in {
        g.check_count(split.len())?;
    }
    let items = split_items(root, &split, &split_name)?;
    let gt_masks = match &args.gt_ground {
        None => None,
        Some(dir) => Some(gt_mask_paths(dir, &split)?),
    };
    super::paths::check_save_pred(args, split.len(), gt_masks.is_some())?;
    let (truth, cache_in_use) = truth(args, root, split_path, &split)?;

    let threads = crate::threads::init(args.threads);
    let runtime = RuntimeOptions {
        ort_lib: args.ort_lib.clone(),
        device: args.device,
        ..RuntimeOptions::with_threads(threads)
    };
    let predictor = Predictor::open(model, &runtime)?;
    let device = crate::frame_warnings::device_choice(&predictor, args.device)?;
    if let Some(dir) = &args.save_pred {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("--save-pred {}: cannot create it", dir.display()))?;
    }
    let pb = crate::progress::bar(items.len() as u64, "eval");
    let ctx = Ctx {
        opts,
        truth: &truth,
        split: &split,
        gt_masks: gt_masks.as_deref(),
        save_pred: args.save_pred.as_deref(),
        cache: cache_in_use,
        results: Mutex::new(vec![None; split.len()]),
        progress: &pb,
        network_size: predictor.network_size(),
    };
    let stream = StreamOptions {
        batch: args
            .batch
            .unwrap_or(crate::cli::parse::default_batch(device)),
        keep_going: args.keep_going,
        post_process: args.post_process,
        camera: Camera::Kitti,
        fit: planedepth::Fit::Squash,
        keep_images: false,
    };
    let summary = predictor.stream(items.into_iter(), &ctx, &stream);
    pb.finish_and_clear();
    let summary = summary?;
    let failed = summary
        .failed
        .into_iter()
        .map(|(it, e)| (it.path, e))
        .collect();
    let failed = crate::failures::from_stream(failed, args.keep_going)?;
    let results = ctx
        .results
        .into_inner()
        .map_err(|_| anyhow!("a worker panicked"))?;
    let ok: Vec<(String, Scored)> = results
        .into_iter()
        .enumerate()
        .filter_map(|(i, r)| r.map(|r| (name_of(i), r)))
        .collect();
    crate::errln!(
        "scored {} frames in {:.1} s ({:.2} frames/s, network {:.0}% of the time)",
        summary.done,
        summary.wall_s,
        summary.done as f64 / summary.wall_s.max(1e-9),
        100.0 * summary.net_s / summary.wall_s.max(1e-9)
    );
    Ok(Scoring {
        ok,
        failed,
        tried: split.len(),
        source: describe(args, model, split_path),
    })
}

/// The network inputs of the split's frames; every frame must exist before anything runs.
fn split_items(root: &Path, split: &[SplitEntry], split_name: &str) -> Result<Vec<SplitFrame>> {
    let mut items = Vec::with_capacity(split.len());
    for (i, e) in split.iter().enumerate() {
        match image_path(root, e) {
            Ok(path) => items.push(SplitFrame { index: i, path }),
            Err(p) => bail!(
                "{split_name}: line {} ({} {}): frame not found: {} (nor .jpg/.jpeg)",
                i + 1,
                e.folder,
                e.frame,
                p.display()
            ),
        }
    }
    Ok(items)
}

/// The true ground mask of every split line under `--gt-ground DIR` (all must exist).
fn gt_mask_paths(dir: &Path, split: &[SplitEntry]) -> Result<Vec<PathBuf>> {
    if !dir.is_dir() {
        bail!("--gt-ground {}: not a directory", dir.display());
    }
    let found: Vec<Option<PathBuf>> = split
        .iter()
        .enumerate()
        .map(|(i, e)| gt_mask_path(dir, i, e))
        .collect();
    let missing: Vec<String> = found
        .iter()
        .enumerate()
        .filter(|(_, p)| p.is_none())
        .map(|(i, _)| format!("{} {}", split[i].folder, split[i].frame))
        .collect();
    if let Some(first) = missing.first() {
        bail!(
            "--gt-ground {}: no ground mask for {} of {} split lines, first `{first}` (looked for NNNNNN.png and <date>/<drive>/ground_mask/image_0c/<frame>.png)",
            dir.display(),
            missing.len(),
            split.len()
        );
    }
    Ok(found.into_iter().flatten().collect())
}

/// One line naming what `--model` scored (for `--summary-md`).
fn describe(args: &EvalArgs, model: &Path, split_path: &Path) -> String {
    let gt_what = match (&args.gt, args.gt_source) {
        (Some(g), _) => format!("GT `{}`", g.display()),
        (None, Some(Source::Improved)) => "improved GT".to_string(),
        (None, _) => "velodyne GT".to_string(),
    };
    let file_name = |p: &Path| {
        p.file_name().map_or(p.display().to_string(), |n| {
            n.to_string_lossy().into_owned()
        })
    };
    format!(
        "`{}` on `{}`, {gt_what}",
        file_name(model),
        file_name(split_path)
    )
}
