//! Legend strips drawn under a picture: a caption, a colour bar and labelled ticks. The
//! layout (in units of the text scale `s`): caption at `3s`, the bar from `13s` to `23s`, tick
//! marks to `26s`, labels from `27s`; the strip is `40s` tall.

use super::canvas::Canvas;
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

/// Draws a strip at `at`: `caption`, a bar coloured by `bar(t)` for `t` from 0 (left) to 1
/// (right), and `ticks`.
pub fn draw_strip(
    c: &mut Canvas,
    at: Place,
    caption: &str,
    bar: impl Fn(f32) -> [u8; 3],
    ticks: &[Tick],
) {
    let Place {
        x0,
        y0,
        width,
        scale: s,
    } = at;
    c.fill(x0, y0, width, strip_height(s), BG);
    let m = margin(s);
    c.text(x0 + m, y0 + 3 * s, caption, s, FG);
    let bar_w = width.saturating_sub(2 * m).max(1);
    for i in 0..bar_w {
        let t = if bar_w > 1 {
            i as f32 / (bar_w - 1) as f32
        } else {
            0.0
        };
        c.fill(x0 + m + i, y0 + bar_top(s), 1, bar_height(s), bar(t));
    }
    for t in ticks {
        let x = tick_x(x0 + m, bar_w, t.at);
        c.fill(x, y0 + 23 * s, s, 3 * s, FG);
        let (start, _) = label_span(t, x, x0, x0 + width, s);
        c.text(start, y0 + 27 * s, &t.text, s, FG);
    }
}

/// Depths (metres) offered as tick labels, the roundest first.
const NICE_M: [f32; 17] = [
    10.0, 20.0, 50.0, 5.0, 100.0, 2.0, 30.0, 1.0, 3.0, 200.0, 7.0, 15.0, 70.0, 0.5, 150.0, 300.0,
    500.0,
];

/// Ticks in metres for a disparity bar from `vmin` (left) to `vmax` (right) where
/// `depth = bf / disparity`: the round depths inside the bar, roundest first, each kept only
/// when its label clears the labels already kept on a bar `bar_w` pixels wide.
pub fn depth_ticks(vmin: f32, vmax: f32, bf: f32, bar_w: usize, s: usize) -> Vec<Tick> {
    let range = vmax - vmin;
    if !(range > 0.0 && bf > 0.0 && bf.is_finite()) {
        return Vec::new();
    }
    let mut kept: Vec<(Tick, (usize, usize))> = Vec::new();
    for &z in NICE_M.iter() {
        let at = (bf / z - vmin) / range;
        if !(0.0..=1.0).contains(&at) {
            continue;
        }
        let text = if z < 1.0 {
            format!("{z:.1}")
        } else {
            format!("{z:.0}")
        };
        let t = Tick {
            at,
            text,
            align: Align::Centre,
        };
        let x = tick_x(0, bar_w, at);
        let span = label_span(&t, x, 0, bar_w, s);
        let gap = 3 * s;
        if kept
            .iter()
            .all(|(_, (a, b))| span.1 + gap <= *a || *b + gap <= span.0)
        {
            kept.push((t, span));
        }
    }
    kept.into_iter().map(|(t, _)| t).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_ticks_are_inside_and_apart() {
        // Disparity 1..50 px with bf = 100: depths 100 m (left) to 2 m (right).
        let ticks = depth_ticks(1.0, 50.0, 100.0, 300, 1);
        let labels: Vec<&str> = ticks.iter().map(|t| t.text.as_str()).collect();
        for want in ["10", "20", "5", "2"] {
            assert!(labels.contains(&want), "{want} in {labels:?}");
        }
        assert!(
            !labels.contains(&"1") && !labels.contains(&"500"),
            "{labels:?}"
        );
        let mut spans: Vec<(usize, usize)> = ticks
            .iter()
            .map(|t| label_span(t, tick_x(0, 300, t.at), 0, 300, 1))
            .collect();
        spans.sort();
        for pair in spans.windows(2) {
            assert!(pair[0].1 < pair[1].0, "labels overlap: {spans:?}");
        }
        assert!(depth_ticks(1.0, 1.0, 100.0, 300, 1).is_empty());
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
        draw_strip(&mut c, at, "A", |t| [(t * 255.0) as u8, 0, 0], &ticks);
        assert_eq!(c.get(4, bar_top(1)), Some([0, 0, 0]));
        assert_eq!(c.get(95, bar_top(1)), Some([255, 0, 0]));
        assert_eq!(c.get(4, 24), Some(FG));
        assert_eq!(c.get(99, 39), Some(BG));
    }
}
