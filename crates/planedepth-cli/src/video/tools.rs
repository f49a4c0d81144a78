//! Finding the system's FFmpeg: `ffmpeg` and `ffprobe` on `PATH`, or the executables that
//! `PLANEDEPTH_FFMPEG` and `PLANEDEPTH_FFPROBE` name (docs/video.md). Nothing is looked up
//! anywhere else; a run without a video input never looks at all.

use std::ffi::OsString;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

/// Environment variable naming the `ffmpeg` executable.
pub const FFMPEG_ENV: &str = "PLANEDEPTH_FFMPEG";
/// Environment variable naming the `ffprobe` executable (default: `ffprobe` beside
/// `PLANEDEPTH_FFMPEG` when that is set, else on `PATH`).
pub const FFPROBE_ENV: &str = "PLANEDEPTH_FFPROBE";

/// What to install, for the errors that say FFmpeg is missing.
pub const INSTALL_HINT: &str = "install FFmpeg (Debian/Ubuntu: `sudo apt install ffmpeg`; \
     Fedora: `sudo dnf install ffmpeg`; macOS: `brew install ffmpeg`), or set \
     PLANEDEPTH_FFMPEG to the ffmpeg executable";

/// The FFmpeg executables of a run.
#[derive(Debug, Clone)]
pub struct Tools {
    /// The `ffmpeg` executable (decodes).
    pub ffmpeg: PathBuf,
    /// The `ffprobe` executable (reads the stream's metadata).
    pub ffprobe: PathBuf,
    /// Whether `ffmpeg` takes `-fps_mode` (5.1 and later); older ones take `-vsync`.
    pub fps_mode: bool,
}

fn is_executable(p: &Path) -> bool {
    std::fs::metadata(p)
        .map(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        .unwrap_or(false)
}

/// `name` in the directories of `PATH`.
fn on_path(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .filter(|d| !d.as_os_str().is_empty())
        .map(|d| d.join(name))
        .find(|p| is_executable(p))
}

fn from_env(var: &str) -> Option<OsString> {
    std::env::var_os(var).filter(|v| !v.is_empty())
}

/// One executable: the variable's value when set (it must be an executable file), else
/// `default` when given, else `name` on `PATH`.
fn find(var: &str, name: &str, default: Option<PathBuf>) -> Result<PathBuf> {
    if let Some(v) = from_env(var) {
        let p = PathBuf::from(v);
        if !is_executable(&p) {
            bail!(
                "{var}={} is not an executable file: point it at {name}, or unset it to use \
                 {name} on PATH",
                p.display()
            );
        }
        return Ok(p);
    }
    if let Some(p) = default.filter(|p| is_executable(p)) {
        return Ok(p);
    }
    match on_path(name) {
        Some(p) => Ok(p),
        None => bail!("reading videos needs FFmpeg's {name}, which is not on PATH: {INSTALL_HINT}"),
    }
}

/// Whether a version line (`ffmpeg version 5.1.9-0+deb12u1 …`) is 5.1 or later; a build from
/// git (`N-…`, `git-…`) counts as recent.
fn knows_fps_mode(version_line: &str) -> bool {
    let v = version_line
        .split_whitespace()
        .nth(2)
        .unwrap_or("")
        .trim_start_matches('n');
    let mut parts = v.split(['.', '-']).map(|p| p.parse::<u32>());
    match (parts.next(), parts.next()) {
        (Some(Ok(major)), Some(Ok(minor))) => (major, minor) >= (5, 1),
        (Some(Ok(major)), _) => major >= 6,
        _ => true,
    }
}

impl Tools {
    /// Finds `ffmpeg` and `ffprobe` and checks that `ffmpeg` runs.
    pub fn find() -> Result<Tools> {
        let ffmpeg = find(FFMPEG_ENV, "ffmpeg", None)?;
        let beside = from_env(FFMPEG_ENV).and_then(|_| Some(ffmpeg.parent()?.join("ffprobe")));
        let ffprobe = find(FFPROBE_ENV, "ffprobe", beside)?;
        let out = std::process::Command::new(&ffmpeg)
            .arg("-version")
            .stdin(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .output()
            .with_context(|| format!("cannot run {}", ffmpeg.display()))?;
        if !out.status.success() {
            bail!(
                "{} -version failed ({}): {INSTALL_HINT}",
                ffmpeg.display(),
                out.status
            );
        }
        let text = String::from_utf8_lossy(&out.stdout);
        let fps_mode = knows_fps_mode(text.lines().next().unwrap_or(""));
        Ok(Tools {
            ffmpeg,
            ffprobe,
            fps_mode,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::knows_fps_mode;

    #[test]
    fn versions() {
        assert!(knows_fps_mode("ffmpeg version 5.1.9-0+deb12u1 Copyright"));
        assert!(knows_fps_mode("ffmpeg version 6.0 Copyright"));
        assert!(knows_fps_mode("ffmpeg version n7.1 Copyright"));
        assert!(knows_fps_mode("ffmpeg version N-112345-gabc Copyright"));
        assert!(!knows_fps_mode(
            "ffmpeg version 4.4.2-0ubuntu0.22.04.1 Copyright"
        ));
        assert!(!knows_fps_mode("ffmpeg version 5.0.1 Copyright"));
    }
}
