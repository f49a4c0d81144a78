//! The video outputs of a run's sequences: one ordered writer per sequence that takes the
//! frames as the stream finishes them (in parallel, out of order within a batch), draws each
//! video's picture on one fixed depth scale, and feeds the encoders in frame order.
//!
//! - **Fixed scale**: `--depth-range` when given; else the scale is set, before the first
//!   video frame is encoded, from the first [`SCALE_FRAMES`] frames of the sequence (the
//!   nearest and the farthest depth of their own `_color.png` scales) and kept for the whole
//!   sequence: a video frame is what `_color.png` is with `--depth-range NEAR,FAR` of that
//!   scale. Until it is set, finished frames are kept unrendered (their maps).
//! - **Order**: finished frames wait in a reorder buffer keyed by frame index until every
//!   frame before them is encoded. The stream finishes one batch before it starts the next,
//!   so at most about one batch (plus the frames that set the scale) waits; the buffer is
//!   bounded by [`SCALE_FRAMES`] + 4 × batch frames, and a sequence that would exceed it
//!   fails rather than growing without bound.
//! - **Failures**: a frame of the sequence that fails (with `--keep-going`) ends the
//!   sequence's videos as failed: their encoders stop, their temporaries are removed, and
//!   later frames of the sequence are dropped at once (nothing waits for the missing
//!   frame). A sequence whose frames did not all arrive (the run stopped) fails the same
//!   way when the run ends. The per-frame outputs of the frames are not affected.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};

use anyhow::{bail, Result};

use super::encode::{VideoEncoder, VideoTool};
use super::pictures::{picture_of, scale_of};
use crate::render::picture::{DepthRange, PictureOptions};
use crate::render::{Frame, OutputKind};
use crate::sequence::{SeqFrame, Sequence};

/// Frames of a sequence that set its depth scale when `--depth-range` is not given.
pub const SCALE_FRAMES: usize = 8;

/// The video outputs every writer shares.
#[derive(Debug, Clone)]
pub struct VideoSettings {
    /// FFmpeg and the encoder.
    pub tool: VideoTool,
    /// The video kinds to write (each a video per sequence), in their fixed order.
    pub kinds: Vec<OutputKind>,
    /// Output directory.
    pub out_dir: PathBuf,
    /// The pictures' options (`--no-legend`, `--depth-range`).
    pub pictures: PictureOptions,
}

/// A finished frame's maps, kept until the sequence's scale is set.
struct Held {
    width: usize,
    height: usize,
    depth: Vec<f32>,
    disp: Vec<f32>,
    ground_prob: Vec<f32>,
    confidence: Vec<f32>,
    rgb: Vec<u8>,
    intrinsics: [f32; 4],
}

impl Held {
    fn of(f: &Frame<'_>) -> Self {
        Held {
            width: f.width,
            height: f.height,
            depth: f.depth.to_vec(),
            disp: f.disp.to_vec(),
            ground_prob: f.ground_prob.to_vec(),
            confidence: f.confidence.to_vec(),
            rgb: f.rgb.to_vec(),
            intrinsics: f.intrinsics,
        }
    }

    fn frame(&self) -> Frame<'_> {
        Frame {
            width: self.width,
            height: self.height,
            depth: &self.depth,
            disp: &self.disp,
            ground_prob: &self.ground_prob,
            confidence: &self.confidence,
            rgb: &self.rgb,
            intrinsics: self.intrinsics,
        }
    }
}

/// One frame's pictures, one per video kind: `(width, height, rgb)`.
type Pictures = Vec<(usize, usize, Vec<u8>)>;

/// The state of one sequence's videos.
struct SeqState {
    seq: Arc<Sequence>,
    /// The frame indices this run delivers, in order (the encoders take them in this order).
    expected: Vec<u64>,
    /// The videos' frame rate.
    fps: f64,
    /// Whether `expected` is complete: always for an image sequence; for a video input once
    /// its decoding ended (its frames are announced as they are decoded).
    closed: bool,
    /// Position in `expected` of the next frame to encode.
    at: usize,
    /// The fixed scale once set (`Some(None)`: no frame had a valid pixel, frames keep
    /// their own scale).
    scale: Option<Option<DepthRange>>,
    /// Frames waiting for the scale.
    held: BTreeMap<u64, Held>,
    /// Drawn frames waiting for their turn.
    ready: BTreeMap<u64, Pictures>,
    /// One encoder per kind, started with the first frame.
    encoders: Vec<VideoEncoder>,
    /// Why the sequence's videos failed.
    failed: Option<String>,
    /// The videos, once moved into place.
    written: Vec<PathBuf>,
}

impl SeqState {
    /// A sequence with nothing encoded yet (`scale`: the fixed one of `--depth-range`).
    fn new(
        seq: Arc<Sequence>,
        expected: Vec<u64>,
        fps: f64,
        closed: bool,
        scale: Option<Option<DepthRange>>,
    ) -> Self {
        SeqState {
            seq,
            expected,
            fps,
            closed,
            at: 0,
            scale,
            held: BTreeMap::new(),
            ready: BTreeMap::new(),
            encoders: Vec::new(),
            failed: None,
            written: Vec::new(),
        }
    }
}

/// What became of one sequence's videos.
#[derive(Debug, Clone, PartialEq)]
pub struct SeqOutcome {
    /// The sequence.
    pub seq: Arc<Sequence>,
    /// The videos written, or why none was.
    pub result: std::result::Result<Vec<PathBuf>, String>,
    /// Frames encoded into each video.
    pub frames: u64,
    /// The depth scale of the pictures (`None`: each frame's own).
    pub depth_range: Option<DepthRange>,
    /// The videos' frame rate.
    pub fps: f64,
}

/// The ordered writers of a run's sequences.
pub struct SequenceWriters {
    settings: VideoSettings,
    seqs: HashMap<PathBuf, Mutex<SeqState>>,
    max_pending: usize,
}

fn lock(m: &Mutex<SeqState>) -> MutexGuard<'_, SeqState> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl SequenceWriters {
    /// Writers for `sequences`, each with the frame indices this run delivers of it
    /// (`batch`: frames per network call, for the reorder bound).
    pub fn new(
        settings: VideoSettings,
        sequences: Vec<(Arc<Sequence>, Vec<u64>)>,
        batch: usize,
    ) -> Self {
        let scale = settings.pictures.depth_range.map(Some);
        let seqs = sequences
            .into_iter()
            .map(|(seq, mut expected)| {
                expected.sort_unstable();
                expected.dedup();
                let fps = seq.fps;
                let st = SeqState::new(seq, expected, fps, true, scale);
                (st.seq.rel_stem.clone(), Mutex::new(st))
            })
            .collect();
        SequenceWriters {
            settings,
            seqs,
            max_pending: SCALE_FRAMES + 4 * batch.max(1),
        }
    }

    /// Adds the sequences of video inputs, whose frames are announced one by one as they
    /// are decoded ([`SequenceWriters::expect`]) until their decoding ends
    /// ([`SequenceWriters::close`]), each with its videos' frame rate (the source's, over
    /// `--every`: a clip plays as long as its source).
    pub fn with_open(mut self, open: Vec<(Arc<Sequence>, f64)>) -> Self {
        let scale = self.settings.pictures.depth_range.map(Some);
        for (seq, fps) in open {
            let st = SeqState::new(seq, Vec::new(), fps, false, scale);
            self.seqs.insert(st.seq.rel_stem.clone(), Mutex::new(st));
        }
        self
    }

    /// Announces a frame of an open sequence before it enters the stream (frames come in
    /// decode order).
    pub fn expect(&self, sf: &SeqFrame) {
        if let Some(m) = self.state(sf) {
            let mut st = lock(m);
            if !st.closed && st.failed.is_none() {
                st.expected.push(sf.index);
            }
        }
    }

    /// Ends the announcements of an open sequence: its videos end once its frames are in
    /// (`why`: its decoding failed, and so do its videos).
    pub fn close(&self, seq: &Sequence, why: Option<String>) {
        let Some(m) = self.seqs.get(&seq.rel_stem) else {
            return;
        };
        let mut st = lock(m);
        if st.closed {
            return;
        }
        st.closed = true;
        if let Some(why) = why {
            return fail(&mut st, why);
        }
        if st.failed.is_none() {
            if st.scale.is_none() {
                self.settle(&mut st);
            } else {
                self.drain(&mut st);
            }
        }
    }

    /// The most frames one sequence keeps waiting.
    pub fn max_pending(&self) -> usize {
        self.max_pending
    }

    fn state(&self, sf: &SeqFrame) -> Option<&Mutex<SeqState>> {
        self.seqs.get(&sf.seq.rel_stem)
    }

    /// Takes a finished frame of its sequence (`path`: the input, for messages). A
    /// problem fails the sequence's videos, never the frame.
    pub fn frame_done(&self, sf: &SeqFrame, path: &Path, f: &Frame<'_>) {
        let Some(m) = self.state(sf) else { return };
        let scale = {
            let mut st = lock(m);
            if st.failed.is_some() || st.at >= st.expected.len() {
                return;
            }
            match st.scale {
                Some(s) => s,
                None => {
                    st.held.insert(sf.index, Held::of(f));
                    self.settle(&mut st);
                    return;
                }
            }
        };
        // The scale is set: draw outside the lock (frames draw in parallel).
        let pics = self.draw(f, scale);
        let mut st = lock(m);
        if st.failed.is_some() {
            return;
        }
        match pics {
            Ok(p) => {
                st.ready.insert(sf.index, p);
                self.drain(&mut st);
            }
            Err(e) => fail(
                &mut st,
                format!("frame {} ({}): {e:#}", sf.index, path.display()),
            ),
        }
    }

    /// A frame of its sequence failed: the sequence's videos fail with it.
    pub fn frame_failed(&self, sf: &SeqFrame, path: &Path) {
        if let Some(m) = self.state(sf) {
            let mut st = lock(m);
            if st.failed.is_none() && st.at < st.expected.len() {
                let why = format!(
                    "frame {} ({}) failed, and a video needs every frame",
                    sf.index,
                    path.display()
                );
                fail(&mut st, why);
            }
        }
    }

    fn draw(&self, f: &Frame<'_>, scale: Option<DepthRange>) -> Result<Pictures> {
        let opts = PictureOptions {
            depth_range: scale,
            ..self.settings.pictures
        };
        self.settings
            .kinds
            .iter()
            .map(|&k| picture_of(k, f, &opts))
            .collect()
    }

    /// Sets the scale once the frames it comes from are held, then draws the held frames.
    fn settle(&self, st: &mut SeqState) {
        let first = &st.expected[..st.expected.len().min(SCALE_FRAMES)];
        let known = st.closed || first.len() == SCALE_FRAMES;
        if known && first.iter().all(|i| st.held.contains_key(i)) {
            let scale = scale_of(first.iter().filter_map(|i| st.held.get(i).map(Held::frame)));
            st.scale = Some(scale);
            if let (Some(r), false) = (scale, crate::warn::quiet()) {
                crate::errln!(
                    "{}: videos on a fixed depth scale of {},{} m from the first {} frames \
                     (--depth-range MIN,MAX sets one)",
                    st.seq.source.display(),
                    r.min_m,
                    r.max_m,
                    first.len()
                );
            }
            let held = std::mem::take(&mut st.held);
            for (i, h) in held {
                match self.draw(&h.frame(), scale) {
                    Ok(p) => {
                        st.ready.insert(i, p);
                    }
                    Err(e) => return fail(st, format!("frame {i}: {e:#}")),
                }
            }
            self.drain(st);
        } else if st.held.len() + st.ready.len() > self.max_pending {
            self.overflow(st);
        }
    }

    fn overflow(&self, st: &mut SeqState) {
        let why = format!(
            "more than {} frames arrived before frame {} (the reorder bound)",
            self.max_pending,
            st.expected.get(st.at).copied().unwrap_or_default()
        );
        fail(st, why);
    }

    /// Encodes the frames whose turn it is; ends the videos when the last one is in.
    fn drain(&self, st: &mut SeqState) {
        while let Some(&next) = st.expected.get(st.at) {
            let Some(pics) = st.ready.remove(&next) else {
                break;
            };
            if let Err(e) = self.encode(st, &pics) {
                return fail(st, format!("frame {next}: {e:#}"));
            }
            st.at += 1;
        }
        if st.ready.len() > self.max_pending {
            return self.overflow(st);
        }
        if st.closed && st.at == st.expected.len() && st.failed.is_none() {
            for enc in std::mem::take(&mut st.encoders) {
                match enc.finish() {
                    Ok(p) => st.written.push(p),
                    Err(e) => return fail(st, format!("{e:#}")),
                }
            }
        }
    }

    fn encode(&self, st: &mut SeqState, pics: &Pictures) -> Result<()> {
        if st.encoders.is_empty() {
            for (&kind, (w, h, _)) in self.settings.kinds.iter().zip(pics) {
                let path = crate::cmd::infer::outputs::output_path(
                    &self.settings.out_dir,
                    &st.seq.rel_stem,
                    kind,
                );
                st.encoders.push(VideoEncoder::start(
                    &self.settings.tool,
                    &path,
                    *w,
                    *h,
                    st.fps,
                )?);
            }
        }
        for (enc, (w, h, rgb)) in st.encoders.iter_mut().zip(pics) {
            if enc.size() != (*w, *h) {
                let (w0, h0) = enc.size();
                bail!(
                    "its picture is {w}×{h}, the sequence's first was {w0}×{h0}: a video needs \
                     frames of one size"
                );
            }
            enc.write_frame(rgb)?;
        }
        Ok(())
    }

    /// Ends every sequence: those complete have their videos in place; the others fail
    /// (their temporaries removed).
    pub fn finish(self) -> Vec<SeqOutcome> {
        let mut out: Vec<SeqOutcome> = self
            .seqs
            .into_values()
            .map(|m| {
                let mut st = m
                    .into_inner()
                    .unwrap_or_else(std::sync::PoisonError::into_inner);
                if st.failed.is_none() && !st.closed {
                    fail(&mut st, "the run stopped before its last frame".into());
                }
                if st.failed.is_none() && st.expected.is_empty() {
                    fail(&mut st, "it has no frames".into());
                }
                if st.failed.is_none() && st.at < st.expected.len() {
                    let why = format!(
                        "only {} of its {} frames were done (frame {} is missing)",
                        st.at,
                        st.expected.len(),
                        st.expected[st.at]
                    );
                    fail(&mut st, why);
                }
                let frames = st.at as u64;
                let result = match st.failed.take() {
                    Some(why) => Err(why),
                    None => Ok(std::mem::take(&mut st.written)),
                };
                SeqOutcome {
                    seq: st.seq.clone(),
                    result,
                    frames,
                    depth_range: st.scale.flatten(),
                    fps: st.fps,
                }
            })
            .collect();
        out.sort_by(|a, b| a.seq.rel_stem.cmp(&b.seq.rel_stem));
        out
    }
}

/// Fails a sequence: its encoders are dropped (FFmpeg stopped, temporaries removed) and
/// nothing more is kept for it.
fn fail(st: &mut SeqState, why: String) {
    st.encoders.clear();
    st.held.clear();
    st.ready.clear();
    for p in st.written.drain(..) {
        let _ = std::fs::remove_file(p);
    }
    st.failed.get_or_insert(why);
}

impl SeqOutcome {
    /// A failed sequence's videos as one more failure of the run, named by its source.
    pub fn failure(&self) -> Option<(PathBuf, anyhow::Error)> {
        let why = self.result.as_ref().err()?;
        let msg = format!(
            "no video written for {}: {why}",
            self.seq.rel_stem.display()
        );
        Some((self.seq.source.clone(), anyhow::anyhow!(msg)))
    }

    /// The `--json` entry of the sequence: its stem, source, files (or error), frames,
    /// frame rate, depth scale and encoder.
    pub fn json(&self, tool: Option<&VideoTool>) -> serde_json::Value {
        let (files, error): (Vec<String>, Option<&String>) = match &self.result {
            Ok(f) => (f.iter().map(|p| p.display().to_string()).collect(), None),
            Err(e) => (Vec::new(), Some(e)),
        };
        serde_json::json!({
            "sequence": self.seq.rel_stem.display().to_string(),
            "source": self.seq.source.display().to_string(),
            "files": files,
            "error": error,
            "frames": self.frames,
            "fps": self.fps,
            "depth_range": self.depth_range.map(|r| [r.min_m, r.max_m]),
            "encoder": tool.map(|t| t.encoder.name()),
        })
    }
}

#[cfg(test)]
#[path = "sequence_writer_tests.rs"]
mod tests;
