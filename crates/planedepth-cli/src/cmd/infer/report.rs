//! The closing report of `planedepth infer`: the summary line, `--json` and `--timings`.

use std::path::Path;

use anyhow::{Context, Result};

use super::outputs::OutputKind;
use super::Summary;
use crate::cli::infer::InferArgs;
use crate::video::encode::VideoTool;

/// What the run did, for its closing report.
pub(super) struct Report<'a> {
    pub(super) summary: &'a Summary,
    pub(super) skipped: usize,
    pub(super) secs: f64,
    pub(super) threads: usize,
    pub(super) batch: usize,
    pub(super) device: planedepth::Device,
    pub(super) model_path: &'a Path,
    pub(super) variant: &'a str,
    pub(super) outputs: &'a [OutputKind],
    pub(super) video: Option<&'a VideoTool>,
}

/// `--timings FILE`: the pipeline's per-stage times as JSON.
pub(super) fn write_timings(path: &Path, r: &Report<'_>) -> Result<()> {
    let mut json = r
        .summary
        .times
        .to_json(r.summary.done, r.summary.wall_s, r.batch, r.threads);
    json["device"] = serde_json::json!(r.device.to_string());
    json["model"] = serde_json::json!(r.model_path.display().to_string());
    json["variant"] = serde_json::json!(r.variant);
    let text = serde_json::to_string_pretty(&json)? + "\n";
    crate::atomic::write_atomic(path, text.as_bytes())
        .with_context(|| format!("cannot write --timings {}", path.display()))
}

/// The summary line on stderr, and the `--json` document on stdout.
pub(super) fn report(args: &InferArgs, r: &Report<'_>) -> Result<()> {
    let summary = r.summary;
    let rate = summary.done as f64 / summary.wall_s.max(1e-9);
    let hint = if r.skipped == 0 {
        ""
    } else {
        " (outputs exist; --overwrite to redo)"
    };
    crate::errln!(
        "done {}, skipped {}{hint}, failed {} in {:.1} s: {rate:.2} images/s \
         (network {:.1}% of the pipeline time)",
        summary.done,
        r.skipped,
        summary.failed.len(),
        r.secs,
        100.0 * summary.net_s / summary.wall_s.max(1e-9)
    );
    crate::errln!("outputs under {}", args.out.display());
    if args.json {
        let names: Vec<String> = r
            .outputs
            .iter()
            .filter_map(clap::ValueEnum::to_possible_value)
            .map(|v| v.get_name().to_string())
            .collect();
        let doc = serde_json::json!({
            "done": summary.done,
            "skipped": r.skipped,
            "failed": summary.failed.len(),
            "seconds": r.secs,
            "images_per_s": rate,
            "out": args.out.display().to_string(),
            "model": r.model_path.display().to_string(),
            "device": r.device.to_string(),
            "outputs": names,
            "video_encoder": r.video.map(|t| t.encoder.name()),
            "videos": summary.videos.iter().map(|o| o.json(r.video)).collect::<Vec<_>>(),
        });
        crate::stdout::print(format!("{}\n", serde_json::to_string_pretty(&doc)?))?;
    }
    Ok(())
}
