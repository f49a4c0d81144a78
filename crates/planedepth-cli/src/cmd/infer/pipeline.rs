//! The bounded-memory pipeline of `planedepth infer`, three stages joined by bounded
//! channels (at most two batches in flight between stages, whatever the number of inputs):
//!
//! 1. a decoder thread: read + decode + bicubic resize of one batch in parallel (rayon);
//! 2. the calling thread: the network (ONNX Runtime) on the batch (and its mirror with
//!    flip post-processing);
//! 3. a writer thread: composition, post-processing, resizing back, encoding and atomic
//!    writes, in parallel over the batch (rayon).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{anyhow, Result};
use rayon::prelude::*;

use super::frame::{FrameModel, HeadsAt, Prepared};
use super::inputs::InputItem;
use super::outputs::{self, OutputKind};
use super::timings::{Stage, StageTimes};
use super::CameraSpec;
use crate::failures::Failures;
use crate::ort_runtime::{Heads, Network};
use planedepth_core::postprocess::PostProcess;

/// What the pipeline needs besides the inputs and the network.
pub struct Settings {
    /// Output directory.
    pub out_dir: PathBuf,
    /// Requested outputs.
    pub outputs: Vec<OutputKind>,
    /// Whether some output needs the input colours.
    pub needs_rgb: bool,
    /// Flip post-processing.
    pub post: PostProcess,
    /// The camera for metric depth and points.
    pub camera: CameraSpec,
    /// The model's plane set, input size and grid.
    pub frame: FrameModel,
    /// Continue after failures.
    pub keep_going: bool,
    /// Comment for PLY headers.
    pub comment: String,
    /// How the pictures are drawn (legends, fixed depth scale).
    pub pictures: crate::picture::PictureOptions,
}

/// The outcome of a run.
#[derive(Debug, Default)]
pub struct Summary {
    /// Inputs fully written.
    pub done: usize,
    /// Inputs that failed (with `--keep-going`), as `PATH: MESSAGE`, sorted by path.
    pub failed: Failures,
    /// Wall time of the pipeline, seconds.
    pub wall_s: f64,
    /// Time inside the network, seconds.
    pub net_s: f64,
    /// Per-stage thread-seconds.
    pub times: StageTimes,
}

type Failure = (PathBuf, String);

struct Shared {
    stop: AtomicBool,
    done: AtomicUsize,
    failed: Mutex<Vec<Failure>>,
    times: StageTimes,
}

impl Shared {
    fn fail(&self, keep_going: bool, f: Failure) {
        if !keep_going {
            self.stop.store(true, Ordering::SeqCst);
        }
        if let Ok(mut v) = self.failed.lock() {
            v.push(f);
        }
    }
}

fn write_outputs(
    s: &Settings,
    p: &Prepared,
    heads: &Heads,
    i: usize,
    flipped: Option<usize>,
    times: &StageTimes,
) -> Result<()> {
    let at = HeadsAt { heads, i, flipped };
    let result = s
        .frame
        .finish_timed(p, at, s.post, &s.camera, &s.outputs, times)?;
    // Encode everything first, so a failure leaves no output of this frame at all.
    let encoded: Vec<(PathBuf, Vec<u8>)> = times.time(Stage::Encode, || {
        s.outputs
            .iter()
            .map(|&k| {
                Ok((
                    outputs::output_path(&s.out_dir, &p.item.rel_stem, k),
                    outputs::encode(k, &result, &s.comment, &s.pictures)?,
                ))
            })
            .collect::<Result<_>>()
    })?;
    times.time(Stage::Write, || {
        encoded
            .iter()
            .try_for_each(|(path, bytes)| crate::atomic::write_atomic(path, bytes))
    })?;
    Ok(())
}

/// What the network stages need: the model's frame geometry, the flip post-processing,
/// whether the colours are kept and whether failures stop the run.
#[derive(Clone, Copy)]
pub struct Stream<'a> {
    /// The model's plane set, input size and grid.
    pub frame: &'a FrameModel,
    /// Flip post-processing (the mirrored batch is run too when not `None`).
    pub post: PostProcess,
    /// Keep the input colours in [`Prepared::rgb`].
    pub needs_rgb: bool,
    /// Continue after failures.
    pub keep_going: bool,
}

/// The last stage of [`run_with`], called in parallel for every frame of a batch: the
/// prepared frame, the batch's heads, its index in them and, with flip post-processing, the
/// index of its mirror.
pub type Sink<'a> =
    dyn Fn(&Prepared, &Heads, usize, Option<usize>, &StageTimes) -> Result<()> + Sync + 'a;

/// Runs the pipeline over `items` (already sorted, sharded and filtered for existing outputs).
/// Without `keep_going` the first failure stops the run and is returned as the error.
pub fn run(items: Vec<InputItem>, net: Network, s: &Settings, batch: usize) -> Result<Summary> {
    let stream = Stream {
        frame: &s.frame,
        post: s.post,
        needs_rgb: s.needs_rgb,
        keep_going: s.keep_going,
    };
    let sink = |p: &Prepared, heads: &Heads, i, flipped, times: &StageTimes| {
        write_outputs(s, p, heads, i, flipped, times)
    };
    run_with(items, net, stream, batch, "infer", &sink)
}

type Decoded = Vec<std::result::Result<Prepared, Failure>>;

/// Decoder thread: reads, decodes and resizes `items` a batch at a time (in parallel).
fn decode_batches(
    items: &[InputItem],
    batch: usize,
    s: Stream<'_>,
    shared: &Shared,
    tx: SyncSender<Decoded>,
) {
    for chunk in items.chunks(batch) {
        if shared.stop.load(Ordering::SeqCst) {
            break;
        }
        let prepared: Vec<_> = chunk
            .par_iter()
            .map(|it| {
                s.frame
                    .prepare(it, s.needs_rgb, &shared.times)
                    .map_err(|e| (it.path.clone(), format!("{e:#}")))
            })
            .collect();
        if tx.send(prepared).is_err() {
            break;
        }
    }
}

/// Sink thread: runs `sink` on every frame of every batch the network gives (in parallel).
fn sink_batches(
    rx: Receiver<(Vec<Prepared>, Heads)>,
    s: Stream<'_>,
    flip: bool,
    shared: &Shared,
    pb: &indicatif::ProgressBar,
    sink: &Sink<'_>,
) {
    for (preps, heads) in rx {
        let n = preps.len();
        preps.par_iter().enumerate().for_each(|(i, p)| {
            if shared.stop.load(Ordering::SeqCst) {
                return;
            }
            match sink(p, &heads, i, flip.then_some(n + i), &shared.times) {
                Ok(()) => {
                    shared.done.fetch_add(1, Ordering::SeqCst);
                }
                Err(e) => shared.fail(s.keep_going, (p.item.path.clone(), format!("{e:#}"))),
            }
            pb.inc(1);
        });
    }
}

/// The network's image and grid inputs for a batch: the frames, then (with `flip`) their
/// mirrors.
fn network_inputs(ok: &[Prepared], frame: &FrameModel, flip: bool) -> (Vec<f32>, Vec<f32>) {
    let (w, h, n) = (frame.width, frame.height, ok.len());
    let copies = if flip { 2 } else { 1 };
    let mut image = Vec::with_capacity(copies * n * 3 * w * h);
    for p in ok {
        image.extend_from_slice(&p.net_input);
    }
    if flip {
        for p in ok {
            image.extend(frame.mirrored(&p.net_input));
        }
    }
    let mut grid = Vec::with_capacity(copies * n * 2 * w * h);
    for c in 0..copies * n {
        grid.extend_from_slice(if c < n {
            &frame.grid
        } else {
            &frame.grid_flipped
        });
    }
    (image, grid)
}

/// The run's outcome from what the threads left in `shared`: without `keep_going` the first
/// failure (by path) is the error.
fn summarise(shared: Shared, keep_going: bool, wall_s: f64, net_s: f64) -> Result<Summary> {
    let mut failed = shared
        .failed
        .into_inner()
        .map_err(|_| anyhow!("a worker thread panicked"))?;
    failed.sort();
    if let (false, Some((path, msg))) = (keep_going, failed.first()) {
        return Err(anyhow!(
            "{}: {msg} (use --keep-going to continue past bad inputs)",
            crate::failures::name(path)
        ));
    }
    let mut failures = Failures::new(true);
    for (path, msg) in failed {
        failures.push(format!("{}: {msg}", crate::failures::name(&path)));
    }
    Ok(Summary {
        done: shared.done.load(Ordering::SeqCst),
        failed: failures,
        wall_s,
        net_s,
        times: shared.times,
    })
}

/// The pipeline with any last stage: decode and resize, the network, then `sink` for every
/// frame (a frame counts as done when `sink` succeeds). `label` names the progress bar.
pub fn run_with(
    items: Vec<InputItem>,
    mut net: Network,
    s: Stream<'_>,
    batch: usize,
    label: &'static str,
    sink: &Sink<'_>,
) -> Result<Summary> {
    let start = Instant::now();
    let pb = crate::progress::bar(items.len() as u64, label);
    let shared = Shared {
        stop: AtomicBool::new(false),
        done: AtomicUsize::new(0),
        failed: Mutex::new(Vec::new()),
        times: StageTimes::default(),
    };
    let (w, h) = (s.frame.width, s.frame.height);
    let flip = s.post.flips();
    let mut net_s = 0.0;
    let mut net_err: Option<anyhow::Error> = None;
    std::thread::scope(|scope| {
        let (tx_in, rx_in) = sync_channel::<Decoded>(1);
        let (tx_out, rx_out) = sync_channel::<(Vec<Prepared>, Heads)>(1);
        let (shared, pb, items) = (&shared, &pb, &items);
        scope.spawn(move || decode_batches(items, batch, s, shared, tx_in));
        scope.spawn(move || sink_batches(rx_out, s, flip, shared, pb, sink));
        for prepared in rx_in {
            let mut ok = Vec::with_capacity(prepared.len());
            for r in prepared {
                match r {
                    Ok(p) => ok.push(p),
                    Err(f) => {
                        shared.fail(s.keep_going, f);
                        pb.inc(1);
                    }
                }
            }
            if shared.stop.load(Ordering::SeqCst) {
                break;
            }
            if ok.is_empty() {
                continue;
            }
            let t_batch = Instant::now();
            let (image, grid) = network_inputs(&ok, s.frame, flip);
            shared.times.add(Stage::Batch, t_batch.elapsed());
            let t0 = Instant::now();
            let copies = if flip { 2 } else { 1 };
            let heads = match net.run(copies * ok.len(), h, w, image, grid) {
                Ok(heads) => heads,
                Err(e) => {
                    shared.stop.store(true, Ordering::SeqCst);
                    net_err = Some(e);
                    break;
                }
            };
            let dt = t0.elapsed();
            shared.times.add(Stage::Network, dt);
            net_s += dt.as_secs_f64();
            if tx_out.send((ok, heads)).is_err() {
                break;
            }
        }
        drop(tx_out);
    });
    pb.finish_and_clear();
    if let Some(e) = net_err {
        return Err(e);
    }
    summarise(shared, s.keep_going, start.elapsed().as_secs_f64(), net_s)
}
