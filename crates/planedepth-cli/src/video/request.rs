//! The checks of a run's video outputs before any work: FFmpeg and its encoder, flags that
//! cannot go with a video, and inputs that are not part of a sequence.

use anyhow::Result;

use super::encode::{self, VideoTool};
use crate::cmd::infer::inputs::InputItem;
use crate::render::OutputKind;

/// The `--outputs` names of `kinds`' video kinds, comma-separated (for messages).
pub fn names(kinds: &[OutputKind]) -> String {
    kinds
        .iter()
        .filter(|k| k.is_video())
        .filter_map(clap::ValueEnum::to_possible_value)
        .map(|v| v.get_name().to_string())
        .collect::<Vec<_>>()
        .join(",")
}

/// For a run with video outputs: refuses `--shard` (a video needs all the frames of its
/// sequence in one run), finds FFmpeg and chooses the encoder, and says once on stderr
/// which (unless `--quiet`). `None` when no video output is asked for.
pub fn prepare(kinds: &[OutputKind], shard: bool) -> Result<Option<VideoTool>> {
    if !kinds.iter().any(|k| k.is_video()) {
        return Ok(None);
    }
    let what = format!("--outputs {}", names(kinds));
    if shard {
        return crate::exit::usage(format!(
            "{what} cannot go with --shard: a video needs every frame of its sequence in one \
             run (write per-frame outputs with --shard, then the videos in one run)"
        ));
    }
    let tool = encode::detect(&what)?;
    if !crate::warn::quiet() {
        crate::errln!(
            "videos: {} through {}",
            tool.encoder.describe(),
            tool.ffmpeg.display()
        );
    }
    Ok(Some(tool))
}

/// Checks the inputs of a run with video outputs: none in a sequence is a usage error;
/// some not in one get a warning naming the first and the count. `--as-video` without a
/// video output gets a warning.
pub fn check_inputs(kinds: &[OutputKind], items: &[InputItem], as_video: bool) -> Result<()> {
    let videos = kinds.iter().any(|k| k.is_video());
    if !videos {
        if as_video {
            crate::warn::once("as-video unused", || {
                "--as-video changes nothing without a video output (--outputs color-video, \
                 ground-video or panel-video)"
                    .into()
            });
        }
        return Ok(());
    }
    // A video file is a sequence of its own.
    let single: Vec<&InputItem> = items
        .iter()
        .filter(|it| it.seq.is_none() && !super::is_video(&it.path))
        .collect();
    if single.len() == items.len() {
        let hint = if as_video {
            "name a directory of frames (--as-video takes directories) or a video file"
        } else {
            "give a video file, or a directory of frames with --as-video"
        };
        return crate::exit::usage(format!(
            "--outputs {} writes one video per sequence, and no input is part of one: {hint}",
            names(kinds)
        ));
    }
    if let Some(first) = single.first() {
        let more = match single.len() - 1 {
            0 => String::new(),
            n => format!(" and {n} more"),
        };
        crate::warn::once("video single images", || {
            format!(
                "--outputs {}: {}{more} belong to no sequence and get no video (only their \
                 per-frame outputs)",
                names(kinds),
                crate::failures::name(&first.path)
            )
        });
    }
    Ok(())
}
