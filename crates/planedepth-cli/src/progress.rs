//! Progress shared by the batch commands: a bar on a terminal; when stderr is not a terminal
//! (a Slurm log, a pipe) a plain line every few seconds, `LABEL: DONE/TOTAL (RATE/s, eta T)`.
//! Both are silenced by `--quiet`.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// Seconds between plain progress lines (`PLANEDEPTH_PROGRESS_SECS` overrides, e.g. `0.5`).
pub const PLAIN_EVERY_S: f64 = 5.0;

fn plain_interval() -> Duration {
    let secs = std::env::var("PLANEDEPTH_PROGRESS_SECS")
        .ok()
        .and_then(|v| v.trim().parse::<f64>().ok())
        .filter(|v| v.is_finite() && *v > 0.0)
        .unwrap_or(PLAIN_EVERY_S);
    Duration::from_secs_f64(secs)
}

/// `90 s` → `1m30s`; under a minute as seconds.
pub fn human_duration(secs: f64) -> String {
    let s = secs.max(0.0).round() as u64;
    match s {
        0..=59 => format!("{s}s"),
        60..=3599 => format!("{}m{:02}s", s / 60, s % 60),
        _ => format!("{}h{:02}m", s / 3600, s % 3600 / 60),
    }
}

/// One plain progress line.
pub fn plain_line(what: &str, pos: u64, len: u64, elapsed_s: f64) -> String {
    let rate = pos as f64 / elapsed_s.max(1e-9);
    let eta = if rate > 0.0 {
        human_duration(len.saturating_sub(pos) as f64 / rate)
    } else {
        "?".into()
    };
    format!("{what}: {pos}/{len} ({rate:.2}/s, eta {eta})")
}

/// Prints [`plain_line`]s for `pb` every [`plain_interval`] until it finishes.
fn spawn_plain_lines(pb: ProgressBar, what: String) {
    let every = plain_interval();
    let start = Instant::now();
    std::thread::spawn(move || loop {
        std::thread::sleep(every);
        if pb.is_finished() {
            break;
        }
        let len = pb.length().unwrap_or(0);
        crate::errln!(
            "{}",
            plain_line(&what, pb.position(), len, start.elapsed().as_secs_f64())
        );
    });
}

/// A progress bar over `len` items labelled `what`, showing items/s and the ETA.
pub fn bar(len: u64, what: &str) -> ProgressBar {
    if crate::warn::quiet() {
        return ProgressBar::hidden();
    }
    if !std::io::stderr().is_terminal() {
        let pb = ProgressBar::hidden();
        pb.set_length(len);
        spawn_plain_lines(pb.clone(), what.to_string());
        return pb;
    }
    let pb = ProgressBar::new(len);
    // The rate is the run's average (items so far / time so far), as the final summary
    // reports it, not indicatif's smoothed estimate.
    let style = ProgressStyle::with_template(
        "{msg:>10} [{elapsed_precise}] {wide_bar} {pos}/{len} ({mean_rate}, eta {eta})",
    )
    .map(|st| {
        st.with_key(
            "mean_rate",
            |state: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                let rate = state.pos() as f64 / state.elapsed().as_secs_f64().max(1e-9);
                let _ = write!(w, "{rate:.2}/s");
            },
        )
    })
    .unwrap_or_else(|_| ProgressStyle::default_bar());
    pb.set_style(style);
    pb.set_message(what.to_string());
    pb
}

/// Seconds a step may run before [`Slow`] reports its progress.
pub const SLOW_AFTER_S: f64 = 2.0;

/// Progress of a step that is usually instant (reading a CSV, a bootstrap): silent for the
/// first [`SLOW_AFTER_S`] seconds (or `PLANEDEPTH_PROGRESS_SECS`, when that is shorter), then
/// a [`plain_line`] on stderr at that interval; `--quiet` silences it.
#[derive(Debug)]
pub struct Slow {
    what: String,
    start: Instant,
    next: Instant,
    every: Duration,
}

impl Slow {
    /// Starts the clock for step `what`.
    pub fn new(what: &str) -> Self {
        let every = plain_interval().min(Duration::from_secs_f64(SLOW_AFTER_S));
        let start = Instant::now();
        Slow {
            what: what.to_string(),
            start,
            next: start + every,
            every,
        }
    }

    /// Reports `pos` of `len` when the step has run long enough since the last report.
    pub fn tick(&mut self, pos: u64, len: u64) {
        if crate::warn::quiet() {
            return;
        }
        let now = Instant::now();
        if now < self.next {
            return;
        }
        self.next = now + self.every;
        let elapsed = now.duration_since(self.start).as_secs_f64();
        crate::errln!("{}", plain_line(&self.what, pos, len, elapsed));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_lines_read_well() {
        assert_eq!(
            plain_line("infer", 50, 150, 10.0),
            "infer: 50/150 (5.00/s, eta 20s)"
        );
        assert_eq!(plain_line("eval", 0, 10, 5.0), "eval: 0/10 (0.00/s, eta ?)");
        assert_eq!(human_duration(90.0), "1m30s");
        assert_eq!(human_duration(7300.0), "2h01m");
    }
}
