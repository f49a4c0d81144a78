//! The pictures of a sequence's videos: each video kind's picture of a frame, and the one
//! depth scale a sequence's first frames set.

use anyhow::{bail, Result};

use crate::render::picture::{self, DepthRange, PictureOptions};
use crate::render::{self, Frame, OutputKind};

/// The picture of video `kind` of a frame, as interleaved RGB.
pub fn picture_of(
    kind: OutputKind,
    f: &Frame<'_>,
    opts: &PictureOptions,
) -> Result<(usize, usize, Vec<u8>)> {
    Ok(match kind {
        OutputKind::ColorVideo => {
            let c = picture::color_picture(f, opts);
            (c.width, c.height, c.data)
        }
        OutputKind::GroundVideo => {
            let rgb = f
                .ground_prob
                .iter()
                .flat_map(|&p| [if p > 0.5 { 255 } else { 0 }; 3])
                .collect();
            (f.width, f.height, rgb)
        }
        OutputKind::PanelVideo => {
            let c = render::panel::render(f, opts);
            (c.width, c.height, c.data)
        }
        other => bail!("internal: {other:?} is not a video output"),
    })
}

/// The fixed scale of a sequence from its first frames: the nearest and the farthest depth
/// of their own (monodepth2) scales, `None` when no frame has a valid pixel.
pub fn scale_of<'a>(frames: impl IntoIterator<Item = Frame<'a>>) -> Option<DepthRange> {
    let own = PictureOptions::default();
    let (mut near, mut far) = (f32::INFINITY, 0.0f32);
    for f in frames {
        let s = picture::depth_scale(&f, &own);
        let Some(bf) = s.bf else { continue };
        let (n, d) = (bf / s.vmax, bf / s.vmin);
        if n.is_finite() && n > 0.0 && d.is_finite() && d > 0.0 {
            near = near.min(n);
            far = far.max(d);
        }
    }
    if !near.is_finite() {
        return None;
    }
    // A frame of one disparity: a scale of some width, as `--depth-range` needs.
    let far = if far > near { far } else { near * 1.01 };
    Some(DepthRange {
        min_m: near,
        max_m: far,
    })
}
