//! The pictures `infer` writes for people (`_color.png`, `_confidence.png`, `_panel.png`;
//! the bird's-eye view is in [`super::bev`]): the map itself at the input's size in the
//! top-left corner, pixel for pixel what it was without a legend, and a legend strip below.

use super::canvas::{self, Canvas};
use super::colormap;
use super::font;
use super::legend::{self, Align, Tick};
use super::Frame;

/// Narrowest picture a legend is drawn on: narrower maps are padded on the right.
pub const MIN_LEGEND_W: usize = 240;

/// A fixed depth scale for `_color.png` (`--depth-range MIN,MAX`, metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthRange {
    /// Nearest depth of the scale (brightest colour), metres.
    pub min_m: f32,
    /// Farthest depth of the scale (darkest colour), metres.
    pub max_m: f32,
}

/// How the pictures are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PictureOptions {
    /// Draw legends (colour bar with metres, confidence meaning).
    pub legend: bool,
    /// A fixed depth scale instead of each frame's own.
    pub depth_range: Option<DepthRange>,
}

/// The disparity scale of a frame's depth colours: `vmin..vmax` in input pixels, and the
/// metric factor `bf = depth × disparity` (baseline × fx) that turns it into metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthScale {
    /// Disparity of the darkest colour.
    pub vmin: f32,
    /// Disparity of the brightest colour.
    pub vmax: f32,
    /// Baseline × focal length (metre·pixels), when the frame has a valid pixel.
    pub bf: Option<f32>,
    /// Whether the scale is `--depth-range` rather than the frame's own.
    pub fixed: bool,
}

/// `depth × disparity` at the first pixel valid in both: constant over a frame.
pub fn metric_factor(r: &Frame<'_>) -> Option<f32> {
    r.depth
        .iter()
        .zip(r.disp)
        .find(|(z, d)| **z > 0.0 && **d > 0.0 && z.is_finite() && d.is_finite())
        .map(|(z, d)| z * d)
}

/// The scale of `r`'s colours: `--depth-range` when given (and the frame has a valid
/// pixel), else monodepth2's per-frame minimum to 95th percentile of the disparity.
pub fn depth_scale(r: &Frame<'_>, opts: &PictureOptions) -> DepthScale {
    let bf = metric_factor(r);
    if let (Some(range), Some(bf)) = (opts.depth_range, bf) {
        return DepthScale {
            vmin: bf / range.max_m,
            vmax: bf / range.min_m,
            bf: Some(bf),
            fixed: true,
        };
    }
    let (vmin, vmax) = colormap::frame_range(r.disp);
    DepthScale {
        vmin,
        vmax,
        bf,
        fixed: false,
    }
}

/// The picture size for a `w × h` map: with a legend, at least [`MIN_LEGEND_W`] wide and a
/// strip taller.
pub fn legend_size(w: usize, h: usize, legend: bool) -> (usize, usize) {
    if legend {
        let width = w.max(MIN_LEGEND_W);
        (width, h + legend::strip_height(canvas::scale_for(width)))
    } else {
        (w, h)
    }
}

/// What a legend strip shows, before layout: where it goes, its captions (the longest first:
/// the first that fits is drawn) and its ticks.
struct Spec {
    at: legend::Place,
    captions: &'static [&'static str],
    ticks: Vec<Tick>,
}

fn place(x0: usize, y0: usize, width: usize) -> legend::Place {
    legend::Place {
        x0,
        y0,
        width,
        scale: canvas::scale_for(width),
    }
}

fn depth_spec(x0: usize, y0: usize, width: usize, scale: &DepthScale) -> Spec {
    let at = place(x0, y0, width);
    let s = at.scale;
    let bar_w = width.saturating_sub(2 * legend::margin(s)).max(1);
    let ticks = scale
        .bf
        .map(|bf| legend::depth_ticks(scale.vmin, scale.vmax, bf, bar_w, s))
        .unwrap_or_default();
    let captions: &'static [&'static str] = if scale.fixed {
        &["DEPTH M, FIXED SCALE", "DEPTH M", "M"]
    } else {
        &["DEPTH M, THIS FRAME", "DEPTH M", "M"]
    };
    Spec {
        at,
        captions,
        ticks,
    }
}

/// Where the depth legend for `scale`, `width` wide at `(x0, y0)`, puts its caption, bar and
/// metre ticks.
pub fn depth_legend_layout(
    x0: usize,
    y0: usize,
    width: usize,
    scale: &DepthScale,
) -> legend::StripLayout {
    let sp = depth_spec(x0, y0, width, scale);
    legend::layout(sp.at, sp.captions, &sp.ticks)
}

/// Draws the depth legend for `scale` `width` wide at `(x0, y0)`, as [`depth_legend_layout`]
/// places it.
pub fn draw_depth_legend(c: &mut Canvas, x0: usize, y0: usize, width: usize, scale: &DepthScale) {
    let sp = depth_spec(x0, y0, width, scale);
    let (vmin, vmax) = (scale.vmin, scale.vmax);
    legend::draw_strip(
        c,
        sp.at,
        sp.captions,
        |t| colormap::magma_at(vmin + t * (vmax - vmin), vmin, vmax),
        &sp.ticks,
    );
}

/// `_color.png`: the frame's disparity in magma on [`depth_scale`], with the depth legend
/// (metres under the colour bar) below when `opts.legend`.
pub fn color_picture(r: &Frame<'_>, opts: &PictureOptions) -> Canvas {
    let scale = depth_scale(r, opts);
    let mut colours = colormap::colorize_range(r.disp, scale.vmin, scale.vmax);
    let (w, h) = (r.width, r.height);
    super::outside::hatch_rgb(&mut colours, r.disp, w);
    let (pw, ph) = legend_size(w, h, opts.legend);
    let mut c = Canvas::new(pw, ph, legend::BG);
    c.blit(0, 0, w, h, &colours);
    if opts.legend {
        draw_depth_legend(&mut c, 0, h, pw, &scale);
    }
    c
}

fn confidence_spec(x0: usize, y0: usize, width: usize) -> Spec {
    let at = place(x0, y0, width);
    let s = at.scale;
    // The ends' meaning in words where both fit apart on the bar, else just 0 and 1.
    let bar_w = width.saturating_sub(2 * legend::margin(s));
    let words = font::text_width("0 UNSURE", s) + font::text_width("1 SURE", s) + 3 * s <= bar_w;
    let (lo, hi) = if words {
        ("0 UNSURE", "1 SURE")
    } else {
        ("0", "1")
    };
    let ticks = vec![
        Tick {
            at: 0.0,
            text: lo.into(),
            align: Align::Left,
        },
        Tick {
            at: 1.0,
            text: hi.into(),
            align: Align::Right,
        },
    ];
    Spec {
        at,
        captions: &["SHARE OF THE LIKELIEST PLANE", "CONFIDENCE", "CONF."],
        ticks,
    }
}

/// Where the confidence legend `width` wide at `(x0, y0)` puts its caption, bar and ticks.
pub fn confidence_legend_layout(x0: usize, y0: usize, width: usize) -> legend::StripLayout {
    let sp = confidence_spec(x0, y0, width);
    legend::layout(sp.at, sp.captions, &sp.ticks)
}

/// Draws the confidence legend `width` wide at `(x0, y0)`: a grey bar from 0 (black) to 1
/// (white) and what the ends mean.
pub fn draw_confidence_legend(c: &mut Canvas, x0: usize, y0: usize, width: usize) {
    let sp = confidence_spec(x0, y0, width);
    legend::draw_strip(
        c,
        sp.at,
        sp.captions,
        |t| {
            let v = (t * 255.0).round() as u8;
            [v, v, v]
        },
        &sp.ticks,
    );
}

/// The boxes of every label `kind`'s picture of `r` draws (captions and tick labels), with
/// the picture's size: for [`OutputKind::Color`](super::OutputKind::Color),
/// [`OutputKind::Confidence`](super::OutputKind::Confidence) and
/// [`OutputKind::Panel`](super::OutputKind::Panel); none for the others.
pub fn label_boxes(
    kind: super::OutputKind,
    r: &Frame<'_>,
    opts: &PictureOptions,
) -> ((usize, usize), Vec<canvas::Rect>) {
    use super::OutputKind as K;
    let (w, h) = (r.width, r.height);
    let (pw, ph) = legend_size(w, h, opts.legend);
    match kind {
        K::Color if opts.legend => (
            (pw, ph),
            depth_legend_layout(0, h, pw, &depth_scale(r, opts)).label_boxes(),
        ),
        K::Confidence if opts.legend => {
            ((pw, ph), confidence_legend_layout(0, h, pw).label_boxes())
        }
        K::Panel => {
            let lay = super::panel::Layout::new(w, h, opts.legend);
            (lay.size(), lay.label_boxes(&depth_scale(r, opts)))
        }
        _ => ((w, h), Vec::new()),
    }
}

/// The grey value of a confidence (`confidence × 255`, clamped).
pub fn confidence_byte(c: f32) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// `_confidence.png` as grey bytes with its size: the map (`confidence × 255`), and the
/// legend below when `opts.legend`.
pub fn confidence_picture(r: &Frame<'_>, opts: &PictureOptions) -> (usize, usize, Vec<u8>) {
    let (w, h) = (r.width, r.height);
    let mut grey: Vec<u8> = r.confidence.iter().map(|&c| confidence_byte(c)).collect();
    super::outside::hatch_grey(&mut grey, r.disp, w);
    if !opts.legend {
        return (w, h, grey);
    }
    let (pw, ph) = legend_size(w, h, true);
    let mut c = Canvas::new(pw, ph, legend::BG);
    let rgb: Vec<u8> = grey.iter().flat_map(|&v| [v, v, v]).collect();
    c.blit(0, 0, w, h, &rgb);
    draw_confidence_legend(&mut c, 0, h, pw);
    (pw, ph, c.to_gray())
}
