//! `planedepth infer`: frames in; metric depth, ground mask, confidence and point clouds out.
//!
//! The exported network (`planedepth_train.export`) runs through ONNX Runtime; the plane
//! maps, the official Laplace-mixture composition, flip post-processing and the metric
//! conversion run in planedepth-core. See docs/infer.md for the outputs and conventions.

pub mod camera;
pub mod inputs;
pub mod job;
pub mod outputs;
pub mod plan;
pub mod provenance;
mod report;
mod run_record;
pub mod settings;
pub mod stems;

use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use planedepth::{Camera, ModelInfo, Predictor, RuntimeOptions, StreamOptions};

use crate::cli::infer::{CameraChoice, InferArgs};
use crate::video::encode::VideoTool;
use crate::video::sequence_writer::{SeqOutcome, SequenceWriters, VideoSettings};
use outputs::OutputKind;
use provenance::Record;
use report::{report, write_timings, Report};
use run_record::{finish_record, run_outputs, start_record};

fn parse_calib(path: &Path) -> Result<Camera> {
    let bytes = planedepth_io::regular::read(path, planedepth_io::regular::MAX_TEXT_BYTES)
        .context("cannot read --calib")?;
    Ok(Camera::from_calib(&bytes, &path.display().to_string())?)
}

/// The flags that change what output `kind` holds, by name, for the record in the output
/// directory ([`provenance`]): the picture flags only for the pictures they change; for
/// the videos also the frame rate of image sequences and the encoder.
fn output_settings(
    args: &InferArgs,
    camera: &Camera,
    kind: OutputKind,
    video: Option<&VideoTool>,
) -> Vec<(&'static str, String)> {
    let mut v = vec![
        (
            "post-process",
            settings::post_process_words(args.post_process),
        ),
        (
            "intrinsics",
            settings::intrinsics_words(args.intrinsics.as_ref()),
        ),
    ];
    if let Some(c) = &args.calib {
        let words = settings::camera_words(camera);
        v.push(("calib", format!("{}: {words}", c.display())));
    }
    if !matches!(camera, Camera::Intrinsics(_) | Camera::Calib(..)) {
        v.push(("camera", format!("{:?}", args.camera).to_lowercase()));
    }
    v.push(("fit", camera::fit_text(args)));
    if let Some(o) = args.output_size {
        v.push(("output-size", o.to_string()));
    }
    use OutputKind::{Color, ColorVideo, Confidence, Panel, PanelVideo};
    if [Color, Confidence, Panel, ColorVideo, PanelVideo].contains(&kind) {
        v.push(("no-legend", args.no_legend.to_string()));
    }
    if [Color, Panel, ColorVideo, PanelVideo].contains(&kind) {
        v.push(("depth-range", settings::depth_range_words(args.depth_range)));
    }
    if let (true, Some(t)) = (kind.is_video(), video) {
        v.push(("fps", args.fps.to_string()));
        v.push(("video-encoder", t.encoder.name().to_string()));
    }
    v
}

/// The settings set of every requested kind.
fn sets_of(
    args: &InferArgs,
    camera: &Camera,
    kinds: &[OutputKind],
    model: &Path,
    video: Option<&VideoTool>,
) -> Result<provenance::Sets> {
    let bytes = planedepth_io::regular::read(model, planedepth_io::regular::MAX_MODEL_BYTES)
        .with_context(|| format!("cannot read model {}", model.display()))?;
    let hash = provenance::fnv1a64(&bytes);
    Ok(kinds
        .iter()
        .map(|&k| {
            let settings = output_settings(args, camera, k, video);
            let p = provenance::Provenance::new(model, &hash, &settings);
            (k, p)
        })
        .collect())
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
) -> Result<job::Settings> {
    let exif = args.camera == CameraChoice::Auto && matches!(camera, Camera::Kitti);
    Ok(job::Settings {
        fit: camera::fit_of(args)?,
        exif,
        cameras: Default::default(),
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
        output_size: args.output_size,
        fx_norm: predictor.info().fx_norm,
        shrunk: Default::default(),
    })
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
    /// What became of the videos of the run's sequences.
    pub videos: Vec<SeqOutcome>,
}

/// Runs the stream over `todo`, then the frames of `videos` (decoded as the stream pulls
/// them); without `--keep-going` the first failure (by path) is the error.
fn stream(
    predictor: &Predictor,
    (todo, videos): (Vec<inputs::InputItem>, &crate::video::input::Videos<'_>),
    settings: &job::Settings,
    args: &InferArgs,
    batch: usize,
    written: &std::sync::Mutex<Vec<std::path::PathBuf>>,
    seqs: (
        Option<SequenceWriters>,
        &std::sync::Mutex<Vec<std::path::PathBuf>>,
    ),
) -> Result<Summary> {
    let pb = crate::progress::bar(todo.len() as u64 + videos.estimate(), "infer");
    let (writers, written_videos) = seqs;
    let job = job::InferJob {
        settings,
        progress: &pb,
        written,
        videos: writers.as_ref(),
    };
    let opts = StreamOptions {
        batch,
        keep_going: args.keep_going,
        post_process: args.post_process,
        camera: settings.camera.clone(),
        fit: settings.fit,
        keep_images: settings.needs_rgb(),
    };
    let frames = videos.frames(writers.as_ref());
    let s = predictor.stream(todo.into_iter().chain(frames), &job, &opts);
    pb.finish_and_clear();
    // The videos end (in place, or removed) whatever became of the stream.
    let outcomes = writers.map(SequenceWriters::finish).unwrap_or_default();
    let made: Vec<_> = outcomes
        .iter()
        .filter(|o| o.result.is_ok())
        .map(|o| o.seq.rel_stem.clone())
        .collect();
    if let Ok(mut w) = written_videos.lock() {
        w.extend(made.iter().cloned());
    }
    let w = written.lock().map(|w| w.clone()).unwrap_or_default();
    let from_videos = videos.finish(&w, &made);
    let s = s?;
    let mut failed: Vec<_> = s
        .failed
        .into_iter()
        .map(|(it, e)| match &it.seq {
            Some(f) if crate::video::is_video(&it.path) => {
                (it.path, e.context(format!("frame {}", f.index)))
            }
            _ => (it.path, e),
        })
        .collect();
    failed.extend(from_videos?);
    // Without --keep-going a failed frame is the error (its videos fail with it).
    if args.keep_going || failed.is_empty() {
        failed.extend(outcomes.iter().filter_map(SeqOutcome::failure));
    }
    Ok(Summary {
        done: s.done,
        failed: crate::failures::from_stream(failed, args.keep_going)?,
        wall_s: s.wall_s,
        net_s: s.net_s,
        times: s.times,
        videos: outcomes,
    })
}

/// The files the run reads besides its images: the model, `--calib`, `--input-list`.
fn side_inputs<'a>(args: &'a InferArgs, model: &'a Path) -> Vec<&'a Path> {
    let mut v = vec![model];
    v.extend(args.calib.as_deref());
    v.extend(args.input_list.as_deref());
    v
}

/// Checks `--timings` before any work: not `-`, not an input or an output of the run, and
/// in a folder that can be written.
fn check_timings(args: &InferArgs, inputs: &plan::Inputs) -> Result<()> {
    let Some(t) = &args.timings else {
        return Ok(());
    };
    if t.as_os_str() == "-" {
        return crate::exit::usage(
            "--timings -: the timings are written to a file; name one (stdout holds --json)",
        );
    }
    if let Some(i) = inputs.which(t) {
        bail!(
            "--timings {} is an input of this run ({}): name another file",
            t.display(),
            i.display()
        );
    }
    let real = plan::resolve(t);
    if real == plan::resolve(&provenance::record_path(&args.out)) {
        bail!(
            "--timings {}: that is infer's record in --out; name another file",
            t.display()
        );
    }
    crate::atomic::check_writable(t).with_context(|| format!("--timings {}", t.display()))
}

/// Directories from `dir` up that do not exist yet (deepest first), to remove again if the
/// run leaves them empty.
fn missing_dirs(dir: &Path) -> Vec<std::path::PathBuf> {
    dir.ancestors()
        .take_while(|d| !d.as_os_str().is_empty() && std::fs::symlink_metadata(d).is_err())
        .map(Path::to_path_buf)
        .collect()
}

/// Runs the command.
pub fn run(args: InferArgs) -> Result<()> {
    let start = Instant::now();
    let outputs = outputs::normalise(&args.outputs);
    let camera = camera_of(&args)?;
    camera::fit_of(&args)?;
    let threads = crate::threads::init(args.threads);
    let video = crate::video::request::prepare(&outputs, args.shard.is_some())?;

    let selection = crate::video::select::Selection {
        start: args.start,
        end: args.end,
        every: args.every,
    };
    if let Err(e) = selection.check() {
        return crate::exit::usage(&e);
    }
    let (items, total) = inputs::collect(
        &args.inputs,
        args.input_list.as_deref(),
        args.shard,
        Some(&args.out),
        args.as_video.then_some(args.fps),
    )?;
    crate::video::request::check_inputs(&outputs, &items, args.as_video)?;
    let (video_items, items): (Vec<_>, Vec<_>) = items
        .into_iter()
        .partition(|it| crate::video::is_video(&it.path));
    if video_items.is_empty() && !selection.is_default() {
        crate::warn::once("video flags", || {
            "--every, --start and --end select frames of videos; no input is a video".into()
        });
    }
    let model_path = match &args.model {
        Some(m) => m.clone(),
        None => crate::model::default_model()?,
    };
    let mut read = plan::Inputs::default();
    for it in items.iter().chain(&video_items) {
        read.add(&it.path);
    }
    for p in side_inputs(&args, &model_path) {
        read.add(p);
    }
    check_timings(&args, &read)?;
    let sets = sets_of(&args, &camera, &outputs, &model_path, video.as_ref())?;
    let record = if args.out.is_dir() {
        let _lock = provenance::lock(&args.out)?;
        Record::load(&args.out)?
    } else {
        Record::default()
    };
    let plan = plan::plan(
        items,
        &args.out,
        &outputs,
        &sets,
        &record,
        &read,
        args.overwrite,
    )?;
    let (video_kinds, frame_kinds): (Vec<OutputKind>, Vec<OutputKind>) =
        outputs.iter().partition(|k| k.is_video());
    let videos = crate::video::input::Videos::prepare(
        video_items,
        crate::video::input::Context {
            out: &args.out,
            kinds: &frame_kinds,
            video_kinds: &video_kinds,
            sets: &sets,
            csv_set: provenance::Provenance::new(Path::new("-"), "-", &selection.settings()),
            record: &record,
            inputs: &read,
            overwrite: args.overwrite,
            keep_going: args.keep_going,
            selection,
        },
    )?;
    let runtime = RuntimeOptions {
        ort_lib: args.ort_lib.clone(),
        device: args.device,
        ..RuntimeOptions::with_threads(threads)
    };
    let predictor = Predictor::open(&model_path, &runtime)?;
    let device = crate::frame_warnings::device_choice(&predictor, args.device)?;
    let batch = args
        .batch
        .unwrap_or(crate::cli::parse::default_batch(device));
    let info: &ModelInfo = predictor.info();
    crate::frame_warnings::synthetic(info, &model_path);
    let (todo, skipped, seqs) = (plan.todo, plan.skipped, plan.videos);
    if let (Some(s), false) = (args.shard, crate::warn::quiet()) {
        let n = todo.len() + skipped;
        crate::errln!("shard {}/{}: {n} of {total} inputs", s.k, s.n);
    }
    // Folders this run creates (removed again if it leaves them empty).
    let mut created: Vec<std::path::PathBuf> = Vec::new();
    let mut parents: std::collections::BTreeSet<std::path::PathBuf> = Default::default();
    for (_, p, _, _) in run_outputs(&args.out, &todo, &seqs, &outputs) {
        parents.insert(p.parent().unwrap_or(&args.out).to_path_buf());
    }
    parents.extend(videos.parents());
    for p in &parents {
        created.extend(missing_dirs(p));
    }
    created.sort_by_key(|d| std::cmp::Reverse(d.components().count()));
    created.dedup();
    // Temporaries a killed earlier run left where this run writes (no walk of --out).
    for p in &parents {
        crate::stale::clean(p, false);
    }
    let before = if todo.is_empty() {
        None
    } else {
        Some(start_record(&args.out, &todo, &seqs, &outputs)?)
    };
    let settings = settings_of(&args, outputs.clone(), camera, &predictor)?;
    let writers = video.as_ref().map(|tool| {
        let vs = VideoSettings {
            tool: tool.clone(),
            kinds: settings
                .outputs
                .iter()
                .copied()
                .filter(|k| k.is_video())
                .collect(),
            out_dir: args.out.clone(),
            pictures: settings.pictures,
        };
        SequenceWriters::new(vs, seqs.clone(), batch).with_open(videos.sequences())
    });
    let written = std::sync::Mutex::new(Vec::new());
    let written_videos = std::sync::Mutex::new(Vec::new());
    let vids = (writers, &written_videos);
    let result = stream(
        &predictor,
        (todo.clone(), &videos),
        &settings,
        &args,
        batch,
        &written,
        vids,
    );
    if let Some(before) = &before {
        let written = written.into_inner().unwrap_or_default();
        let written_videos = written_videos.into_inner().unwrap_or_default();
        let made = (written.as_slice(), written_videos.as_slice());
        let recorded = finish_record(&args.out, (&todo, &seqs), made, &sets, before);
        if result.is_ok() {
            recorded?;
        } else if let Err(e) = recorded {
            crate::warn::once("record", || format!("{e:#}"));
        }
    }
    for d in &created {
        let _ = std::fs::remove_dir(d); // only when empty
    }
    let summary = result?;
    if let (Some(note), false) = (settings.cameras.note(), crate::warn::quiet()) {
        crate::errln!("note: {note}");
    }
    let r = Report {
        summary: &summary,
        skipped: skipped + videos.skipped(),
        secs: start.elapsed().as_secs_f64(),
        threads,
        batch,
        device,
        model_path: &model_path,
        variant: info.variant.as_str(),
        outputs: &settings.outputs,
        video: video.as_ref(),
    };
    if let Some(path) = &args.timings {
        write_timings(path, &r)?;
    }
    report(&args, &r)?;
    let done = summary.done;
    let videos = summary.videos.iter().filter(|o| o.result.is_err()).count();
    summary.failed.finish(|n| {
        let k = n.saturating_sub(videos);
        let inputs = format!("{k} of {} inputs", k + done);
        match videos {
            0 => format!("{inputs} failed"),
            1 => format!("{inputs} and the videos of 1 sequence failed"),
            v => format!("{inputs} and the videos of {v} sequences failed"),
        }
    })
}
