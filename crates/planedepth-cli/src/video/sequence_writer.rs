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
use crate::render::picture::{self, DepthRange, PictureOptions};
use crate::render::{self, Frame, OutputKind};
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

/// The picture of video `kind` of a frame, as interleaved RGB.
pub fn picture_of(
    kind: OutputKind,
    f: &Frame<'_>,
    opts: &PictureOptions,
) -> Result<(usize, usize, Vec<u8>)> {
    Ok(match kind {
        OutputKind::ColorVideo => {
            let c = picture::color_picture(f, opts);
            (c.width, c.height, c.data)
        }
        OutputKind::GroundVideo => {
            let rgb = f
                .ground_prob
                .iter()
                .flat_map(|&p| [if p > 0.5 { 255 } else { 0 }; 3])
                .collect();
            (f.width, f.height, rgb)
        }
        OutputKind::PanelVideo => {
            let c = render::panel::render(f, opts);
            (c.width, c.height, c.data)
        }
        other => bail!("internal: {other:?} is not a video output"),
    })
}

/// The fixed scale of a sequence from its first frames: the nearest and the farthest depth
/// of their own (monodepth2) scales, `None` when no frame has a valid pixel.
pub fn scale_of<'a>(frames: impl IntoIterator<Item = Frame<'a>>) -> Option<DepthRange> {
    let own = PictureOptions::default();
    let (mut near, mut far) = (f32::INFINITY, 0.0f32);
    for f in frames {
        let s = picture::depth_scale(&f, &own);
        let Some(bf) = s.bf else { continue };
        let (n, d) = (bf / s.vmax, bf / s.vmin);
        if n.is_finite() && n > 0.0 && d.is_finite() && d > 0.0 {
            near = near.min(n);
            far = far.max(d);
        }
    }
    if !near.is_finite() {
        return None;
    }
    // A frame of one disparity: a scale of some width, as `--depth-range` needs.
    let far = if far > near { far } else { near * 1.01 };
    Some(DepthRange {
        min_m: near,
        max_m: far,
    })
}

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
        let seqs = sequences
            .into_iter()
            .map(|(seq, mut expected)| {
                expected.sort_unstable();
                expected.dedup();
                let scale = settings.pictures.depth_range.map(Some);
                let st = SeqState {
                    seq: seq.clone(),
                    expected,
                    fps: seq.fps,
                    closed: true,
                    at: 0,
                    scale,
                    held: BTreeMap::new(),
                    ready: BTreeMap::new(),
                    encoders: Vec::new(),
                    failed: None,
                    written: Vec::new(),
                };
                (seq.rel_stem.clone(), Mutex::new(st))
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
        for (seq, fps) in open {
            let st = SeqState {
                seq: seq.clone(),
                expected: Vec::new(),
                fps,
                closed: false,
                at: 0,
                scale: self.settings.pictures.depth_range.map(Some),
                held: BTreeMap::new(),
                ready: BTreeMap::new(),
                encoders: Vec::new(),
                failed: None,
                written: Vec::new(),
            };
            self.seqs.insert(seq.rel_stem.clone(), Mutex::new(st));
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
mod tests {
    use super::super::encode::{find_ffmpeg, Encoder};
    use super::*;

    const W: usize = 16;
    const H: usize = 16;

    /// Lossless RGB video through the system's FFmpeg, or `None` (the test is skipped).
    fn tool() -> Option<VideoTool> {
        match find_ffmpeg("test") {
            Ok(ffmpeg) => Some(VideoTool {
                ffmpeg,
                encoder: Encoder::H264RgbLossless,
            }),
            Err(e) => {
                eprintln!("skipped: {e:#}");
                None
            }
        }
    }

    fn decode(tool: &VideoTool, path: &Path) -> Vec<Vec<u8>> {
        let out = std::process::Command::new(&tool.ffmpeg)
            .args(["-v", "error", "-i"])
            .arg(path)
            .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        out.stdout.chunks(W * H * 3).map(<[u8]>::to_vec).collect()
    }

    /// Frame `i`'s maps: its first `i + 1` pixels are ground (so the video says which
    /// frame came where), disparity `1 + i` everywhere (depth `10 / (1 + i)`).
    fn maps(i: usize) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let ground = (0..W * H).map(|k| if k <= i { 1.0 } else { 0.0 }).collect();
        let disp = vec![1.0 + i as f32; W * H];
        let depth = disp.iter().map(|d| 10.0 / d).collect();
        (depth, disp, ground)
    }

    fn frame<'a>(m: &'a (Vec<f32>, Vec<f32>, Vec<f32>)) -> Frame<'a> {
        Frame {
            width: W,
            height: H,
            depth: &m.0,
            disp: &m.1,
            ground_prob: &m.2,
            confidence: &[],
            rgb: &[],
            intrinsics: [10.0, 10.0, 8.0, 8.0],
        }
    }

    fn writers(
        tool: &VideoTool,
        dir: &Path,
        n: u64,
        range: Option<DepthRange>,
    ) -> (SequenceWriters, Arc<Sequence>) {
        let seq = Arc::new(Sequence {
            rel_stem: PathBuf::from("seq"),
            source: dir.join("frames"),
            fps: 5.0,
            frames: Some(n),
        });
        let settings = VideoSettings {
            tool: tool.clone(),
            kinds: vec![OutputKind::GroundVideo],
            out_dir: dir.to_path_buf(),
            pictures: PictureOptions {
                legend: false,
                depth_range: range,
            },
        };
        let w = SequenceWriters::new(settings, vec![(seq.clone(), (0..n).collect())], 1);
        (w, seq)
    }

    fn sf(seq: &Arc<Sequence>, index: u64) -> SeqFrame {
        SeqFrame {
            seq: seq.clone(),
            index,
            time_s: index as f64 / seq.fps,
        }
    }

    #[test]
    fn frames_done_out_of_order_are_encoded_in_order() {
        let Some(tool) = tool() else { return };
        let order = [2usize, 0, 4, 1, 3, 6, 5, 9, 7, 8, 11, 10];
        // With --depth-range (drawn at once) and without (held until the scale is set).
        for range in [
            Some(DepthRange {
                min_m: 1.0,
                max_m: 20.0,
            }),
            None,
        ] {
            let d = tempfile::tempdir().unwrap();
            let (w, seq) = writers(&tool, d.path(), order.len() as u64, range);
            for &i in &order {
                let m = maps(i);
                w.frame_done(&sf(&seq, i as u64), Path::new("x.png"), &frame(&m));
            }
            let out = w.finish();
            assert_eq!(out.len(), 1);
            let files = out[0].result.clone().unwrap();
            assert_eq!(files, vec![d.path().join("seq_ground.mp4")]);
            assert_eq!(out[0].frames, order.len() as u64);
            let frames = decode(&tool, &files[0]);
            assert_eq!(frames.len(), order.len());
            for (i, f) in frames.iter().enumerate() {
                let white = f.chunks(3).filter(|p| p == &[255, 255, 255]).count();
                assert_eq!(white, i + 1, "video frame {i}");
            }
            // Without --depth-range the scale is that of the first 8 frames: the nearest
            // depth 10/8 m (frame 7), the farthest 10 m (frame 0).
            if range.is_none() {
                let r = out[0].depth_range.unwrap();
                assert!((r.min_m - 1.25).abs() < 1e-5 && (r.max_m - 10.0).abs() < 1e-5);
            }
            let names: Vec<_> = std::fs::read_dir(d.path()).unwrap().collect();
            assert_eq!(names.len(), 1, "only the video is left");
        }
    }

    #[test]
    fn a_failed_frame_fails_the_video_and_nothing_waits_for_it() {
        let Some(tool) = tool() else { return };
        let d = tempfile::tempdir().unwrap();
        let range = Some(DepthRange {
            min_m: 1.0,
            max_m: 20.0,
        });
        let (w, seq) = writers(&tool, d.path(), 6, range);
        for i in [0, 1, 3] {
            let m = maps(i);
            w.frame_done(&sf(&seq, i as u64), Path::new("x.png"), &frame(&m));
        }
        w.frame_failed(&sf(&seq, 2), Path::new("frames/2.png"));
        for i in [4, 5] {
            let m = maps(i);
            w.frame_done(&sf(&seq, i as u64), Path::new("x.png"), &frame(&m));
        }
        let out = w.finish();
        let e = out[0].result.clone().unwrap_err();
        assert!(e.contains("frame 2 (frames/2.png) failed"), "{e}");
        assert_eq!(
            std::fs::read_dir(d.path()).unwrap().count(),
            0,
            "no video, no temporary"
        );
        // A sequence whose last frames never came fails when the run ends.
        let (w, seq) = writers(&tool, d.path(), 3, range);
        let m = maps(0);
        w.frame_done(&sf(&seq, 0), Path::new("x.png"), &frame(&m));
        let e = w.finish()[0].result.clone().unwrap_err();
        assert!(e.contains("only 1 of its 3 frames"), "{e}");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0);
    }

    #[test]
    fn the_reorder_buffer_is_bounded() {
        let Some(tool) = tool() else { return };
        let d = tempfile::tempdir().unwrap();
        let range = Some(DepthRange {
            min_m: 1.0,
            max_m: 20.0,
        });
        let n = 40u64;
        let (w, seq) = writers(&tool, d.path(), n, range);
        assert_eq!(w.max_pending(), SCALE_FRAMES + 4);
        // Frame 0 never comes: the frames after it may not pile up.
        for i in 1..n as usize {
            let m = maps(i % 200);
            w.frame_done(&sf(&seq, i as u64), Path::new("x.png"), &frame(&m));
        }
        let e = w.finish()[0].result.clone().unwrap_err();
        assert!(e.contains("the reorder bound"), "{e}");
    }

    #[test]
    fn the_scale_spans_the_first_frames() {
        let (a, b) = (maps(0), maps(3));
        let r = scale_of([frame(&a), frame(&b)]).unwrap();
        assert_eq!((r.min_m, r.max_m), (2.5, 10.0));
        let none = (vec![0.0; 4], vec![0.0; 4], vec![]);
        let f = Frame {
            width: 2,
            height: 2,
            ..frame(&none)
        };
        assert_eq!(scale_of([f]), None);
    }
}
