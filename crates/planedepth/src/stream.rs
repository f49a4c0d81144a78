//! Streaming many frames with decoding, the network and composition overlapped.
//!
//! Three stages joined by bounded channels of capacity one:
//!
//! 1. a decoder thread pulls `batch` items from the iterator and, in parallel (rayon),
//!    runs [`Job::load`] (read + decode, timed as `decode`) and the resize to the network
//!    input (timed as `resize`);
//! 2. the calling thread runs the network on the batch (and its mirror with flip
//!    post-processing);
//! 3. a sink thread composes every frame of the batch in parallel (timed as `compose`)
//!    and hands each [`Prediction`] to [`Job::done`].
//!
//! **Back-pressure**: each channel holds one batch, so at most four batches exist at once
//! (one being decoded, one waiting, one in the network, one being finished) whatever the
//! length of the iterator; the decoder blocks until the network takes the waiting batch.
//! **Ordering**: batches leave the network in iterator order, but the frames of one batch
//! reach [`Job::done`] in parallel, in no fixed order; a job that needs order sorts by its
//! items (the CLI's `eval --model` stores results by frame index). **Failures**: a failed
//! `load` or `done` is recorded with its item; without `keep_going` the first failure
//! stops the stream (frames already in flight finish). A network error stops the stream
//! and is returned as the error.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::Mutex;
use std::time::Instant;

use planedepth_core::postprocess::PostProcess;
use rayon::prelude::*;

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::fit::{fitted_input, Band, Fit};
use crate::frame::Image;
use crate::network::Heads;
use crate::predictor::{Prediction, Predictor};
use crate::timings::{Stage, StageTimes};

/// What a stream does with each item: decode it, and use its prediction.
pub trait Job: Sync {
    /// One input (a file, a frame of a video, a split line).
    type Item: Send;
    /// The job's error (library errors convert into it).
    type Error: Send + From<Error>;
    /// Per-worker scratch state handed to [`Job::done`] (buffers reused across frames).
    type State: Default + Send;

    /// Reads and decodes `item` (runs on the decoder stage, in parallel within a batch).
    fn load(&self, item: &Self::Item) -> std::result::Result<Image, Self::Error>;

    /// Reads and decodes `item` with the camera it carries, if any (a photo's EXIF focal
    /// length): that camera replaces [`StreamOptions::camera`] for this frame. The stream
    /// calls this; the default is [`Job::load`] and no camera of its own.
    fn load_with_camera(
        &self,
        item: &Self::Item,
    ) -> std::result::Result<(Image, Option<Camera>), Self::Error> {
        Ok((self.load(item)?, None))
    }

    /// Uses one frame's prediction (runs on the sink stage, in parallel within a batch).
    /// `image` holds the decoded colours when [`StreamOptions::keep_images`] is set (else
    /// only its size).
    fn done(
        &self,
        state: &mut Self::State,
        item: &Self::Item,
        image: &Image,
        prediction: Prediction,
        times: &StageTimes,
    ) -> std::result::Result<(), Self::Error>;

    /// Called with the number of items finished (done or failed) since the last call.
    fn progress(&self, _finished: u64) {}
}

/// How a stream runs.
#[derive(Debug, Clone)]
pub struct StreamOptions {
    /// Frames per network call (at least 1).
    pub batch: usize,
    /// Continue after a failed item.
    pub keep_going: bool,
    /// Flip post-processing.
    pub post_process: PostProcess,
    /// The camera of every frame (unless [`Job::load_with_camera`] gives a frame its own).
    pub camera: Camera,
    /// How each frame is fitted to the network input.
    pub fit: Fit,
    /// Keep the decoded colours until [`Job::done`] (point clouds, panels); otherwise they
    /// are dropped once the frame is resized.
    pub keep_images: bool,
}

/// The outcome of a stream.
#[derive(Debug)]
pub struct StreamSummary<I, E> {
    /// Items whose [`Job::done`] succeeded.
    pub done: usize,
    /// Items that failed, with their errors, in the order they failed.
    pub failed: Vec<(I, E)>,
    /// Wall time of the stream, seconds.
    pub wall_s: f64,
    /// Wall time inside the network, seconds.
    pub net_s: f64,
    /// Per-stage thread-seconds.
    pub times: StageTimes,
}

/// A decoded frame resized for the network.
struct Prepared {
    image: Image,
    net_input: Vec<f32>,
    band: Band,
    camera: Option<Camera>,
}

struct Shared<I, E> {
    stop: AtomicBool,
    done: AtomicUsize,
    failed: Mutex<Vec<(I, E)>>,
    times: StageTimes,
    keep_going: bool,
}

impl<I, E> Shared<I, E> {
    fn fail(&self, item: I, e: E) {
        if !self.keep_going {
            self.stop.store(true, Ordering::SeqCst);
        }
        if let Ok(mut v) = self.failed.lock() {
            v.push((item, e));
        }
    }

    fn stopped(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }
}

type Decoded<J> =
    Vec<std::result::Result<(<J as Job>::Item, Prepared), (<J as Job>::Item, <J as Job>::Error)>>;
type Batch<J> = (Vec<(<J as Job>::Item, Prepared)>, Heads);

/// Most input pixels of the frames of one network batch: 40 megapixels, one frame at
/// [`crate::MAX_FRAME_PIXELS`]. The sink composes and renders a batch's frames at once, at
/// their input size (up to about 86 bytes a pixel with every output), so a batch of four
/// 40-megapixel frames would need some 14 GB; batches of huge frames are split to fit the
/// budget instead (a frame over it goes alone), and the decoder takes fewer frames at a time
/// after such a batch. Frames of ordinary size are batched as asked.
pub const BATCH_PIXEL_BUDGET: u64 = crate::MAX_FRAME_PIXELS;

/// A decoded frame, or the item and why it could not be decoded.
type Slot<I, E> = std::result::Result<(I, Prepared), (I, E)>;

/// The input pixels of a decoded frame (0 for one that failed).
fn frame_pixels<I, E>(r: &Slot<I, E>) -> u64 {
    r.as_ref()
        .map_or(0, |(_, p)| p.image.width as u64 * p.image.height as u64)
}

/// Splits a decoded chunk, in order, into batches of at most [`BATCH_PIXEL_BUDGET`] pixels
/// (each holds at least one frame).
fn split_by_budget<I, E>(prepared: Vec<Slot<I, E>>) -> Vec<Vec<Slot<I, E>>> {
    let mut out = Vec::new();
    let mut cur = Vec::new();
    let mut sum = 0u64;
    for r in prepared {
        let px = frame_pixels(&r);
        if !cur.is_empty() && sum + px > BATCH_PIXEL_BUDGET {
            out.push(std::mem::take(&mut cur));
            sum = 0;
        }
        sum += px;
        cur.push(r);
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

impl Predictor {
    fn prepare<J: Job>(
        &self,
        job: &J,
        item: &J::Item,
        opts: &StreamOptions,
        times: &StageTimes,
    ) -> std::result::Result<Prepared, J::Error> {
        let t0 = Instant::now();
        let (mut image, camera) = job.load_with_camera(item)?;
        times.add(Stage::Decode, t0.elapsed());
        let t1 = Instant::now();
        let (net_input, band) = fitted_input(&image.view(), opts.fit, self.network_size(), 0)?;
        if !opts.keep_images {
            image.rgb = Vec::new();
        }
        times.add(Stage::Resize, t1.elapsed());
        Ok(Prepared {
            image,
            net_input,
            band,
            camera,
        })
    }

    /// Decoder stage: pulls and prepares `items` a batch at a time (in parallel).
    fn decode_stage<J: Job>(
        &self,
        items: impl Iterator<Item = J::Item>,
        job: &J,
        opts: &StreamOptions,
        shared: &Shared<J::Item, J::Error>,
        tx: SyncSender<Decoded<J>>,
    ) {
        let mut items = items.peekable();
        let mut batch = opts.batch.max(1);
        while items.peek().is_some() && !shared.stopped() {
            let chunk: Vec<J::Item> = items.by_ref().take(batch).collect();
            let prepared: Decoded<J> = chunk
                .into_par_iter()
                .map(|item| match self.prepare(job, &item, opts, &shared.times) {
                    Ok(p) => Ok((item, p)),
                    Err(e) => Err((item, e)),
                })
                .collect();
            // Huge frames: the next chunks hold as many frames of this size as fit the budget.
            let frames = prepared.iter().filter(|r| r.is_ok()).count() as u64;
            let pixels: u64 = prepared.iter().map(frame_pixels).sum();
            if let Some(per) = pixels.checked_div(frames) {
                let fit = BATCH_PIXEL_BUDGET / per.max(1);
                batch = opts.batch.max(1).min(fit.max(1) as usize);
            }
            if split_by_budget(prepared)
                .into_iter()
                .any(|b| tx.send(b).is_err())
            {
                break;
            }
        }
    }

    /// Sink stage: composes every frame of every batch and hands it to the job.
    fn sink_stage<J: Job>(
        &self,
        rx: Receiver<Batch<J>>,
        job: &J,
        opts: &StreamOptions,
        shared: &Shared<J::Item, J::Error>,
    ) {
        let flip = opts.post_process.flips();
        for (preps, heads) in rx {
            let n = preps.len();
            preps.into_par_iter().enumerate().for_each_init(
                J::State::default,
                |state, (i, (item, p))| {
                    if shared.stopped() {
                        return;
                    }
                    let size = (p.image.width, p.image.height);
                    let at = (i, flip.then_some(n + i));
                    let t0 = Instant::now();
                    let camera = p.camera.as_ref().unwrap_or(&opts.camera);
                    let pred = self.geometry.predict_one(
                        &heads,
                        at,
                        size,
                        p.band,
                        camera,
                        opts.post_process,
                    );
                    shared.times.add(Stage::Compose, t0.elapsed());
                    let r = pred
                        .map_err(J::Error::from)
                        .and_then(|pred| job.done(state, &item, &p.image, pred, &shared.times));
                    match r {
                        Ok(()) => {
                            shared.done.fetch_add(1, Ordering::SeqCst);
                        }
                        Err(e) => shared.fail(item, e),
                    }
                    job.progress(1);
                },
            );
        }
    }

    /// Streams `items` through `job` (see the module docs for the stages, ordering and
    /// back-pressure). Returns what was done and what failed; a network error is the error.
    pub fn stream<J: Job>(
        &self,
        items: impl Iterator<Item = J::Item> + Send,
        job: &J,
        opts: &StreamOptions,
    ) -> Result<StreamSummary<J::Item, J::Error>> {
        let start = Instant::now();
        let shared = Shared {
            stop: AtomicBool::new(false),
            done: AtomicUsize::new(0),
            failed: Mutex::new(Vec::new()),
            times: StageTimes::default(),
            keep_going: opts.keep_going,
        };
        let flip = opts.post_process.flips();
        let mut net_s = 0.0;
        let mut net_err: Option<Error> = None;
        std::thread::scope(|scope| {
            let (tx_in, rx_in) = sync_channel::<Decoded<J>>(1);
            let (tx_out, rx_out) = sync_channel::<Batch<J>>(1);
            let shared = &shared;
            scope.spawn(move || self.decode_stage(items, job, opts, shared, tx_in));
            scope.spawn(move || self.sink_stage(rx_out, job, opts, shared));
            for prepared in rx_in {
                let mut ok = Vec::with_capacity(prepared.len());
                for r in prepared {
                    match r {
                        Ok(p) => ok.push(p),
                        Err((item, e)) => {
                            shared.fail(item, e);
                            job.progress(1);
                        }
                    }
                }
                if shared.stopped() {
                    break;
                }
                if ok.is_empty() {
                    continue;
                }
                let t_batch = Instant::now();
                let inputs = ok.iter().map(|(_, p)| p.net_input.as_slice());
                let (n, image, grid) = self.geometry.network_inputs(inputs, flip);
                shared.times.add(Stage::Batch, t_batch.elapsed());
                let t0 = Instant::now();
                let heads = match self.run_network(n, image, grid) {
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
        if let Some(e) = net_err {
            return Err(e);
        }
        let failed = shared.failed.into_inner().map_err(|_| Error::Panicked)?;
        Ok(StreamSummary {
            done: shared.done.load(Ordering::SeqCst),
            failed,
            wall_s: start.elapsed().as_secs_f64(),
            net_s,
            times: shared.times,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::{split_by_budget, Prepared, Slot, BATCH_PIXEL_BUDGET};
    use crate::Image;

    fn frame(w: usize, h: usize) -> Slot<usize, ()> {
        let image = Image {
            width: w,
            height: h,
            rgb: Vec::new(),
        };
        Ok((
            w,
            Prepared {
                image,
                net_input: Vec::new(),
                band: Default::default(),
                camera: None,
            },
        ))
    }

    fn sizes(b: &[Vec<Slot<usize, ()>>]) -> Vec<usize> {
        b.iter().map(Vec::len).collect()
    }

    #[test]
    fn batches_of_huge_frames_are_split_to_the_pixel_budget() {
        // Four 40-megapixel frames: one per batch, in order.
        let big = (7300, 5470);
        assert!((big.0 * big.1) as u64 <= BATCH_PIXEL_BUDGET);
        let b = split_by_budget((0..4).map(|_| frame(big.0, big.1)).collect());
        assert_eq!(sizes(&b), [1, 1, 1, 1]);
        // Ordinary frames stay one batch; a failed frame costs nothing.
        let mut v: Vec<_> = (0..4).map(|_| frame(1242, 375)).collect();
        v.push(Err((9, ())));
        assert_eq!(sizes(&split_by_budget(v)), [5]);
        // Mixed: the small frames fill up to the budget around the big one.
        let v = vec![
            frame(4000, 4000),
            frame(4000, 4000),
            frame(5000, 5000),
            frame(10, 10),
        ];
        assert_eq!(sizes(&split_by_budget(v)), [2, 2]);
    }
}
