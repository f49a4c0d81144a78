//! Writing a video through an FFmpeg subprocess: raw RGB frames on its stdin, one `.mp4`
//! out. FFmpeg is the system's (`PATH`, or the binary named by [`FFMPEG_ENV`]); its encoders
//! are listed once per run (`ffmpeg -encoders`) to choose H.264 (`libx264`, `yuv420p`) or,
//! where the build has no libx264, MPEG-4 part 2 (`mpeg4`), which every player reads.
//!
//! The video is written to a locked hidden temporary beside its final name
//! ([`crate::atomic::create_locked`]) and renamed into place by [`VideoEncoder::finish`];
//! an encoder dropped unfinished (a failed sequence) kills FFmpeg and removes the
//! temporary, so no half-written video is ever left under its name.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};

use anyhow::{bail, Context, Result};

/// Environment variable naming the `ffmpeg` binary to use instead of the one on `PATH`.
pub const FFMPEG_ENV: &str = "PLANEDEPTH_FFMPEG";
/// Environment variable that, set to `1`, makes every video lossless RGB H.264
/// (`libx264rgb -qp 0`): for tests that compare video frames with PNG outputs byte for byte.
pub const LOSSLESS_ENV: &str = "PLANEDEPTH_VIDEO_LOSSLESS";
/// What to install when no FFmpeg is found.
pub const INSTALL_HINT: &str = "install FFmpeg (Debian/Ubuntu: `apt-get install ffmpeg`) or \
     set PLANEDEPTH_FFMPEG to the path of an ffmpeg binary";

/// The codec a run's videos are encoded with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoder {
    /// H.264 through libx264, 4:2:0 (`yuv420p`), CRF 18: plays everywhere.
    H264,
    /// MPEG-4 part 2 (FFmpeg's own `mpeg4`), 4:2:0, `-q:v 2`: the fallback without libx264.
    Mpeg4,
    /// Lossless H.264 in RGB (`libx264rgb -qp 0`), only with [`LOSSLESS_ENV`] (tests).
    H264RgbLossless,
}

impl Encoder {
    /// FFmpeg's name of the encoder (`--json`'s `video_encoder`).
    pub fn name(self) -> &'static str {
        match self {
            Encoder::H264 => "libx264",
            Encoder::Mpeg4 => "mpeg4",
            Encoder::H264RgbLossless => "libx264rgb",
        }
    }

    /// The codec in words, for the run's note.
    pub fn describe(self) -> &'static str {
        match self {
            Encoder::H264 => "H.264 (libx264, yuv420p, CRF 18)",
            Encoder::Mpeg4 => "MPEG-4 part 2 (mpeg4, yuv420p; this FFmpeg has no libx264)",
            Encoder::H264RgbLossless => "lossless H.264 RGB (libx264rgb -qp 0)",
        }
    }

    fn args(self) -> &'static [&'static str] {
        match self {
            Encoder::H264 => &[
                "-c:v", "libx264", "-preset", "fast", "-crf", "18", "-pix_fmt", "yuv420p",
            ],
            Encoder::Mpeg4 => &["-c:v", "mpeg4", "-q:v", "2", "-pix_fmt", "yuv420p"],
            Encoder::H264RgbLossless => &[
                "-c:v",
                "libx264rgb",
                "-preset",
                "ultrafast",
                "-qp",
                "0",
                "-pix_fmt",
                "rgb24",
            ],
        }
    }
}

/// FFmpeg and the encoder chosen for a run.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoTool {
    /// The `ffmpeg` binary.
    pub ffmpeg: PathBuf,
    /// The encoder of every video of the run.
    pub encoder: Encoder,
}

/// The `ffmpeg` binary: [`FFMPEG_ENV`] when set (it must name an existing file), else the
/// first `ffmpeg` on `PATH`. `what` names what needs it, for the error.
pub fn find_ffmpeg(what: &str) -> Result<PathBuf> {
    if let Some(p) = std::env::var_os(FFMPEG_ENV).filter(|p| !p.is_empty()) {
        let p = PathBuf::from(p);
        if !p.is_file() {
            bail!(
                "{what} needs FFmpeg, but {FFMPEG_ENV}={} is not a file: {INSTALL_HINT}",
                p.display()
            );
        }
        return Ok(p);
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    for dir in std::env::split_paths(&path) {
        let p = dir.join("ffmpeg");
        if is_executable(&p) {
            return Ok(p);
        }
    }
    bail!("{what} needs FFmpeg, and there is no `ffmpeg` on PATH: {INSTALL_HINT}")
}

fn is_executable(p: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

/// The encoders an `ffmpeg -encoders` listing offers: `(libx264, libx264rgb, mpeg4)`.
pub fn parse_encoders(listing: &str) -> (bool, bool, bool) {
    let has = |name: &str| {
        listing.lines().any(|l| {
            let mut f = l.split_whitespace();
            // "V....D libx264   libx264 H.264 ...": flags, then the name.
            matches!((f.next(), f.next()), (Some(flags), Some(n)) if flags.starts_with('V') && n == name)
        })
    };
    (has("libx264"), has("libx264rgb"), has("mpeg4"))
}

/// Finds FFmpeg and chooses the encoder (one `ffmpeg -encoders` call), before any work.
/// `what` names the outputs that need it, for the errors.
pub fn detect(what: &str) -> Result<VideoTool> {
    let ffmpeg = find_ffmpeg(what)?;
    let out = Command::new(&ffmpeg)
        .args(["-hide_banner", "-nostdin", "-encoders"])
        .stdin(Stdio::null())
        .output()
        .with_context(|| format!("{what}: cannot run {}: {INSTALL_HINT}", ffmpeg.display()))?;
    if !out.status.success() {
        bail!(
            "{what}: `{} -encoders` failed ({}): {INSTALL_HINT}",
            ffmpeg.display(),
            out.status
        );
    }
    let (x264, x264rgb, mpeg4) = parse_encoders(&String::from_utf8_lossy(&out.stdout));
    let lossless = std::env::var_os(LOSSLESS_ENV).is_some_and(|v| v == "1");
    let encoder = match (lossless, x264, x264rgb, mpeg4) {
        (true, _, true, _) => Encoder::H264RgbLossless,
        (true, _, false, _) => bail!(
            "{LOSSLESS_ENV}=1 needs the libx264rgb encoder, which {} lacks",
            ffmpeg.display()
        ),
        (false, true, _, _) => Encoder::H264,
        (false, false, _, true) => Encoder::Mpeg4,
        (false, false, _, false) => bail!(
            "{what}: {} has neither the libx264 nor the mpeg4 encoder: install a full FFmpeg \
             (Debian/Ubuntu: `apt-get install ffmpeg`) or set {FFMPEG_ENV}",
            ffmpeg.display()
        ),
    };
    Ok(VideoTool { ffmpeg, encoder })
}

/// The most bytes of FFmpeg's messages kept for an error.
const STDERR_TAIL: usize = 2000;

/// One video being written: FFmpeg reading raw `rgb24` frames of one size on its stdin.
pub struct VideoEncoder {
    child: Option<Child>,
    stdin: Option<ChildStdin>,
    stderr: Option<std::thread::JoinHandle<String>>,
    tmp: PathBuf,
    /// The temporary's lock, held until the rename.
    _lock: std::fs::File,
    path: PathBuf,
    width: usize,
    height: usize,
    frames: u64,
}

impl VideoEncoder {
    /// Starts FFmpeg writing `path` (through a temporary beside it) at `fps` frames per
    /// second, for frames of `width × height`. Odd sizes are padded by one black column
    /// on the right and/or one black row at the bottom (4:2:0 needs even sizes).
    pub fn start(
        tool: &VideoTool,
        path: &Path,
        width: usize,
        height: usize,
        fps: f64,
    ) -> Result<Self> {
        if width == 0 || height == 0 {
            bail!("{}: a frame of {width}×{height} pixels", path.display());
        }
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("cannot create directory {}", parent.display()))?;
        }
        let (tmp, lock) = crate::atomic::create_locked(path)
            .with_context(|| format!("writing {}", crate::failures::name(path)))?;
        let mut cmd = Command::new(&tool.ffmpeg);
        cmd.args(["-hide_banner", "-nostdin", "-loglevel", "error", "-y"])
            .args(["-f", "rawvideo", "-pix_fmt", "rgb24"])
            .arg("-s")
            .arg(format!("{width}x{height}"))
            .arg("-framerate")
            .arg(format!("{fps}"))
            .args(["-i", "pipe:0"]);
        if width % 2 == 1 || height % 2 == 1 {
            cmd.args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2:0:0:black"]);
        }
        cmd.args(tool.encoder.args())
            .args(["-an", "-movflags", "+faststart", "-f", "mp4"])
            .arg(&tmp)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        let mut child = match cmd.spawn() {
            Ok(c) => c,
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                return Err(e).with_context(|| {
                    format!(
                        "cannot start {} for {}",
                        tool.ffmpeg.display(),
                        path.display()
                    )
                });
            }
        };
        let stdin = child.stdin.take();
        let stderr = child.stderr.take().map(|mut s| {
            std::thread::spawn(move || {
                let mut buf = Vec::new();
                let _ = s.read_to_end(&mut buf);
                let from = buf.len().saturating_sub(STDERR_TAIL);
                String::from_utf8_lossy(&buf[from..]).trim().to_string()
            })
        });
        Ok(VideoEncoder {
            child: Some(child),
            stdin,
            stderr,
            tmp,
            _lock: lock,
            path: path.to_path_buf(),
            width,
            height,
            frames: 0,
        })
    }

    /// The frame size this video takes.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// FFmpeg's last messages (after it ended).
    fn messages(&mut self) -> String {
        self.stderr
            .take()
            .and_then(|h| h.join().ok())
            .filter(|s| !s.is_empty())
            .map(|s| format!(": ffmpeg says: {s}"))
            .unwrap_or_default()
    }

    /// Sends one frame: interleaved RGB, exactly `width × height × 3` bytes.
    pub fn write_frame(&mut self, rgb: &[u8]) -> Result<()> {
        if rgb.len() != self.width * self.height * 3 {
            bail!(
                "internal: a video frame of {} bytes for {}×{} pixels",
                rgb.len(),
                self.width,
                self.height
            );
        }
        let Some(stdin) = self.stdin.as_mut() else {
            bail!("internal: {} is already closed", self.path.display());
        };
        if let Err(e) = stdin.write_all(rgb) {
            self.stdin = None;
            if let Some(c) = self.child.as_mut() {
                let _ = c.wait();
            }
            let msg = self.messages();
            bail!(
                "FFmpeg stopped while writing {} (frame {}): {e}{msg}",
                self.path.display(),
                self.frames
            );
        }
        self.frames += 1;
        Ok(())
    }

    /// Ends the video: closes FFmpeg's input, waits for it, and moves the video into place.
    /// On any failure the temporary is removed and nothing is left under the video's name.
    pub fn finish(mut self) -> Result<PathBuf> {
        self.stdin = None; // EOF: FFmpeg flushes and writes the index
        let status = match self.child.take() {
            Some(mut c) => c.wait().context("cannot wait for FFmpeg")?,
            None => bail!("internal: {} has no FFmpeg", self.path.display()),
        };
        if !status.success() {
            let msg = self.messages();
            bail!(
                "FFmpeg failed writing {} ({status}){msg}",
                self.path.display()
            );
        }
        std::fs::rename(&self.tmp, &self.path)
            .with_context(|| format!("cannot move {} into place", self.path.display()))?;
        Ok(self.path.clone())
    }
}

impl Drop for VideoEncoder {
    /// An unfinished video: FFmpeg is stopped and the temporary removed.
    fn drop(&mut self) {
        self.stdin = None;
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
        if let Some(h) = self.stderr.take() {
            let _ = h.join();
        }
        // After a successful rename the temporary's name is gone: this removes nothing.
        let _ = std::fs::remove_file(&self.tmp);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encoder_listing_is_read_by_name() {
        let listing = "Encoders:\n V..... = Video\n ------\n \
            V....D libx264              libx264 H.264\n \
            V.S... mpeg4                MPEG-4 part 2\n \
            A....D aac                  AAC\n";
        assert_eq!(parse_encoders(listing), (true, false, true));
        assert_eq!(
            parse_encoders(" V..... mpeg4_omx  x\n"),
            (false, false, false)
        );
    }
}
