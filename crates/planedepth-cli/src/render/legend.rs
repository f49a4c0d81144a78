//! Legend strips drawn under a picture: a caption, a colour bar and labelled ticks. The
//! layout (in units of the text scale `s`): caption at `3s`, the bar from `13s` to `23s`, tick
//! marks to `26s`, labels from `27s`; the strip is `40s` tall. [`layout`] says where each label
//! goes (inside the strip, none overlapping another), so tests check the boxes.

use super::canvas::{Canvas, Rect};
use super::font;

/// Background of the legend strips.
pub const BG: [u8; 3] = [0, 0, 0];
/// Colour of the legend text and ticks.
pub const FG: [u8; 3] = [255, 255, 255];

/// Height of a legend strip at text scale `s`.
pub fn strip_height(s: usize) -> usize {
    40 * s
}

/// The first row of the colour bar below the strip's top, at text scale `s`.
pub fn bar_top(s: usize) -> usize {
    13 * s
}

/// Height of the colour bar at text scale `s`.
pub fn bar_height(s: usize) -> usize {
    10 * s
}

/// Left and right margin of the bar at text scale `s`.
pub fn margin(s: usize) -> usize {
    4 * s
}

/// How a tick's label sits against its tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Align {
    /// The label starts at the tick.
    Left,
    /// The label is centred on the tick.
    Centre,
    /// The label ends at the tick.
    Right,
}

/// One labelled tick: `at` in `[0, 1]` along the bar (0 = left end).
#[derive(Debug, Clone, PartialEq)]
pub struct Tick {
    /// Position along the bar, 0 (left) to 1 (right).
    pub at: f32,
    /// The label.
    pub text: String,
    /// Label placement.
    pub align: Align,
}

/// The x of a tick at `at` on a bar of `bar_w` pixels starting at `x0`.
fn tick_x(x0: usize, bar_w: usize, at: f32) -> usize {
    x0 + (at.clamp(0.0, 1.0) * bar_w.saturating_sub(1) as f32).round() as usize
}

/// The pixel span `[start, end)` of a tick's label.
fn label_span(t: &Tick, x: usize, lo: usize, hi: usize, s: usize) -> (usize, usize) {
    let tw = font::text_width(&t.text, s);
    let start = match t.align {
        Align::Left => x,
        Align::Centre => x.saturating_sub(tw / 2),
        Align::Right => (x + 1).saturating_sub(tw),
    };
    let start = start.clamp(lo, hi.saturating_sub(tw).max(lo));
    (start, start + tw)
}

/// Where a legend strip goes: its top-left corner, its width and the text scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Place {
    /// Left edge, pixels.
    pub x0: usize,
    /// Top edge, pixels.
    pub y0: usize,
    /// Width, pixels.
    pub width: usize,
    /// Text scale (1 = the 5×7 font at one pixel per dot).
    pub scale: usize,
}

/// The first of `texts` that is at most `max_w` pixels wide at scale `s`, else the last cut
/// to fit (whole characters).
pub fn fit<'a>(texts: &[&'a str], max_w: usize, s: usize) -> &'a str {
    if let Some(t) = texts.iter().find(|t| font::text_width(t, s) <= max_w) {
        return t;
    }
    let last = texts.last().copied().unwrap_or("");
    let n = (max_w / s + 1) / font::ADVANCE;
    match last.char_indices().nth(n) {
        Some((at, _)) => &last[..at],
        None => last,
    }
}

/// A drawn tick: its mark on the bar and its label (`None`: left out, it would overlap
/// another label).
#[derive(Debug, Clone, PartialEq)]
pub struct TickBox {
    /// The mark under the bar.
    pub mark: Rect,
    /// The label and its box.
    pub label: Option<(String, Rect)>,
}

/// Where everything of a strip goes: the caption, the bar and each tick.
#[derive(Debug, Clone, PartialEq)]
pub struct StripLayout {
    /// The caption drawn (the first of the offered captions that fits) and its box.
    pub caption: (String, Rect),
    /// The colour bar.
    pub bar: Rect,
    /// The ticks, in the order given.
    pub ticks: Vec<TickBox>,
}

impl StripLayout {
    /// The boxes of the caption and of every tick label drawn.
    pub fn label_boxes(&self) -> Vec<Rect> {
        std::iter::once(self.caption.1)
            .chain(
                self.ticks
                    .iter()
                    .filter_map(|t| t.label.as_ref().map(|l| l.1)),
            )
            .collect()
    }
}

/// The layout of a strip at `at`: the first of `captions` that fits the strip's width, the
/// bar, and `ticks`, each label kept inside the strip and left out where it would overlap a
/// label placed before it.
pub fn layout(at: Place, captions: &[&str], ticks: &[Tick]) -> StripLayout {
    let Place {
        x0,
        y0,
        width,
        scale: s,
    } = at;
    let m = margin(s);
    let caption = fit(captions, width.saturating_sub(2 * m), s).to_string();
    let caption_box = Rect {
        x: x0 + m,
        y: y0 + 3 * s,
        w: font::text_width(&caption, s),
        h: font::text_height(s),
    };
    let bar_w = width.saturating_sub(2 * m).max(1);
    let bar = Rect {
        x: x0 + m,
        y: y0 + bar_top(s),
        w: bar_w,
        h: bar_height(s),
    };
    let mut placed: Vec<Rect> = Vec::new();
    let mut boxes = Vec::new();
    for t in ticks {
        let x = tick_x(x0 + m, bar_w, t.at);
        let mark = Rect {
            x,
            y: y0 + 23 * s,
            w: s,
            h: 3 * s,
        };
        let (start, end) = label_span(t, x, x0, x0 + width, s);
        let r = Rect {
            x: start,
            y: y0 + 27 * s,
            w: end - start,
            h: font::text_height(s),
        };
        let fits = r.inside(x0 + width, usize::MAX) && !placed.iter().any(|p| p.intersects(&r));
        let label = fits.then(|| {
            placed.push(r);
            (t.text.clone(), r)
        });
        boxes.push(TickBox { mark, label });
    }
    StripLayout {
        caption: (caption, caption_box),
        bar,
        ticks: boxes,
    }
}

/// Draws a strip at `at`: the first of `captions` that fits, a bar coloured by `bar(t)` for
/// `t` from 0 (left) to 1 (right), and `ticks` (as [`layout`] places them); returns the
/// layout.
pub fn draw_strip(
    c: &mut Canvas,
    at: Place,
    captions: &[&str],
    bar: impl Fn(f32) -> [u8; 3],
    ticks: &[Tick],
) -> StripLayout {
    let lay = layout(at, captions, ticks);
    let s = at.scale;
    c.fill(at.x0, at.y0, at.width, strip_height(s), BG);
    let (text, r) = &lay.caption;
    c.text(r.x, r.y, text, s, FG);
    let b = lay.bar;
    for i in 0..b.w {
        let t = if b.w > 1 {
            i as f32 / (b.w - 1) as f32
        } else {
            0.0
        };
        c.fill(b.x + i, b.y, 1, b.h, bar(t));
    }
    for t in &lay.ticks {
        c.fill(t.mark.x, t.mark.y, t.mark.w, t.mark.h, FG);
        if let Some((text, r)) = &t.label {
            c.text(r.x, r.y, text, s, FG);
        }
    }
    lay
}

/// Mantissas of the round depths offered as ticks, roundest first (1, then 2 and 5, then the
/// rest), each times every power of ten in the bar's range.
const MANTISSAS: [&[f64]; 3] = [&[1.0], &[2.0, 5.0], &[3.0, 4.0, 1.5, 2.5, 6.0, 8.0]];

/// The label of a depth: `0.5`, `2.5`, `10`.
fn metres(z: f64) -> String {
    if (z - z.round()).abs() < 1e-6 * z.max(1.0) {
        format!("{z:.0}")
    } else {
        let t = format!("{z:.2}");
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// `z` rounded down to two significant digits (`87.3` → 87, `123` → 120, `4.37` → 4.3;
/// a value a hair below a round one, as `bf / (bf / 80)` may be, counts as that value).
pub fn round_down_2(z: f64) -> f64 {
    if !(z.is_finite() && z > 0.0) {
        return z;
    }
    let step = 10f64.powi(z.log10().floor() as i32 - 1);
    (z * (1.0 + 1e-5) / step).floor() * step
}

/// The smallest gap between two tick labels on a bar `bar_w` pixels wide at text scale `s`:
/// a sixteenth of the bar, at least three font pixels.
pub fn min_label_gap(bar_w: usize, s: usize) -> usize {
    (bar_w / 16).max(3 * s)
}

/// Ticks in metres for a disparity bar from `vmin` (left) to `vmax` (right) where
/// `depth = bf / disparity`, chosen by where they fall in pixels: the far limit at the left
/// end (`≥80`: every colour there is that far or farther), then round depths, roundest
/// first, each kept only when its label is at least [`min_label_gap`] pixels from every label
/// already kept on a bar `bar_w` pixels wide. Depths bunch up at the far end of a disparity
/// bar; the pixel rule keeps them apart there and fills the near end.
pub fn depth_ticks(vmin: f32, vmax: f32, bf: f32, bar_w: usize, s: usize) -> Vec<Tick> {
    let (vmin, vmax, bf) = (vmin as f64, vmax as f64, bf as f64);
    let range = vmax - vmin;
    if !(range > 0.0 && bf > 0.0 && bf.is_finite()) {
        return Vec::new();
    }
    let gap = min_label_gap(bar_w, s);
    let mut kept: Vec<(Tick, (usize, usize))> = Vec::new();
    let offer = |t: Tick, kept: &mut Vec<(Tick, (usize, usize))>| {
        let span = label_span(&t, tick_x(0, bar_w, t.at), 0, bar_w, s);
        if kept
            .iter()
            .all(|(_, (a, b))| span.1 + gap <= *a || *b + gap <= span.0)
        {
            kept.push((t, span));
        }
    };
    let far = if vmin > 0.0 { bf / vmin } else { f64::INFINITY };
    let near = if vmax > 0.0 { bf / vmax } else { f64::INFINITY };
    let mut limit = far;
    if far.is_finite() {
        limit = round_down_2(far);
        let t = Tick {
            at: 0.0,
            text: format!("≥{}", metres(limit)),
            align: Align::Left,
        };
        offer(t, &mut kept);
    }
    if near.is_finite() {
        let hi = if limit.is_finite() { limit } else { near * 1e3 };
        let (e0, e1) = (near.log10().floor() as i32, hi.log10().ceil() as i32);
        for tier in MANTISSAS {
            for e in e0..=e1 {
                for &m in tier {
                    let z = m * 10f64.powi(e);
                    if z >= limit || z < near * (1.0 - 1e-6) {
                        continue;
                    }
                    let at = ((bf / z - vmin) / range) as f32;
                    if !(0.0..=1.0).contains(&at) {
                        continue;
                    }
                    let t = Tick {
                        at,
                        text: metres(z),
                        align: Align::Centre,
                    };
                    offer(t, &mut kept);
                }
            }
        }
    }
    kept.sort_by(|a, b| a.0.at.total_cmp(&b.0.at));
    kept.into_iter().map(|(t, _)| t).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spans(ticks: &[Tick], bar_w: usize, s: usize) -> Vec<(usize, usize)> {
        ticks
            .iter()
            .map(|t| label_span(t, tick_x(0, bar_w, t.at), 0, bar_w, s))
            .collect()
    }

    #[test]
    fn depth_ticks_are_spaced_by_pixels_and_name_the_far_limit() {
        // Disparity 1..50 px with bf = 100: depths 100 m (left) to 2 m (right).
        let ticks = depth_ticks(1.0, 50.0, 100.0, 300, 1);
        let labels: Vec<&str> = ticks.iter().map(|t| t.text.as_str()).collect();
        // 100 m at 0 px, 10 m at 55, 5 at 116, 4 at 146, 3 at 197, 2.5 at 238, 2 at 299 (of
        // 300): 20 m (24 px) and 50 m (6 px) would crowd the far end.
        assert_eq!(labels, ["≥100", "10", "5", "4", "3", "2.5", "2"]);
        let sp = spans(&ticks, 300, 1);
        for pair in sp.windows(2) {
            assert!(
                pair[0].1 + min_label_gap(300, 1) <= pair[1].0,
                "labels closer than the gap: {sp:?}"
            );
        }
        assert!(sp.iter().all(|&(a, b)| a < b && b <= 300));
        // A fixed scale of 1..80 m: the far end reads "≥80", even where bf / (bf / 80)
        // comes out a hair under 80.
        let bf = 0.54 * 0.58 * 1242.0;
        let ticks = depth_ticks(bf / 80.0, bf / 1.0, bf, 1200, 3);
        assert_eq!(ticks[0].text, "≥80");
        assert_eq!(ticks[0].at, 0.0);
        assert!(ticks.len() >= 4, "{ticks:?}");
        // The near half of the bar gets ticks too.
        assert!(ticks.iter().any(|t| t.at > 0.5), "{ticks:?}");
        assert!(depth_ticks(1.0, 1.0, 100.0, 300, 1).is_empty());
        assert_eq!(
            (
                round_down_2(87.3),
                round_down_2(123.0),
                round_down_2(79.9999)
            ),
            (87.0, 120.0, 80.0)
        );
        assert_eq!(
            (metres(0.5), metres(2.5), metres(10.0)),
            ("0.5".into(), "2.5".into(), "10".into())
        );
    }

    #[test]
    fn layout_fits_captions_and_keeps_labels_apart() {
        assert_eq!(fit(&["DEPTH M, THIS FRAME", "DEPTH M"], 60, 1), "DEPTH M");
        assert_eq!(
            fit(&["DEPTH M, THIS FRAME", "DEPTH M"], 200, 1),
            "DEPTH M, THIS FRAME"
        );
        assert_eq!(fit(&["CONFIDENCE"], 23, 1), "CONF");
        let at = Place {
            x0: 10,
            y0: 5,
            width: 64,
            scale: 1,
        };
        let ticks = [
            Tick {
                at: 0.0,
                text: "0 UNSURE".into(),
                align: Align::Left,
            },
            Tick {
                at: 1.0,
                text: "1 SURE".into(),
                align: Align::Right,
            },
        ];
        let lay = layout(
            at,
            &["SHARE OF THE LIKELIEST PLANE", "CONFIDENCE", "CONF."],
            &ticks,
        );
        assert_eq!(
            lay.caption.0, "CONF.",
            "CONFIDENCE is 59 px, the strip 56 inside its margins"
        );
        // The second label would overlap the first on 64 px: it is left out, its mark kept.
        assert!(lay.ticks[0].label.is_some() && lay.ticks[1].label.is_none());
        let boxes = lay.label_boxes();
        assert_eq!(boxes.len(), 2);
        for b in &boxes {
            assert!(b.x >= 10 && b.x + b.w <= 74, "{b:?}");
        }
        assert!(!boxes[0].intersects(&boxes[1]));
    }

    #[test]
    fn strip_draws_bar_ticks_and_text() {
        let mut c = Canvas::new(100, strip_height(1), [7, 7, 7]);
        let ticks = [Tick {
            at: 0.0,
            text: "0".into(),
            align: Align::Left,
        }];
        let at = Place {
            x0: 0,
            y0: 0,
            width: 100,
            scale: 1,
        };
        draw_strip(&mut c, at, &["A"], |t| [(t * 255.0) as u8, 0, 0], &ticks);
        assert_eq!(c.get(4, bar_top(1)), Some([0, 0, 0]));
        assert_eq!(c.get(95, bar_top(1)), Some([255, 0, 0]));
        assert_eq!(c.get(4, 24), Some(FG));
        assert_eq!(c.get(99, 39), Some(BG));
    }
}
