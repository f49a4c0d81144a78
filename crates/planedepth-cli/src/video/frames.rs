//! The frames of a run's videos as the stream's input items: decoded lazily, one video
//! after the other, each frame checked (selection, size, resume) before it is sent.

use std::sync::atomic::Ordering;

use anyhow::anyhow;
use planedepth::Image;

use super::decode::FrameReader;
use super::input::Videos;
use super::record::{self, Row};
use crate::cmd::infer::inputs::InputItem;
use crate::cmd::infer::outputs;
use crate::sequence::SeqFrame;
use crate::video::sequence_writer::SequenceWriters;

/// The video being decoded.
struct Current {
    v: usize,
    reader: FrameReader,
    decider: super::select::Decider,
    taken: u64,
    /// How the decoding ended: `Some(None)` at the end of the stream, `Some(Some(why))` on
    /// a decode error; `None` while it goes on or when it stopped early.
    ended: Option<Option<String>>,
}

pub(super) struct Frames<'v, 'a> {
    videos: &'v Videos<'a>,
    writers: Option<&'v SequenceWriters>,
    next: usize,
    cur: Option<Current>,
}

impl<'v, 'a> Frames<'v, 'a> {
    /// The frames of `videos`, from the first (`writers`: the run's video outputs).
    pub(super) fn new(videos: &'v Videos<'a>, writers: Option<&'v SequenceWriters>) -> Self {
        Frames {
            videos,
            writers,
            next: 0,
            cur: None,
        }
    }

    /// The writers of the current video's video outputs, when this run writes them.
    fn writers_of(&self, v: usize) -> Option<&'v SequenceWriters> {
        self.writers.filter(|_| self.videos.list[v].videos_todo)
    }

    /// Ends the current video's decoding: its videos get what they were sent (`Err`: the
    /// decoding failed, and so do they).
    fn end_current(&mut self, why: Option<String>) {
        if let Some(cur) = self.cur.take() {
            if let Some(w) = self.writers_of(cur.v) {
                w.close(&self.videos.list[cur.v].seq, why);
            }
        }
    }

    /// The next frame of the current video to send, or `None` when it is over.
    fn next_of_current(&mut self) -> Option<InputItem> {
        let vs = self.videos;
        let c = &vs.ctx;
        let cur = self.cur.as_mut()?;
        let video = &vs.list[cur.v];
        let path = &video.seq.source;
        loop {
            let decider = &mut cur.decider;
            let frame = match cur.reader.next(|n, t| decider.decide(n, t)) {
                Ok(Some(f)) => f,
                Ok(None) => {
                    cur.ended = Some(None);
                    if cur.taken == 0 {
                        let why = if cur.reader.delivered() == 0 {
                            "has no frames (FFmpeg decoded none)".to_string()
                        } else if c.selection.is_default() {
                            "has no frames".to_string()
                        } else {
                            format!(
                                "none of its {} frames decoded is selected by --start, --end \
                                 and --every",
                                cur.reader.delivered()
                            )
                        };
                        vs.fail(path, anyhow!("{why}"));
                    }
                    return None;
                }
                Err(e) if e.frame == 0 && e.message.contains("after EOF") => {
                    vs.fail(path, anyhow!("has no frames ({})", e.message));
                    return None;
                }
                Err(e) => {
                    cur.ended = Some(Some(format!("decode error at frame {}", e.frame)));
                    vs.fail(
                        path,
                        anyhow!(
                            "decode error at frame {} (the frames before it were processed): {}",
                            e.frame,
                            e.message
                        ),
                    );
                    return None;
                }
            };
            if let Err(e) = planedepth::check_size(frame.width, frame.height) {
                vs.fail(path, anyhow!("frame {}: {e}", frame.index));
                return None;
            }
            let stem = record::frame_stem(&video.seq.rel_stem, frame.index);
            let clash = c.kinds.iter().find_map(|&k| {
                let p = outputs::output_path(c.out, &stem, k);
                c.inputs.which(&p).map(|i| (p, i.to_path_buf()))
            });
            if let Some((p, i)) = clash {
                let msg = format!(
                    "output {} of frame {} is an input of this run ({}): choose another --out",
                    p.display(),
                    frame.index,
                    i.display()
                );
                vs.fail(path, anyhow!(msg));
                return None;
            }
            let videos_todo = video.videos_todo && self.writers.is_some();
            let done = !videos_todo
                && !c.overwrite
                && record::frame_done(c.record, c.out, &stem, c.kinds, c.sets);
            let row = Row {
                index: frame.index,
                time_s: frame.time_s,
                stem: stem.clone(),
                sent: !done,
            };
            let taken_before = cur.taken;
            cur.taken += 1;
            if let Ok(mut t) = vs.tracks.lock() {
                t[cur.v].rows.push(row);
            }
            if done {
                vs.skipped.fetch_add(1, Ordering::SeqCst);
                continue;
            }
            if let Err(e) = vs.mark_ahead(cur.v, frame.index, taken_before) {
                vs.fail(path, e.context("cannot update the record of --out"));
                return None;
            }
            let image = Image {
                width: frame.width,
                height: frame.height,
                rgb: frame.rgb,
            };
            let sf = SeqFrame {
                seq: video.seq.clone(),
                index: frame.index,
                time_s: frame.time_s,
            };
            if let (true, Some(w)) = (videos_todo, self.writers) {
                w.expect(&sf);
            }
            return Some(InputItem {
                path: path.clone(),
                rel_stem: stem,
                problem: None,
                seq: Some(sf),
                pixels: super::FramePixels::new(image),
            });
        }
    }
}

impl Iterator for Frames<'_, '_> {
    type Item = InputItem;

    fn next(&mut self) -> Option<InputItem> {
        let vs = self.videos;
        loop {
            if vs.stop.load(Ordering::SeqCst) {
                self.end_current(Some("the run stopped".into())); // kills the decoder
                return None;
            }
            if self.cur.is_some() {
                if let Some(item) = self.next_of_current() {
                    return Some(item);
                }
                let why = match self.cur.as_mut().map(|c| c.ended.take()) {
                    Some(Some(why)) => why,
                    _ => Some("its decoding failed".into()),
                };
                self.end_current(why);
                continue;
            }
            let v = self.next;
            if v >= vs.list.len() {
                return None;
            }
            self.next += 1;
            let (Some(tools), video) = (&vs.tools, &vs.list[v]) else {
                return None;
            };
            match FrameReader::start(tools, &video.seq.source, video.seq.fps) {
                Ok(reader) => {
                    self.cur = Some(Current {
                        v,
                        reader,
                        decider: vs.ctx.selection.decider(),
                        taken: 0,
                        ended: None,
                    })
                }
                Err(e) => {
                    if let Some(w) = self.writers_of(v) {
                        w.close(&video.seq, Some("FFmpeg did not start".into()));
                    }
                    vs.fail(
                        &video.seq.source,
                        anyhow!("cannot start {}: {e}", tools.ffmpeg.display()),
                    )
                }
            }
        }
    }
}
