//! Frame sequences: a video file, or (with `--as-video`) a directory of numbered frames.
//! Shared by video input (`video::decode`, which yields the frames of a video as inputs) and
//! video output (`video::encode`, which writes the pictures of a sequence's frames, in frame
//! order, as one video per sequence).

use std::path::PathBuf;
use std::sync::Arc;

/// One sequence of frames of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequence {
    /// Output stem of the sequence relative to `--out`, without extension: `clip` for
    /// `clip.mp4`; per-frame outputs are `<rel_stem>_<frame:06>_…`, video outputs
    /// `<rel_stem>_color.mp4` …, the frame table `<rel_stem>_frames.csv`.
    pub rel_stem: PathBuf,
    /// The video file, or the directory of frames.
    pub source: PathBuf,
    /// Frame rate of the video outputs, frames per second.
    pub fps: f64,
    /// Frames this run delivers from the sequence, when known before decoding.
    pub frames: Option<u64>,
}

/// Where one input frame sits in its sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct SeqFrame {
    /// The sequence.
    pub seq: Arc<Sequence>,
    /// Frame number in decode order, from 0 (the `<frame:06>` of the output names).
    pub index: u64,
    /// Presentation time of the frame, seconds from the start of the source.
    pub time_s: f64,
}
