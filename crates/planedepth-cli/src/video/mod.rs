//! Video: frame sequences in and out of `planedepth infer` (docs/video.md).
//!
//! In: video files found by extension, described by `ffprobe` ([`probe`]), decoded frame
//! by frame by an `ffmpeg` child process ([`decode`]), selected by `--start`/`--end`/
//! `--every` ([`select`]) and fed to the prediction stream one frame at a time ([`input`]),
//! with the frame table `<stem>_frames.csv` and the output record kept by [`record`].
//!
//! Out: [`encode`] (the FFmpeg subprocess and the encoder choice), [`pictures`] (each
//! video's picture of a frame, the sequence's depth scale), [`sequence_writer`]
//! (per-sequence ordered writers on a fixed depth scale), [`frames_dir`] (`--as-video`
//! directories as sequences), [`request`] (checks of a run's video outputs before any work).

pub mod decode;
pub mod encode;
mod frames;
pub mod frames_dir;
pub mod input;
pub mod pictures;
pub mod probe;
pub mod record;
pub mod request;
pub mod select;
pub mod sequence_writer;
pub mod tools;

use std::path::Path;
use std::sync::{Arc, Mutex};

use planedepth::Image;

/// Video extensions picked up as inputs (case-insensitive).
pub const VIDEO_EXTENSIONS: [&str; 5] = ["mp4", "mkv", "mov", "webm", "avi"];

/// Whether `p` names a video by its extension.
pub fn is_video(p: &Path) -> bool {
    p.extension()
        .map(|e| VIDEO_EXTENSIONS.iter().any(|x| e.eq_ignore_ascii_case(x)))
        .unwrap_or(false)
}

/// The decoded pixels of one video frame, carried by its input item from the decoder to
/// [`planedepth::Job::load`], which takes them (so a frame's pixels live only while the
/// frame is in the stream). They are not part of the item's identity: two items compare
/// equal whatever pixels they carry, and a clone shares (not copies) them.
#[derive(Clone, Default)]
pub struct FramePixels(Option<Arc<Mutex<Option<Image>>>>);

impl FramePixels {
    /// Pixels to hand over once.
    pub fn new(image: Image) -> Self {
        FramePixels(Some(Arc::new(Mutex::new(Some(image)))))
    }

    /// Takes the pixels (`None` for an image file's item, or when already taken).
    pub fn take(&self) -> Option<Image> {
        self.0.as_ref()?.lock().ok()?.take()
    }
}

impl PartialEq for FramePixels {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl std::fmt::Debug for FramePixels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "FramePixels(decoded)"
        } else {
            "FramePixels(none)"
        })
    }
}

/// FFmpeg's error output in one line: the `error`/`fatal` lines (or, without any, the last
/// lines), without their `[name @ 0x…]` addresses, repeated lines once, at most three of
/// them and 400 characters, with a count of the rest.
pub fn summarise(stderr: &str) -> String {
    let clean = |l: &str| -> String {
        let mut s = l.trim().to_string();
        // `[h264 @ 0x55…] [error] msg` -> `h264: msg`
        if let Some(rest) = s.strip_prefix('[') {
            if let Some((name, tail)) = rest.split_once(']') {
                let name = name.split(" @ ").next().unwrap_or(name).to_string();
                let tail = tail.trim_start();
                let is_level = ["error", "fatal", "warning", "info"].contains(&name.as_str());
                s = if is_level {
                    tail.to_string()
                } else {
                    format!("{name}: {tail}")
                };
            }
        }
        for level in ["[error] ", "[fatal] ", "[warning] ", "[info] "] {
            s = s.replace(level, "");
        }
        s
    };
    let all: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    let bad: Vec<&str> = all
        .iter()
        .copied()
        .filter(|l| l.contains("[error]") || l.contains("[fatal]") || !l.contains("] ["))
        .collect();
    let pick = if bad.is_empty() { all } else { bad };
    let mut seen = Vec::new();
    for l in pick {
        let c = clean(l);
        if !c.is_empty() && !seen.contains(&c) {
            seen.push(c);
        }
    }
    if seen.is_empty() {
        return "no message from FFmpeg".into();
    }
    let n = seen.len();
    let mut text = seen[..n.min(3)].join("; ");
    if text.chars().count() > 400 {
        text = text.chars().take(400).collect::<String>() + "…";
    }
    if n > 3 {
        text.push_str(&format!(" (and {} more)", n - 3));
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summaries_are_short() {
        let err = "[NULL @ 0x5592602f7e80] [error] Invalid NAL unit size (1515870810 > 20).\n\
                   [h264 @ 0x55926059f340] [error] Invalid NAL unit size (1515870810 > 20).\n\
                   [h264 @ 0x55926059f340] [error] Error splitting the input into NAL units.\n\
                   [NULL @ 0x1] [error] missing picture in access unit with size 24\n\
                   [NULL @ 0x1] [error] other\n";
        let s = summarise(err);
        assert_eq!(
            s,
            "NULL: Invalid NAL unit size (1515870810 > 20).; h264: Invalid NAL unit size \
             (1515870810 > 20).; h264: Error splitting the input into NAL units. (and 2 more)"
        );
        assert_eq!(
            summarise("[error] t.mp4: Invalid data found when processing input\n"),
            "t.mp4: Invalid data found when processing input"
        );
        assert_eq!(summarise(""), "no message from FFmpeg");
        assert!(summarise(&"x".repeat(1000)).chars().count() <= 401);
        let p = FramePixels::new(Image {
            width: 1,
            height: 1,
            rgb: vec![1, 2, 3],
        });
        assert_eq!(p, FramePixels::default());
        let q = p.clone();
        assert_eq!(q.take().map(|i| i.rgb), Some(vec![1, 2, 3]));
        assert!(p.take().is_none());
    }
}
