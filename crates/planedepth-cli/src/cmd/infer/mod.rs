//! `planedepth infer`: frames in; metric depth, ground mask, confidence and point clouds out.
//!
//! The exported network (`planedepth_train.export`) runs through ONNX Runtime; the plane
//! maps, the official Laplace-mixture composition, flip post-processing and the metric
//! conversion run in planedepth-core. See docs/infer.md for the outputs and conventions.

pub mod inputs;
pub mod job;
pub mod outputs;
pub mod provenance;

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use planedepth::{Camera, ModelInfo, Predictor, RuntimeOptions, StreamOptions};

use crate::cli::infer::InferArgs;
use outputs::OutputKind;

fn parse_calib(path: &Path) -> Result<Camera> {
    let bytes = planedepth_io::regular::read(path, planedepth_io::regular::MAX_TEXT_BYTES)
        .context("cannot read --calib")?;
    Ok(Camera::from_calib(&bytes, &path.display().to_string())?)
}

/// The flags that change what is written, by name, for the record in the output directory
/// ([`provenance`]): the picture flags only when a picture they change is requested.
fn output_settings(
    args: &InferArgs,
    camera: &Camera,
    outputs: &[OutputKind],
) -> Vec<(&'static str, String)> {
    let mut v = vec![
        ("post-process", format!("{:?}", args.post_process)),
        ("intrinsics", format!("{:?}", args.intrinsics)),
    ];
    if let Some(c) = &args.calib {
        v.push(("calib", format!("{} {camera:?}", c.display())));
    }
    let pictures = [OutputKind::Color, OutputKind::Confidence, OutputKind::Panel];
    if outputs.iter().any(|k| pictures.contains(k)) {
        v.push(("no-legend", args.no_legend.to_string()));
    }
    if outputs
        .iter()
        .any(|k| [OutputKind::Color, OutputKind::Panel].contains(k))
    {
        v.push(("depth-range", format!("{:?}", depth_range(args))));
    }
    v
}

/// `--depth-range` as the pictures take it.
fn depth_range(args: &InferArgs) -> Option<crate::render::picture::DepthRange> {
    args.depth_range
        .map(|[min_m, max_m]| crate::render::picture::DepthRange { min_m, max_m })
}

/// The camera model of the run: `--intrinsics`, else `--calib`, else the KITTI default.
fn camera_of(args: &InferArgs) -> Result<Camera> {
    Ok(match (&args.intrinsics, &args.calib) {
        (Some(k), _) => Camera::Intrinsics(*k),
        (None, Some(c)) => parse_calib(c)?,
        (None, None) => Camera::Kitti,
    })
}

/// The job settings of the run.
fn settings_of(
    args: &InferArgs,
    outputs: Vec<OutputKind>,
    camera: Camera,
    predictor: &Predictor,
) -> job::Settings {
    job::Settings {
        out_dir: args.out.clone(),
        outputs,
        camera,
        network_size: predictor.network_size(),
        comment: format!(
            "planedepth {} model {} metres camera-frame x-right y-down z-forward",
            env!("CARGO_PKG_VERSION"),
            predictor
                .model_path()
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
        ),
        pictures: crate::render::picture::PictureOptions {
            legend: !args.no_legend,
            depth_range: depth_range(args),
        },
    }
}

/// What the stream did.
pub struct Summary {
    /// Inputs fully written.
    pub done: usize,
    /// Inputs that failed (with `--keep-going`), as `PATH: MESSAGE`, sorted by path.
    pub failed: crate::failures::Failures,
    /// Wall time of the stream, seconds.
    pub wall_s: f64,
    /// Time inside the network, seconds.
    pub net_s: f64,
    /// Per-stage thread-seconds.
    pub times: planedepth::StageTimes,
}

/// Runs the stream over `todo`; without `--keep-going` the first failure (by path) is the
/// error.
fn stream(
    predictor: &Predictor,
    todo: Vec<inputs::InputItem>,
    settings: &job::Settings,
    args: &InferArgs,
) -> Result<Summary> {
    let pb = crate::progress::bar(todo.len() as u64, "infer");
    let job = job::InferJob {
        settings,
        progress: &pb,
    };
    let opts = StreamOptions {
        batch: args.batch,
        keep_going: args.keep_going,
        post_process: args.post_process,
        camera: settings.camera.clone(),
        keep_images: settings.needs_rgb(),
    };
    let s = predictor.stream(todo.into_iter(), &job, &opts);
    pb.finish_and_clear();
    let s = s?;
    let failed = s.failed.into_iter().map(|(it, e)| (it.path, e)).collect();
    Ok(Summary {
        done: s.done,
        failed: crate::failures::from_stream(failed, args.keep_going)?,
        wall_s: s.wall_s,
        net_s: s.net_s,
        times: s.times,
    })
}

/// What the run did, for its closing report.
struct Report<'a> {
    summary: &'a Summary,
    skipped: usize,
    secs: f64,
    threads: usize,
    model_path: &'a Path,
    variant: &'a str,
    outputs: &'a [OutputKind],
}

/// `--timings FILE`: the pipeline's per-stage times as JSON.
fn write_timings(path: &Path, args: &InferArgs, r: &Report<'_>) -> Result<()> {
    let mut json = r
        .summary
        .times
        .to_json(r.summary.done, r.summary.wall_s, args.batch, r.threads);
    json["model"] = serde_json::json!(r.model_path.display().to_string());
    json["variant"] = serde_json::json!(r.variant);
    let text = serde_json::to_string_pretty(&json)? + "\n";
    crate::atomic::write_atomic(path, text.as_bytes())
        .with_context(|| format!("cannot write --timings {}", path.display()))
}

/// The summary line on stderr, and the `--json` document on stdout.
fn report(args: &InferArgs, r: &Report<'_>) -> Result<()> {
    let summary = r.summary;
    let rate = summary.done as f64 / summary.wall_s.max(1e-9);
    let hint = if r.skipped == 0 {
        ""
    } else {
        " (outputs exist; --overwrite to redo)"
    };
    crate::errln!(
        "done {}, skipped {}{hint}, failed {} in {:.1} s: {rate:.2} images/s \
         (network {:.1}% of the pipeline time)",
        summary.done,
        r.skipped,
        summary.failed.len(),
        r.secs,
        100.0 * summary.net_s / summary.wall_s.max(1e-9)
    );
    crate::errln!("outputs under {}", args.out.display());
    if args.json {
        let names: Vec<String> = r
            .outputs
            .iter()
            .filter_map(clap::ValueEnum::to_possible_value)
            .map(|v| v.get_name().to_string())
            .collect();
        let doc = serde_json::json!({
            "done": summary.done,
            "skipped": r.skipped,
            "failed": summary.failed.len(),
            "seconds": r.secs,
            "images_per_s": rate,
            "out": args.out.display().to_string(),
            "model": r.model_path.display().to_string(),
            "outputs": names,
        });
        crate::stdout::print(format!("{}\n", serde_json::to_string_pretty(&doc)?))?;
    }
    Ok(())
}

/// Runs the command.
pub fn run(args: InferArgs) -> Result<()> {
    let start = Instant::now();
    let outputs = outputs::normalise(&args.outputs);
    let camera = camera_of(&args)?;
    let threads = crate::threads::init(args.threads);
    // Temporaries a killed earlier run left under the output directory.
    crate::stale::clean(&args.out, true);

    let (items, total) = inputs::collect(
        &args.inputs,
        args.input_list.as_deref(),
        args.shard,
        Some(&args.out),
    )?;
    let model_path = match &args.model {
        Some(m) => m.clone(),
        None => crate::model::default_model()?,
    };
    let runtime = RuntimeOptions {
        ort_lib: args.ort_lib.clone(),
        ..RuntimeOptions::with_threads(threads)
    };
    let predictor = Predictor::open(&model_path, &runtime)?;
    let info: &ModelInfo = predictor.info();
    crate::frame_warnings::synthetic(info, &model_path);

    let (todo, skipped): (Vec<_>, Vec<_>) = items.into_iter().partition(|it| {
        args.overwrite
            || outputs
                .iter()
                .any(|&k| !outputs::output_path(&args.out, &it.rel_stem, k).exists())
    });
    let record =
        provenance::Provenance::new(&model_path, &output_settings(&args, &camera, &outputs))?;
    provenance::check(&args.out, &record, skipped.len(), args.overwrite)?;
    if !todo.is_empty() {
        provenance::write(&args.out, &record)?;
    }
    if let (Some(s), false) = (args.shard, crate::warn::quiet()) {
        let n = todo.len() + skipped.len();
        crate::errln!("shard {}/{}: {n} of {total} inputs", s.k, s.n);
    }
    let settings = settings_of(&args, outputs, camera, &predictor);
    let result = stream(&predictor, todo, &settings, &args);
    if skipped.is_empty() && result.as_ref().map_or(true, |s| s.done == 0) {
        // Nothing was there and nothing was written: leave no record behind either.
        let _ = std::fs::remove_file(provenance::record_path(&args.out));
    }
    let summary = result?;
    let r = Report {
        summary: &summary,
        skipped: skipped.len(),
        secs: start.elapsed().as_secs_f64(),
        threads,
        model_path: &model_path,
        variant: info.variant.as_str(),
        outputs: &settings.outputs,
    };
    if let Some(path) = &args.timings {
        write_timings(path, &args, &r)?;
    }
    report(&args, &r)?;
    let done = summary.done;
    summary
        .failed
        .finish(|n| format!("{n} of {} inputs failed", n + done))
}
