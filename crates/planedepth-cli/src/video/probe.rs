//! What a video holds, read by `ffprobe` before it is decoded: that it has a video stream
//! this FFmpeg knows, its frame rate and (when the container says) its frame count.

use std::path::Path;
use std::process::{Command, Stdio};

use anyhow::{bail, Context, Result};
use serde_json::Value;

use super::tools::Tools;

/// The video stream of a file.
#[derive(Debug, Clone, PartialEq)]
pub struct Probe {
    /// Codec name (`h264`, `ffv1`, …).
    pub codec: String,
    /// Coded size (before rotation metadata is applied).
    pub width: u64,
    /// Coded height.
    pub height: u64,
    /// Average frame rate (frames per second), else the stream's base rate, else 30.
    pub fps: f64,
    /// Frame count when the container states it.
    pub frames: Option<u64>,
}

/// A rate such as `30000/1001`; `None` for `0/0` and other non-rates.
fn rate(v: Option<&Value>) -> Option<f64> {
    let s = v?.as_str()?;
    let (n, d) = s.split_once('/')?;
    let (n, d): (f64, f64) = (n.parse().ok()?, d.parse().ok()?);
    let r = n / d;
    (r.is_finite() && r > 0.0).then_some(r)
}

fn text<'a>(v: &'a Value, key: &str) -> Option<&'a str> {
    v.get(key).and_then(Value::as_str).filter(|s| !s.is_empty())
}

/// Reads the first video stream's description from `ffprobe -of json` output.
pub fn parse(json: &[u8]) -> Result<Probe> {
    let v: Value = serde_json::from_slice(json).context("ffprobe printed no JSON")?;
    let streams = v
        .get("streams")
        .and_then(Value::as_array)
        .cloned()
        .unwrap_or_default();
    let Some(s) = streams
        .iter()
        .find(|s| text(s, "codec_type") == Some("video"))
    else {
        let others: Vec<&str> = streams
            .iter()
            .map(|s| text(s, "codec_type").unwrap_or("unknown"))
            .collect();
        let format = v
            .get("format")
            .and_then(|f| text(f, "format_name"))
            .unwrap_or("unknown");
        if others.is_empty() {
            bail!("has no video stream (FFmpeg reads it as {format} with no stream at all)");
        }
        bail!(
            "has no video stream (FFmpeg reads it as {format} with {}: {})",
            if others.len() == 1 {
                "one stream".to_string()
            } else {
                format!("{} streams", others.len())
            },
            others.join(", ")
        );
    };
    let Some(codec) = text(s, "codec_name").filter(|c| *c != "unknown" && *c != "none") else {
        match text(s, "codec_tag_string").filter(|t| !t.starts_with("[0]")) {
            Some(tag) => bail!("its video codec (tag {tag}) is not one this FFmpeg can decode"),
            None => bail!("its video codec is unknown to this FFmpeg (it cannot decode it)"),
        }
    };
    let num = |k: &str| {
        s.get(k)
            .and_then(|x| x.as_u64().or_else(|| x.as_str()?.parse().ok()))
    };
    Ok(Probe {
        codec: codec.to_string(),
        width: num("width").unwrap_or(0),
        height: num("height").unwrap_or(0),
        fps: rate(s.get("avg_frame_rate"))
            .or_else(|| rate(s.get("r_frame_rate")))
            .unwrap_or(30.0),
        frames: num("nb_frames"),
    })
}

/// Runs `ffprobe` on `path` (a regular file: the caller checked).
pub fn probe(tools: &Tools, path: &Path) -> Result<Probe> {
    let out = Command::new(&tools.ffprobe)
        .args(["-v", "error", "-show_entries"])
        .arg(
            "stream=codec_type,codec_name,codec_tag_string,width,height,avg_frame_rate,\
             r_frame_rate,nb_frames:format=format_name",
        )
        .args(["-of", "json", "-i"])
        .arg(path)
        .stdin(Stdio::null())
        .output()
        .with_context(|| format!("cannot run {}", tools.ffprobe.display()))?;
    if !out.status.success() {
        let why = super::summarise(&String::from_utf8_lossy(&out.stderr));
        bail!("is not a video FFmpeg can read ({why})");
    }
    parse(&out.stdout)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_and_rates() {
        let j = br#"{"streams":[{"codec_type":"audio","codec_name":"aac"},
            {"codec_type":"video","codec_name":"h264","width":64,"height":48,
             "avg_frame_rate":"30000/1001","r_frame_rate":"30/1","nb_frames":"12"}],
            "format":{"format_name":"mov,mp4"}}"#;
        let p = parse(j).unwrap();
        assert_eq!((p.codec.as_str(), p.width, p.height), ("h264", 64, 48));
        assert!((p.fps - 29.970_029_97).abs() < 1e-6);
        assert_eq!(p.frames, Some(12));
        let j = br#"{"streams":[{"codec_type":"video","codec_name":"vp9","avg_frame_rate":"0/0",
            "r_frame_rate":"25/1"}]}"#;
        assert_eq!(parse(j).unwrap().fps, 25.0);
        let audio = br#"{"streams":[{"codec_type":"audio"}],"format":{"format_name":"mov"}}"#;
        let e = parse(audio).unwrap_err().to_string();
        assert!(e.contains("no video stream") && e.contains("audio"), "{e}");
        let unknown = br#"{"streams":[{"codec_type":"video","codec_tag_string":"XXXX"}]}"#;
        let e = parse(unknown).unwrap_err().to_string();
        assert!(e.contains("XXXX"), "{e}");
    }
}
