//! Per-stage timing of a prediction stream (`planedepth infer --timings FILE`):
//! thread-seconds spent in each stage, summed over the worker threads, and the wall time
//! inside the network.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// A pipeline stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Reading the file and decoding PNG/JPEG to RGB.
    Decode,
    /// The training loader's bicubic resize to the network input (and the planar f32 copy).
    Resize,
    /// Assembling the batch tensors (image, grid, mirrored copies).
    Batch,
    /// ONNX Runtime (wall time of `Session::run`).
    Network,
    /// Plane maps, official composition, post-processing, resize back, metric conversion.
    Compose,
    /// Encoding the output files (NPY, PNG, PLY).
    Encode,
    /// Atomic writes (temp file + rename).
    Write,
}

const STAGES: [(Stage, &str); 7] = [
    (Stage::Decode, "decode"),
    (Stage::Resize, "resize"),
    (Stage::Batch, "batch"),
    (Stage::Network, "network"),
    (Stage::Compose, "compose"),
    (Stage::Encode, "encode"),
    (Stage::Write, "write"),
];

/// Accumulated nanoseconds per stage (shared by the pipeline's threads).
#[derive(Debug, Default)]
pub struct StageTimes {
    ns: [AtomicU64; 7],
}

impl StageTimes {
    /// Adds `d` to `stage`.
    pub fn add(&self, stage: Stage, d: Duration) {
        let i = STAGES.iter().position(|(s, _)| *s == stage).unwrap_or(0);
        self.ns[i].fetch_add(d.as_nanos() as u64, Ordering::Relaxed);
    }

    /// Runs `f`, adding its duration to `stage`.
    pub fn time<R>(&self, stage: Stage, f: impl FnOnce() -> R) -> R {
        let t0 = Instant::now();
        let r = f();
        self.add(stage, t0.elapsed());
        r
    }

    /// Seconds accumulated in `stage`.
    pub fn seconds(&self, stage: Stage) -> f64 {
        let i = STAGES.iter().position(|(s, _)| *s == stage).unwrap_or(0);
        self.ns[i].load(Ordering::Relaxed) as f64 * 1e-9
    }

    /// The JSON written by `--timings`.
    pub fn to_json(
        &self,
        images: usize,
        wall_s: f64,
        batch: usize,
        threads: usize,
    ) -> serde_json::Value {
        let stages: serde_json::Map<String, serde_json::Value> = STAGES
            .iter()
            .map(|&(s, name)| {
                let t = self.seconds(s);
                (
                    name.to_string(),
                    serde_json::json!({
                        "thread_s": t,
                        "ms_per_image": 1e3 * t / images.max(1) as f64,
                    }),
                )
            })
            .collect();
        let net = self.seconds(Stage::Network);
        serde_json::json!({
            "images": images,
            "wall_s": wall_s,
            "images_per_s": images as f64 / wall_s.max(1e-9),
            "batch": batch,
            "threads": threads,
            "network_wall_s": net,
            "outside_network_share": 1.0 - net / wall_s.max(1e-9),
            "stages": stages,
            "note": "thread_s: seconds summed over the threads that ran the stage (decode, resize, \
                     compose, encode and write overlap the network on other threads); network: \
                     wall time inside ONNX Runtime",
        })
    }
}
