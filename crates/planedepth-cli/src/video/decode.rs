//! Decoding a video with an `ffmpeg` child process: raw RGB8 frames on its stdout, one
//! `showinfo` line per frame on its stderr (the frame's number in decode order, its
//! timestamp and its size), read in step, so that no more than a frame or two is ever held.
//!
//! `ffmpeg` turns frames upright by the stream's rotation metadata (its default), keeps
//! every decoded frame with its own timestamp (`-fps_mode passthrough`: nothing is dropped
//! or repeated for a variable frame rate) and converts to RGB8 in its filter graph. Any
//! line it logs at the level `error` or `fatal` ends the video with a [`DecodeError`] at the
//! next frame (a corrupt or truncated stream). The child is killed and reaped when the
//! reader is dropped, whatever the reason (end of the video, an error, a consumer that
//! stops early).

use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::thread::JoinHandle;

use super::select::Decision;
use super::tools::Tools;

/// One decoded frame.
#[derive(Debug)]
pub struct Frame {
    /// Number in decode order, from 0.
    pub index: u64,
    /// Presentation time, seconds from the start of the video.
    pub time_s: f64,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `height` rows of `width` R, G, B bytes.
    pub rgb: Vec<u8>,
}

/// Why decoding stopped before the end of the video.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodeError {
    /// The frame that could not be decoded (the number of frames delivered before it).
    pub frame: u64,
    /// What went wrong, in a line (FFmpeg's own messages, summarised).
    pub message: String,
}

/// What the stderr reader saw, in the order FFmpeg logged it.
#[derive(Debug)]
enum Event {
    /// The filter's input time base, `num/den` seconds per tick.
    TimeBase(f64),
    /// A frame passed the filter: number, pts in ticks (None: no timestamp), size.
    Frame(u64, Option<i64>, usize, usize),
    /// A line at level error or fatal.
    Problem(String),
}

/// Parses one stderr line of `-loglevel level+info` output.
fn event(line: &str) -> Option<Event> {
    if line.contains("Parsed_showinfo_") {
        let (_, rest) = line.split_once("] [info] ")?;
        if let Some(tb) = rest.strip_prefix("config in time_base: ") {
            let tb = tb.split(',').next()?;
            let (n, d) = tb.split_once('/')?;
            let (n, d): (f64, f64) = (n.trim().parse().ok()?, d.trim().parse().ok()?);
            return (d > 0.0).then(|| Event::TimeBase(n / d));
        }
        // `key: value` or, once the number fills its column, `key:value` (`n:1000`,
        // `pts:12345678`): FFmpeg pads the numbers to a width, not the keys.
        let toks: Vec<&str> = rest.split_whitespace().collect();
        let value = |key: &str| -> Option<&str> {
            toks.iter().enumerate().find_map(|(i, t)| {
                let v = t.strip_prefix(key)?.strip_prefix(':')?;
                if v.is_empty() {
                    toks.get(i + 1).copied()
                } else {
                    Some(v)
                }
            })
        };
        if !toks.first().is_some_and(|t| t.starts_with("n:")) {
            return None;
        }
        let n = value("n").and_then(|n| n.parse::<u64>().ok());
        let pts = value("pts").and_then(|p| p.parse::<i64>().ok());
        let size = value("s").and_then(|s| {
            let (w, h) = s.split_once('x')?;
            Some((w.parse().ok()?, h.parse().ok()?))
        });
        // A frame line that cannot be read would leave its frame's pixels unclaimed (and the
        // decoder waiting): it is an error, not a line to skip.
        return Some(match (n, size) {
            (Some(n), Some((w, h))) => Event::Frame(n, pts, w, h),
            _ => Event::Problem(format!("[error] cannot read FFmpeg's frame line: {rest}")),
        });
    }
    (line.contains("[error] ") || line.contains("[fatal] ")).then(|| Event::Problem(line.into()))
}

/// A running decode of one video.
pub struct FrameReader {
    child: Child,
    stdout: ChildStdout,
    events: Receiver<Event>,
    stderr_thread: Option<JoinHandle<()>>,
    time_base: Option<f64>,
    fps: f64,
    last_time: Option<f64>,
    delivered: u64,
    scratch: Vec<u8>,
    finished: bool,
}

impl FrameReader {
    /// Starts `ffmpeg` on `path`; `fps` dates frames without a timestamp.
    pub fn start(tools: &Tools, path: &Path, fps: f64) -> std::io::Result<FrameReader> {
        let mut cmd = Command::new(&tools.ffmpeg);
        cmd.args([
            "-nostdin",
            "-hide_banner",
            "-nostats",
            "-loglevel",
            "level+info",
        ])
        .arg("-i")
        .arg(path)
        .args(["-map", "0:v:0", "-an", "-sn", "-dn"])
        .args(["-vf", "format=rgb24,showinfo=checksum=0"])
        .args(if tools.fps_mode {
            ["-fps_mode", "passthrough"]
        } else {
            ["-vsync", "passthrough"]
        })
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
        let mut child = cmd.spawn()?;
        let (Some(stdout), Some(stderr)) = (child.stdout.take(), child.stderr.take()) else {
            let _ = child.kill();
            let _ = child.wait();
            return Err(std::io::Error::other("ffmpeg started without pipes"));
        };
        let (tx, events) = channel();
        let stderr_thread = std::thread::spawn(move || {
            let mut r = BufReader::new(stderr);
            let mut buf = Vec::new();
            loop {
                buf.clear();
                match r.read_until(b'\n', &mut buf) {
                    Ok(0) | Err(_) => break,
                    Ok(_) => {
                        let line = String::from_utf8_lossy(&buf);
                        if let Some(e) = event(line.trim_end()) {
                            if tx.send(e).is_err() {
                                break;
                            }
                        }
                    }
                }
            }
        });
        Ok(FrameReader {
            child,
            stdout,
            events,
            stderr_thread: Some(stderr_thread),
            time_base: None,
            fps: if fps > 0.0 { fps } else { 30.0 },
            last_time: None,
            delivered: 0,
            scratch: Vec::new(),
            finished: false,
        })
    }

    /// The process id of the `ffmpeg` child (reaped when the reader is dropped).
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Frames delivered so far (decoded, taken or skipped).
    pub fn delivered(&self) -> u64 {
        self.delivered
    }

    fn fail(&mut self, problems: Vec<String>) -> DecodeError {
        self.finished = true;
        self.stop();
        DecodeError {
            frame: self.delivered,
            message: super::summarise(&problems.join("\n")),
        }
    }

    /// The next frame that `decide` takes (frames it skips are read and dropped); `None` at
    /// the end of the video or when `decide` says stop.
    pub fn next(
        &mut self,
        mut decide: impl FnMut(u64, f64) -> Decision,
    ) -> Result<Option<Frame>, DecodeError> {
        if self.finished {
            return Ok(None);
        }
        loop {
            let ev = match self.events.recv() {
                Ok(ev) => ev,
                Err(_) => return self.end(),
            };
            match ev {
                Event::TimeBase(tb) => self.time_base = Some(tb),
                Event::Problem(line) => {
                    // Lines logged right after it belong to the same failure.
                    let mut lines = vec![line];
                    while let Ok(Event::Problem(l)) = self.events.try_recv() {
                        lines.push(l);
                    }
                    return Err(self.fail(lines));
                }
                Event::Frame(n, pts, w, h) => {
                    let time_s = match (pts, self.time_base) {
                        (Some(p), Some(tb)) => p as f64 * tb,
                        _ => self.last_time.map_or(0.0, |t| t + 1.0 / self.fps),
                    };
                    self.last_time = Some(time_s);
                    let Some(len) = w.checked_mul(h).and_then(|p| p.checked_mul(3)) else {
                        return Err(self.fail(vec![format!("frame size {w}x{h} is too large")]));
                    };
                    let decision = decide(n, time_s);
                    if decision == Decision::Stop {
                        self.finished = true;
                        self.stop();
                        return Ok(None);
                    }
                    let mut buf = if decision == Decision::Take {
                        vec![0u8; len]
                    } else {
                        let mut s = std::mem::take(&mut self.scratch);
                        s.resize(len, 0);
                        s
                    };
                    if let Err(e) = self.stdout.read_exact(&mut buf) {
                        return Err(self.fail(vec![format!(
                            "ffmpeg's frame output ended inside frame {n}: {e}"
                        )]));
                    }
                    self.delivered += 1;
                    if decision == Decision::Take {
                        return Ok(Some(Frame {
                            index: n,
                            time_s,
                            width: w,
                            height: h,
                            rgb: buf,
                        }));
                    }
                    self.scratch = buf;
                }
            }
        }
    }

    /// FFmpeg closed its log: the video ended, well or not.
    fn end(&mut self) -> Result<Option<Frame>, DecodeError> {
        self.finished = true;
        let mut rest = Vec::new();
        let extra = self.stdout.read_to_end(&mut rest).unwrap_or(0);
        let status = self.child.wait();
        self.join();
        match status {
            Ok(s) if s.success() && extra == 0 => Ok(None),
            Ok(s) if s.success() => Err(DecodeError {
                frame: self.delivered,
                message: format!("ffmpeg wrote {extra} bytes that are no whole frame"),
            }),
            Ok(s) => Err(DecodeError {
                frame: self.delivered,
                message: format!("ffmpeg failed ({s})"),
            }),
            Err(e) => Err(DecodeError {
                frame: self.delivered,
                message: format!("cannot wait for ffmpeg: {e}"),
            }),
        }
    }

    /// Kills and reaps the child, and ends the stderr reader.
    fn stop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        self.join();
    }

    fn join(&mut self) {
        if let Some(t) = self.stderr_thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for FrameReader {
    fn drop(&mut self) {
        self.stop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn showinfo_and_problem_lines() {
        let tb = "[Parsed_showinfo_1 @ 0x55] [info] config in time_base: 1/10240, frame_rate: 10/1";
        assert!(matches!(event(tb), Some(Event::TimeBase(t)) if t == 1.0 / 10240.0));
        let f = "[Parsed_showinfo_1 @ 0x5594] [info] n:   6 pts:   1000 pts_time:1       \
                 pos:      5977 fmt:rgb24 sar:1/1 s:64x48 i:P iskey:0 type:P ";
        assert!(matches!(
            event(f),
            Some(Event::Frame(6, Some(1000), 64, 48))
        ));
        // Past the padded width the value touches its key.
        let big = "[Parsed_showinfo_1 @ 0x5594] [info] n:1000 pts:12345678 pts_time:1205.6 \
                   pos:  5977 fmt:rgb24 sar:1/1 s:320x96 i:P iskey:0 type:P ";
        assert!(matches!(
            event(big),
            Some(Event::Frame(1000, Some(12345678), 320, 96))
        ));
        let nopts = "[Parsed_showinfo_1 @ 0x1] [info] n: 2 pts: NOPTS pts_time:NOPTS s:8x2";
        assert!(matches!(event(nopts), Some(Event::Frame(2, None, 8, 2))));
        let side = "[Parsed_showinfo_1 @ 0x1] [info]   side data - User Data Unregistered:";
        assert!(event(side).is_none());
        let e = "[h264 @ 0x55926059f340] [error] Invalid NAL unit size (1515870810 > 20).";
        assert!(matches!(event(e), Some(Event::Problem(_))));
        assert!(event("[warning] -vsync is deprecated. Use -fps_mode").is_none());
    }
}
