//! The video inputs of one `infer` run: checked before the stream ([`Videos::prepare`]),
//! then decoded lazily, frame by frame, as the stream pulls items ([`Videos::frames`]), and
//! finished after it ([`Videos::finish`]: the frame tables and the record).
//!
//! A frame whose outputs all exist and were made by this tool with this run's settings is
//! decoded (the decoder has to pass it) but not sent to the stream, so an interrupted run
//! resumes at the first missing frame. A video that fails (cannot be read, decode error
//! mid-stream, no frame selected) is one failure naming the file and, mid-stream, the frame;
//! the frames before it are written. Without `--keep-going` it ends the run's input.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use anyhow::{anyhow, Result};

use super::probe::{self, Probe};
use super::record::{self, Marks, Row};
use super::select::Selection;
use super::tools::Tools;
use crate::cmd::infer::inputs::InputItem;
use crate::cmd::infer::outputs::{self, OutputKind};
use crate::cmd::infer::plan;
use crate::cmd::infer::provenance::{self, Made, Provenance, Record, Sets};
use crate::sequence::Sequence;
use crate::video::sequence_writer::SequenceWriters;

/// What the video inputs need from the run.
pub struct Context<'a> {
    /// `--out`.
    pub out: &'a Path,
    /// The requested per-frame outputs.
    pub kinds: &'a [OutputKind],
    /// The requested video outputs (one video per input video, `<stem>_color.mp4` …).
    pub video_kinds: &'a [OutputKind],
    /// Their settings sets.
    pub sets: &'a Sets,
    /// The frame table's settings set.
    pub csv_set: Provenance,
    /// The record as it was before the run.
    pub record: &'a Record,
    /// The files the run reads.
    pub inputs: &'a plan::Inputs,
    /// `--overwrite`.
    pub overwrite: bool,
    /// `--keep-going`.
    pub keep_going: bool,
    /// `--start`, `--end`, `--every`.
    pub selection: Selection,
}

/// One video that passed the checks.
pub(super) struct Video {
    pub(super) seq: Arc<Sequence>,
    pub(super) probe: Probe,
    /// Whether this run writes the video's video outputs: then every selected frame is
    /// processed (a video needs them all), whatever per-frame outputs exist.
    pub(super) videos_todo: bool,
}

/// Per-video progress of the decoder, read after the stream.
#[derive(Default)]
pub(super) struct Track {
    pub(super) rows: Vec<Row>,
    /// Frames at or after this index are not marked pending yet.
    marked_until: u64,
}

/// The video inputs of a run.
pub struct Videos<'a> {
    pub(super) ctx: Context<'a>,
    pub(super) tools: Option<Tools>,
    pub(super) list: Vec<Video>,
    pub(super) tracks: Mutex<Vec<Track>>,
    marks: Mutex<Marks>,
    failures: Mutex<Vec<(PathBuf, anyhow::Error)>>,
    pub(super) skipped: AtomicUsize,
    pub(super) stop: AtomicBool,
}

/// Why `path` cannot be decoded as a file: missing, or not a regular file.
fn file_problem(path: &Path) -> Option<String> {
    match std::fs::metadata(path) {
        Err(e) => Some(format!("cannot read: {e}")),
        Ok(m) if m.is_file() => None,
        Ok(m) => {
            use std::os::unix::fs::FileTypeExt;
            let t = m.file_type();
            let what = if t.is_fifo() {
                "a FIFO (named pipe)"
            } else if t.is_char_device() || t.is_block_device() {
                "a device"
            } else if t.is_socket() {
                "a socket"
            } else {
                "not a regular file"
            };
            Some(format!(
                "is {what}, not a regular file: a video input must be a file (FFmpeg reads it \
                 twice, once to probe and once to decode); save the stream to a file first"
            ))
        }
    }
}

impl<'a> Videos<'a> {
    /// Checks the video inputs before anything is written: FFmpeg is there, each file is a
    /// regular file with a video stream this FFmpeg decodes, its outputs stay inside
    /// `--out`, and (without `--overwrite`) no existing output of it was made by something
    /// else or with other settings. Without `--keep-going` a bad video is the error.
    pub fn prepare(items: Vec<InputItem>, ctx: Context<'a>) -> Result<Videos<'a>> {
        let mut v = Videos {
            ctx,
            tools: None,
            list: Vec::new(),
            tracks: Mutex::new(Vec::new()),
            marks: Mutex::new(Marks::default()),
            failures: Mutex::new(Vec::new()),
            skipped: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
        };
        if items.is_empty() {
            return Ok(v);
        }
        let tools = Tools::find();
        let mut failed = Vec::new();
        let (mut foreign, mut other) = (Vec::new(), Vec::new());
        for it in items {
            let r = (|| -> Result<Video> {
                if let Some(p) = &it.problem {
                    anyhow::bail!("{p}");
                }
                if let Some(p) = file_problem(&it.path) {
                    anyhow::bail!("{p}");
                }
                let tools = tools.as_ref().map_err(|e| anyhow!("{e:#}"))?;
                let probe = probe::probe(tools, &it.path)?;
                let videos_todo = v.check_outputs(&it, &mut foreign, &mut other)?;
                let seq = Arc::new(Sequence {
                    rel_stem: it.rel_stem.clone(),
                    source: it.path.clone(),
                    fps: probe.fps,
                    frames: None,
                });
                Ok(Video {
                    seq,
                    probe,
                    videos_todo,
                })
            })();
            match r {
                Ok(video) => v.list.push(video),
                Err(e) => failed.push((it.path, e)),
            }
        }
        if !v.ctx.keep_going && !failed.is_empty() {
            let e = crate::failures::from_stream(failed, false).err();
            return Err(e.unwrap_or_else(|| anyhow!("internal: a video failed")));
        }
        if !v.ctx.overwrite {
            provenance::refusal(v.ctx.out, &foreign, &other)?;
        }
        v.tools = tools.ok();
        v.failures = Mutex::new(failed);
        let tracks = v.list.iter().map(|_| Track::default()).collect();
        v.tracks = Mutex::new(tracks);
        Ok(v)
    }

    /// The up-front check of one video's outputs (see [`Videos::prepare`]); returns whether
    /// its video outputs are to be written (asked for, and not all made with these settings).
    fn check_outputs(
        &self,
        it: &InputItem,
        foreign: &mut Vec<PathBuf>,
        other: &mut Vec<(PathBuf, Vec<String>)>,
    ) -> Result<bool> {
        let c = &self.ctx;
        let out_real = plan::resolve(c.out);
        let mut parents = Default::default();
        let first = record::frame_stem(&it.rel_stem, 0);
        let csv = record::csv_path(c.out, &it.rel_stem);
        let mut paths = vec![csv.clone()];
        paths.extend(
            c.kinds
                .iter()
                .map(|&k| outputs::output_path(c.out, &first, k)),
        );
        let videos: Vec<(PathBuf, OutputKind)> = c
            .video_kinds
            .iter()
            .map(|&k| (outputs::output_path(c.out, &it.rel_stem, k), k))
            .collect();
        paths.extend(videos.iter().map(|(p, _)| p.clone()));
        for p in &paths {
            plan::check_place(p, it, &out_real, c.out, c.inputs, &mut parents)?;
        }
        let mut videos_todo = false;
        for (p, k) in &videos {
            let Some(set) = c.sets.get(k) else { continue };
            if std::fs::symlink_metadata(p).is_err() {
                videos_todo = true;
                continue;
            }
            match record::made(c.record, c.out, p, set) {
                Made::Same => videos_todo |= c.overwrite,
                Made::Pending => videos_todo = true,
                Made::Foreign => {
                    videos_todo = true;
                    foreign.push(p.clone());
                }
                Made::Other(old) => {
                    videos_todo = true;
                    other.push((p.clone(), set.differences(&old)));
                }
            }
        }
        let mut existing: Vec<(PathBuf, &Provenance)> = Vec::new();
        for (p, k) in record::existing_frame_outputs(c.out, &it.rel_stem, c.kinds) {
            if let Some(set) = c.sets.get(&k) {
                existing.push((p, set));
            }
        }
        // The frame table lists the frames of the latest run over the video: one made by
        // this tool is replaced whatever its selection; one it did not make is refused.
        if std::fs::symlink_metadata(&csv).is_ok()
            && record::made(c.record, c.out, &csv, &c.csv_set) == Made::Foreign
        {
            foreign.push(csv);
        }
        for (p, now) in existing {
            match record::made(c.record, c.out, &p, now) {
                Made::Same | Made::Pending => {}
                Made::Foreign => foreign.push(p),
                Made::Other(old) => other.push((p.clone(), now.differences(&old))),
            }
        }
        Ok(videos_todo)
    }

    /// The sequences whose video outputs this run writes (their frames are all processed),
    /// each with its videos' frame rate: the source's over `--every`.
    pub fn sequences(&self) -> Vec<(Arc<Sequence>, f64)> {
        let every = self.ctx.selection.every.max(1) as f64;
        self.list
            .iter()
            .filter(|v| v.videos_todo)
            .map(|v| (v.seq.clone(), v.seq.fps / every))
            .collect()
    }

    /// Whether there is any video to decode.
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// The folders the videos' outputs go to.
    pub fn parents(&self) -> Vec<PathBuf> {
        let out = self.ctx.out;
        self.list
            .iter()
            .map(|v| {
                let p = record::csv_path(out, &v.seq.rel_stem);
                p.parent().unwrap_or(out).to_path_buf()
            })
            .collect()
    }

    /// About how many frames the stream gets (for the progress bar).
    pub fn estimate(&self) -> u64 {
        let every = self.ctx.selection.every.max(1);
        self.list
            .iter()
            .map(|v| v.probe.frames.unwrap_or(0).div_ceil(every))
            .sum()
    }

    /// Frames that were not sent because their outputs were all there.
    pub fn skipped(&self) -> usize {
        self.skipped.load(Ordering::SeqCst)
    }

    pub(super) fn fail(&self, path: &Path, e: anyhow::Error) {
        if !self.ctx.keep_going {
            self.stop.store(true, Ordering::SeqCst);
        }
        if let Ok(mut f) = self.failures.lock() {
            f.push((path.to_path_buf(), e));
        }
    }

    /// The frames to process, decoded as they are pulled, video after video; the frames of
    /// a video whose videos this run writes are announced to `writers` as they are sent.
    pub fn frames<'w>(
        &'w self,
        writers: Option<&'w SequenceWriters>,
    ) -> impl Iterator<Item = InputItem> + Send + 'w {
        super::frames::Frames::new(self, writers)
    }

    /// Marks frame `index` of video `v` (and the frames likely to follow) pending.
    pub(super) fn mark_ahead(&self, v: usize, index: u64, taken_before: u64) -> Result<()> {
        let c = &self.ctx;
        let seq = &self.list[v].seq;
        let every = c.selection.every.max(1);
        let mut tracks = self
            .tracks
            .lock()
            .map_err(|_| anyhow!("internal: poisoned"))?;
        let track = &mut tracks[v];
        if index < track.marked_until {
            return Ok(());
        }
        let chunk = taken_before.clamp(16, 4096);
        let mut paths = Vec::new();
        if index == 0 || track.marked_until == 0 {
            paths.push((record::csv_path(c.out, &seq.rel_stem), None));
            if self.list[v].videos_todo {
                for &kind in c.video_kinds {
                    paths.push((outputs::output_path(c.out, &seq.rel_stem, kind), Some(kind)));
                }
            }
        }
        for k in 0..chunk {
            let i = index + k * every;
            let stem = record::frame_stem(&seq.rel_stem, i);
            if k > 0 && !c.overwrite && record::frame_done(c.record, c.out, &stem, c.kinds, c.sets)
            {
                continue;
            }
            for &kind in c.kinds {
                paths.push((outputs::output_path(c.out, &stem, kind), Some(kind)));
            }
        }
        track.marked_until = index + chunk * every;
        drop(tracks);
        let mut marks = self
            .marks
            .lock()
            .map_err(|_| anyhow!("internal: poisoned"))?;
        marks.mark(c.out, &paths)
    }

    /// After the stream: writes each video's frame table (its frames whose outputs exist)
    /// and records what was written (`written`: the frames' output stems; `made`: the
    /// stems of the sequences whose videos were written). Returns the videos' failures.
    pub fn finish(
        &self,
        written: &[PathBuf],
        made: &[PathBuf],
    ) -> Result<Vec<(PathBuf, anyhow::Error)>> {
        let c = &self.ctx;
        let written: HashSet<PathBuf> = written.iter().chain(made).cloned().collect();
        let tracks = std::mem::take(&mut *self.tracks.lock().map_err(|_| anyhow!("poisoned"))?);
        let mut failures =
            std::mem::take(&mut *self.failures.lock().map_err(|_| anyhow!("poisoned"))?);
        let mut tables = Vec::new();
        for (video, track) in self.list.iter().zip(&tracks) {
            let rows: Vec<&Row> = track
                .rows
                .iter()
                .filter(|r| !r.sent || written.contains(&r.stem))
                .collect();
            if rows.is_empty() {
                continue;
            }
            let path = record::csv_path(c.out, &video.seq.rel_stem);
            match record::write_csv(&path, &rows) {
                Ok(()) => tables.push(path),
                Err(e) => failures.push((video.seq.source.clone(), e)),
            }
        }
        let marks = self.marks.lock().map_err(|_| anyhow!("poisoned"))?;
        marks.finish(c.out, &written, &tables, c.sets, &c.csv_set)?;
        Ok(failures)
    }
}
