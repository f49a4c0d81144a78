//! `planedepth infer`: frames in; metric depth, ground mask, confidence and point clouds out.
//!
//! The exported network (`planedepth_train.export`) runs through ONNX Runtime; the plane
//! maps, the official Laplace-mixture composition, flip post-processing and the metric
//! conversion run in planedepth-core. See docs/infer.md for the outputs and conventions.

pub mod frame;
pub mod inputs;
pub mod outputs;
pub mod pipeline;
pub mod provenance;
pub mod timings;
pub mod warnings;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use planedepth_core::camera::Intrinsics;
use planedepth_core::postprocess::PostProcess;

use crate::args::parse;
use crate::ort_runtime::Network;
use inputs::Shard;
use outputs::OutputKind;

/// File name of the bundled default model under `models/`.
pub const DEFAULT_MODEL: &str = "planedepth-tiny-synth.onnx";

/// Arguments of `planedepth infer`.
#[derive(Debug, clap::Args)]
pub struct InferArgs {
    /// Images (PNG, JPEG), directories (searched recursively) or glob patterns.
    pub inputs: Vec<PathBuf>,
    /// Output directory (sub-folders of directory inputs are kept under it).
    #[arg(long)]
    pub out: PathBuf,
    /// Exported model (default: the bundled models/planedepth-tiny-synth.onnx).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// A file with one image path per line (blank lines and `#` comments ignored).
    #[arg(long)]
    pub input_list: Option<PathBuf>,
    /// Process only the K-th (0-based) of N contiguous slices of the sorted input list.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<Shard>,
    /// Images per network call.
    #[arg(long, default_value_t = 4, value_parser = parse::at_least_one)]
    pub batch: usize,
    /// Threads for decoding/encoding and for ONNX Runtime (default: all cores).
    #[arg(long, value_parser = parse::threads)]
    pub threads: Option<usize>,
    /// Outputs, comma-separated or repeated (each is written once).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "depth-npy,depth-png,color,ground"
    )]
    pub outputs: Vec<OutputKind>,
    /// Flip post-processing (official `--post_process`).
    #[arg(long, value_enum, default_value_t = PostProcess::None)]
    pub post_process: PostProcess,
    /// Camera intrinsics in pixels of the input images: fx,fy,cx,cy.
    #[arg(long, value_name = "FX,FY,CX,CY", conflicts_with = "calib", value_parser = parse::intrinsics)]
    pub intrinsics: Option<Intrinsics>,
    /// KITTI calib_cam_to_cam.txt: P_rect_02 (scaled by S_rect_02 to the input size).
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Continue after a bad input; exit non-zero at the end if any failed.
    #[arg(long)]
    pub keep_going: bool,
    /// Rewrite outputs that already exist (default: skip inputs whose outputs all exist).
    #[arg(long)]
    pub overwrite: bool,
    /// ONNX Runtime library (default: ORT_DYLIB_PATH, the repository's .venv, python3).
    #[arg(long)]
    pub ort_lib: Option<PathBuf>,
    /// Draw no legends: `_color.png` and `_confidence.png` are then the bare maps at the
    /// input size (default: a colour bar in metres / the confidence meaning below them).
    #[arg(long)]
    pub no_legend: bool,
    /// A fixed depth scale for `_color.png` and the panel, metres (near,far): frames of one
    /// sequence get comparable colours (default: each frame's own scale).
    #[arg(long, value_name = "MIN,MAX", value_parser = parse::depth_range)]
    pub depth_range: Option<crate::picture::DepthRange>,
    /// Print a JSON summary of the run on stdout (done, skipped, failed, seconds, images/s,
    /// out, model, outputs).
    #[arg(long)]
    pub json: bool,
    /// Write per-stage timings (decode, resize, network, compose, encode, write) as JSON.
    #[arg(long, value_name = "FILE")]
    pub timings: Option<PathBuf>,
}

/// How the camera is known.
#[derive(Debug, Clone)]
pub enum CameraSpec {
    /// KITTI stereo convention scaled to each input (fx = fx_norm·W, fy = 1.92·H, centred).
    Kitti,
    /// Fixed intrinsics in input pixels.
    Fixed(Intrinsics),
    /// KITTI calibration: intrinsics at `size` (S_rect_02), scaled to each input.
    Calib(Intrinsics, Option<(f64, f64)>),
}

impl CameraSpec {
    /// `[fx, fy, cx, cy]` for an input of `w × h` pixels.
    pub fn at(&self, w: usize, h: usize, fx_norm: f32) -> [f32; 4] {
        let k = match self {
            CameraSpec::Kitti => {
                let mut k = Intrinsics::kitti(w, h);
                k.fx = fx_norm as f64 * w as f64;
                k
            }
            CameraSpec::Fixed(k) => *k,
            CameraSpec::Calib(k, None) => *k,
            CameraSpec::Calib(k, Some((sw, sh))) => k.scaled(w as f64 / sw, h as f64 / sh),
        };
        [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32]
    }
}

fn parse_calib(path: &Path) -> Result<CameraSpec> {
    let bytes = planedepth_io::regular::read(path, planedepth_io::regular::MAX_TEXT_BYTES)
        .context("cannot read --calib")?;
    let what = path.display().to_string();
    let calib = planedepth_core::kitti::calib::Calib::parse_bytes(&bytes, &what)?;
    let p = calib.numbers("P_rect_02", 12)?;
    let k = crate::args::parse::checked_intrinsics([p[0], p[5], p[2], p[6]])
        .map_err(|e| anyhow::anyhow!("{what}: `P_rect_02`: {e}"))?;
    let size = match calib.get("S_rect_02") {
        None => None,
        Some(_) => {
            let (w, h) = planedepth_core::kitti::rect_size(&calib, "S_rect_02")?;
            Some((w as f64, h as f64))
        }
    };
    Ok(CameraSpec::Calib(k, size))
}

/// The model used when `--model` is not given: `$PLANEDEPTH_MODEL`, then `models/` under the
/// first of [`crate::ort_runtime::repo_roots`] that has it (the same roots as the ONNX Runtime
/// search, so the model is also found from a sub-directory of the repository).
pub fn default_model() -> Result<PathBuf> {
    if let Some(p) = std::env::var_os("PLANEDEPTH_MODEL").filter(|v| !v.is_empty()) {
        return Ok(PathBuf::from(p));
    }
    crate::ort_runtime::repo_roots()
        .iter()
        .map(|r| r.join("models").join(DEFAULT_MODEL))
        .find(|p| p.is_file())
        .context("no --model given and the bundled models/planedepth-tiny-synth.onnx was not found")
}

/// The flags that change what is written, by name, for the record in the output directory
/// ([`provenance`]): the picture flags only when a picture they change is requested.
fn output_settings(
    args: &InferArgs,
    camera: &CameraSpec,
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
        v.push(("depth-range", format!("{:?}", args.depth_range)));
    }
    v
}

/// The camera model of the run: `--intrinsics`, else `--calib`, else the KITTI default.
fn camera_of(args: &InferArgs) -> Result<CameraSpec> {
    Ok(match (&args.intrinsics, &args.calib) {
        (Some(k), _) => CameraSpec::Fixed(*k),
        (None, Some(c)) => parse_calib(c)?,
        (None, None) => CameraSpec::Kitti,
    })
}

/// The pipeline settings of the run.
fn settings_of(
    args: &InferArgs,
    outputs: Vec<OutputKind>,
    camera: CameraSpec,
    meta: &crate::model_meta::ModelMeta,
    model_path: &Path,
) -> Result<pipeline::Settings> {
    Ok(pipeline::Settings {
        out_dir: args.out.clone(),
        needs_rgb: outputs.iter().any(|k| k.needs_rgb()),
        outputs,
        post: args.post_process,
        camera,
        frame: frame::FrameModel::new(meta)?,
        keep_going: args.keep_going,
        comment: format!(
            "planedepth {} model {} metres camera-frame x-right y-down z-forward",
            env!("CARGO_PKG_VERSION"),
            model_path.file_name().unwrap_or_default().to_string_lossy()
        ),
        pictures: crate::picture::PictureOptions {
            legend: !args.no_legend,
            depth_range: args.depth_range,
        },
    })
}

/// What the run did, for its closing report.
struct Report<'a> {
    summary: &'a pipeline::Summary,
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
    eprintln!(
        "done {}, skipped {}{hint}, failed {} in {:.1} s: {rate:.2} images/s \
         (network {:.1}% of the pipeline time)",
        summary.done,
        r.skipped,
        summary.failed.len(),
        r.secs,
        100.0 * summary.net_s / summary.wall_s.max(1e-9)
    );
    eprintln!("outputs under {}", args.out.display());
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
        println!("{}", serde_json::to_string_pretty(&doc)?);
    }
    Ok(())
}

/// Runs the command.
pub fn run(args: InferArgs) -> Result<()> {
    let start = Instant::now();
    let outputs = outputs::normalise(&args.outputs);
    let camera = camera_of(&args)?;
    let threads = crate::ort_runtime::init_threads(args.threads);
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
        None => default_model()?,
    };
    let network = Network::open(&model_path, threads, args.ort_lib.as_deref())?;
    let meta = network.meta(&model_path.display().to_string())?;
    warnings::synthetic(&meta, &model_path);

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
        eprintln!("shard {}/{}: {n} of {total} inputs", s.k, s.n);
    }
    let settings = settings_of(&args, outputs, camera, &meta, &model_path)?;
    let result = pipeline::run(todo, network, &settings, args.batch);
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
        variant: meta.variant.as_str(),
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
