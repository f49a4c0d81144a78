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

/// The video being decoded.
struct Current {
    v: usize,
    reader: FrameReader,
    decider: super::select::Decider,
    taken: u64,
}

pub(super) struct Frames<'v, 'a> {
    videos: &'v Videos<'a>,
    next: usize,
    cur: Option<Current>,
}

impl<'v, 'a> Frames<'v, 'a> {
    /// The frames of `videos`, from the first.
    pub(super) fn new(videos: &'v Videos<'a>) -> Self {
        Frames {
            videos,
            next: 0,
            cur: None,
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
            let done = !c.overwrite && record::frame_done(c.record, c.out, &stem, c.kinds, c.sets);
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
            return Some(InputItem {
                path: path.clone(),
                rel_stem: stem,
                problem: None,
                seq: Some(SeqFrame {
                    seq: video.seq.clone(),
                    index: frame.index,
                    time_s: frame.time_s,
                }),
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
                self.cur = None; // kills the decoder
                return None;
            }
            if self.cur.is_some() {
                if let Some(item) = self.next_of_current() {
                    return Some(item);
                }
                self.cur = None;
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
                    })
                }
                Err(e) => vs.fail(
                    &video.seq.source,
                    anyhow!("cannot start {}: {e}", tools.ffmpeg.display()),
                ),
            }
        }
    }
}
