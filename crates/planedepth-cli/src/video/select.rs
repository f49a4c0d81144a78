//! Which frames of a video a run takes: `--start T`, `--end T` and `--every N`.
//!
//! `T` is either seconds of presentation time (`2.5` or `2.5s`) or a frame number in decode
//! order (`f120`: the 121st frame the decoder delivers, counted from 0). The range is
//! half-open: a frame is in it when it is at or after `--start` and before `--end`. Among
//! the frames in range, the first and then every `N`-th (in decode order) are taken, so
//! `--every 5` from the start takes frames 0, 5, 10, … and `--start f3 --every 5` frames
//! 3, 8, 13, …. Times are the frames' own timestamps (variable frame rate is handled:
//! nothing assumes index / fps).

use std::fmt;
use std::str::FromStr;

/// A point in a video: seconds, or a frame number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Point {
    /// Presentation time in seconds from the start of the video.
    Seconds(f64),
    /// Frame number in decode order, from 0.
    Frame(u64),
}

impl FromStr for Point {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let t = s.trim();
        let syntax = "expected seconds (`2.5` or `2.5s`) or a frame number (`f120`)";
        if let Some(n) = t.strip_prefix('f') {
            return n
                .parse::<u64>()
                .map(Point::Frame)
                .map_err(|_| format!("{s:?}: {syntax}"));
        }
        let secs = t.strip_suffix('s').unwrap_or(t);
        match secs.parse::<f64>() {
            Ok(v) if v.is_finite() && v >= 0.0 => Ok(Point::Seconds(v)),
            Ok(_) => Err(format!("{s:?}: must be a finite number of seconds >= 0")),
            Err(_) => Err(format!("{s:?}: {syntax}")),
        }
    }
}

impl fmt::Display for Point {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Point::Seconds(s) => write!(f, "{s}s"),
            Point::Frame(n) => write!(f, "f{n}"),
        }
    }
}

impl Point {
    /// Whether the frame `index` at `time_s` is at or after this point.
    fn reached(&self, index: u64, time_s: f64) -> bool {
        match *self {
            Point::Seconds(s) => time_s >= s,
            Point::Frame(n) => index >= n,
        }
    }
}

/// What to do with one decoded frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Process it.
    Take,
    /// Pass over it (decoding goes on).
    Skip,
    /// No later frame can be taken: stop decoding.
    Stop,
}

/// The selection of one run (the same for every video).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selection {
    /// `--start`: first point in range (inclusive).
    pub start: Option<Point>,
    /// `--end`: end of the range (exclusive).
    pub end: Option<Point>,
    /// `--every`: take every N-th frame in range (at least 1).
    pub every: u64,
}

impl Default for Selection {
    fn default() -> Self {
        Selection {
            start: None,
            end: None,
            every: 1,
        }
    }
}

impl Selection {
    /// Whether the range is empty before anything is decoded (`--end` not after `--start`,
    /// when both are of one kind).
    pub fn check(&self) -> Result<(), String> {
        match (self.start, self.end) {
            (Some(Point::Frame(a)), Some(Point::Frame(b))) if b <= a => Err(format!(
                "--end f{b} is not after --start f{a}: no frame is taken"
            )),
            (Some(Point::Seconds(a)), Some(Point::Seconds(b))) if b <= a => Err(format!(
                "--end {b}s is not after --start {a}s: no frame is taken"
            )),
            _ => Ok(()),
        }
    }

    /// A decider for one video (it counts the frames in range).
    pub fn decider(&self) -> Decider {
        Decider {
            sel: *self,
            in_range: 0,
        }
    }

    /// The settings that change the frame table, for the output record.
    pub fn settings(&self) -> Vec<(&'static str, String)> {
        let text = |p: Option<Point>| p.map_or("(none)".to_string(), |p| p.to_string());
        vec![
            ("every", self.every.to_string()),
            ("start", text(self.start)),
            ("end", text(self.end)),
        ]
    }

    /// Whether any of the flags was given.
    pub fn is_default(&self) -> bool {
        *self == Selection::default()
    }
}

/// The selection applied to the frames of one video, in decode order.
#[derive(Debug, Clone)]
pub struct Decider {
    sel: Selection,
    in_range: u64,
}

impl Decider {
    /// Decides on the frame `index` (decode order) at `time_s`.
    pub fn decide(&mut self, index: u64, time_s: f64) -> Decision {
        if let Some(end) = self.sel.end {
            if end.reached(index, time_s) {
                return Decision::Stop;
            }
        }
        if let Some(start) = self.sel.start {
            if !start.reached(index, time_s) {
                return Decision::Skip;
            }
        }
        let k = self.in_range;
        self.in_range += 1;
        if k % self.sel.every.max(1) == 0 {
            Decision::Take
        } else {
            Decision::Skip
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn taken(sel: Selection, times: &[f64]) -> Vec<u64> {
        let mut d = sel.decider();
        let mut out = Vec::new();
        for (i, &t) in times.iter().enumerate() {
            match d.decide(i as u64, t) {
                Decision::Take => out.push(i as u64),
                Decision::Skip => {}
                Decision::Stop => break,
            }
        }
        out
    }

    #[test]
    fn points_parse_and_print() {
        assert_eq!("2.5".parse(), Ok(Point::Seconds(2.5)));
        assert_eq!("2.5s".parse(), Ok(Point::Seconds(2.5)));
        assert_eq!("f120".parse(), Ok(Point::Frame(120)));
        assert_eq!(" 0 ".parse(), Ok(Point::Seconds(0.0)));
        for bad in [
            "", "f", "f-1", "f1.5", "-1", "nan", "inf", "1m", "120f", "s",
        ] {
            assert!(bad.parse::<Point>().is_err(), "{bad}");
        }
        assert_eq!(Point::Frame(7).to_string(), "f7");
        assert_eq!(Point::Seconds(1.25).to_string(), "1.25s");
    }

    #[test]
    fn selection_by_frames_and_by_timestamps() {
        let cfr: Vec<f64> = (0..20).map(|i| i as f64 * 0.1).collect();
        let every5 = Selection {
            every: 5,
            ..Default::default()
        };
        assert_eq!(taken(every5, &cfr), [0, 5, 10, 15]);
        let s = Selection {
            start: Some(Point::Frame(3)),
            end: Some(Point::Frame(14)),
            every: 5,
        };
        assert_eq!(taken(s, &cfr), [3, 8, 13]);
        // Variable frame rate: 5 frames at 10 fps, then 2 fps; times decide, not index/fps.
        let vfr = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 1.0, 1.5, 2.0, 2.5];
        let s = Selection {
            start: Some(Point::Seconds(0.45)),
            end: Some(Point::Seconds(2.0)),
            every: 1,
        };
        assert_eq!(taken(s, &vfr), [5, 6, 7]);
        let s = Selection {
            start: Some(Point::Seconds(1.0)),
            ..Default::default()
        };
        assert_eq!(taken(s, &vfr), [6, 7, 8, 9]);
        let bad = Selection {
            start: Some(Point::Frame(5)),
            end: Some(Point::Frame(5)),
            every: 1,
        };
        assert!(bad.check().is_err());
        assert!(Selection::default().check().is_ok());
    }
}
