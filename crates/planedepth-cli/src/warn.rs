//! Warnings on stderr: each printed once per run, all silenced by `--quiet`.
//!
//! A warning that concerns many frames ([`per_frame`]) is printed in full at its first frame
//! and counted after; at the end of the run ([`finish`]) one line names the first frame and
//! how many more it concerned: `warning: 13 frames are squashed …: IMG_1.png and 12 more`.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

static QUIET: AtomicBool = AtomicBool::new(false);
static SAID: Mutex<BTreeSet<String>> = Mutex::new(BTreeSet::new());
static FRAMES: Mutex<Tally> = Mutex::new(Tally::new());

/// Silences (or restores) warnings and progress output for the rest of the process.
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::SeqCst);
}

/// Whether `--quiet` is in force.
pub fn quiet() -> bool {
    QUIET.load(Ordering::SeqCst)
}

/// Prints `warning: MESSAGE` on stderr unless quiet or a warning of the same `key` was
/// already printed in this process (`message` is built only when printed). Returns whether
/// it printed.
pub fn once(key: &str, message: impl FnOnce() -> String) -> bool {
    if quiet() {
        return false;
    }
    let new = SAID
        .lock()
        .map(|mut said| said.insert(key.to_string()))
        .unwrap_or(true);
    if new {
        crate::errln!("warning: {}", message());
    }
    new
}

/// `first` alone, or `first and N more` when `count` frames were concerned.
pub fn first_and_more(first: &str, count: usize) -> String {
    match count {
        0 | 1 => first.to_string(),
        n => format!("{first} and {} more", n - 1),
    }
}

/// One per-frame warning's frames: the first one's name, how many, and the summary's words.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Seen {
    first: String,
    count: usize,
    summary: String,
}

/// The frames each per-frame warning concerned, by key.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Tally {
    seen: BTreeMap<String, Seen>,
}

impl Tally {
    /// An empty tally.
    pub const fn new() -> Self {
        Tally {
            seen: BTreeMap::new(),
        }
    }

    /// Counts `frame` for warning `key` (`summary`: what the frames have in common, built only
    /// at the first); returns whether it is the warning's first frame.
    pub fn note(&mut self, key: &str, frame: &str, summary: impl FnOnce() -> String) -> bool {
        match self.seen.get_mut(key) {
            Some(s) => {
                s.count += 1;
                false
            }
            None => {
                self.seen.insert(
                    key.to_string(),
                    Seen {
                        first: frame.to_string(),
                        count: 1,
                        summary: summary(),
                    },
                );
                true
            }
        }
    }

    /// The closing lines, one per warning that concerned more than one frame:
    /// `N frames SUMMARY: FIRST and N-1 more`; the tally is emptied.
    pub fn take_summaries(&mut self) -> Vec<String> {
        std::mem::take(&mut self.seen)
            .into_values()
            .filter(|s| s.count > 1)
            .map(|s| {
                format!(
                    "{} frames {}: {}",
                    s.count,
                    s.summary,
                    first_and_more(&s.first, s.count)
                )
            })
            .collect()
    }
}

/// A warning about one frame among many: the first frame's prints `warning: MESSAGE` (unless
/// quiet), later ones are only counted, and [`finish`] names the first and the count
/// (`summary`: what the frames have in common, e.g. `are squashed to the model's aspect`).
pub fn per_frame(
    key: &str,
    frame: &str,
    message: impl FnOnce() -> String,
    summary: impl FnOnce() -> String,
) {
    let first = FRAMES
        .lock()
        .map(|mut t| t.note(key, frame, summary))
        .unwrap_or(false);
    if first && !quiet() {
        crate::errln!("warning: {}", message());
    }
}

/// Prints the summary of every per-frame warning that concerned more than one frame
/// (`warning: 13 frames …: IMG_1.png and 12 more`) unless quiet; called once at the end of
/// each command.
pub fn finish() {
    let lines = FRAMES
        .lock()
        .map(|mut t| t.take_summaries())
        .unwrap_or_default();
    if !quiet() {
        for l in lines {
            crate::errln!("warning: {l}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_frame_and_count() {
        assert_eq!(first_and_more("IMG_1.png", 1), "IMG_1.png");
        assert_eq!(first_and_more("IMG_1.png", 13), "IMG_1.png and 12 more");
        let mut t = Tally::new();
        assert!(t.note("aspect", "IMG_1.png", || "are squashed".into()));
        let mut built = false;
        for i in 2..=13 {
            let first = t.note("aspect", &format!("IMG_{i}.png"), || {
                built = true;
                String::new()
            });
            assert!(!first);
        }
        assert!(!built, "the summary is built once");
        assert!(t.note("focal", "a.png", || "use the KITTI focal".into()));
        assert_eq!(
            t.take_summaries(),
            vec!["13 frames are squashed: IMG_1.png and 12 more"],
            "a warning of one frame needs no summary"
        );
        assert!(t.take_summaries().is_empty());
        assert!(
            t.note("aspect", "IMG_9.png", String::new),
            "a new run starts over"
        );
    }
}
