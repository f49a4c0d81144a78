//! `_panel.png`: the picture people share. Four captioned tiles side by side, input | depth
//! | ground | confidence, each at most [`TILE_MAX_W`] wide (and at least [`MIN_COL_W`], so
//! captions fit), with the depth and confidence legends under their tiles when legends are on.

use super::canvas::{resize_nearest, scale_for, Canvas, Rect};
use super::font;
use super::legend;
use super::picture::{self, PictureOptions};
use super::Frame;

/// Widest tile, pixels (wider inputs are shrunk to it, keeping their aspect).
pub const TILE_MAX_W: usize = 480;
/// Narrowest column, pixels: narrower inputs are enlarged (by a whole factor, while the tile
/// stays at most [`TILE_MAX_W`] tall) and centred in columns this wide, so that captions and
/// legends fit.
pub const MIN_COL_W: usize = 120;
/// Background between and around the tiles.
pub const BG: [u8; 3] = [0, 0, 0];
/// The tiles' captions, left to right, each the longest first (the first that fits is drawn).
pub const CAPTIONS: [&[&str]; 4] = [
    &["INPUT"],
    &["DEPTH"],
    &["GROUND (VIOLET)", "GROUND"],
    &["CONFIDENCE", "CONF."],
];

/// The layout of a panel: tile size, column width, text scale, caption height and gap, all
/// in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Tile width.
    pub tile_w: usize,
    /// Tile height.
    pub tile_h: usize,
    /// Column width (the tile, or [`MIN_COL_W`] for narrow tiles).
    pub col_w: usize,
    /// Text scale.
    pub scale: usize,
    /// Height of the caption row above the tiles.
    pub caption_h: usize,
    /// Gap between tiles.
    pub gap: usize,
    /// Height of the legend row (0 without legends).
    pub legend_h: usize,
}

impl Layout {
    /// The layout for a `w × h` input.
    pub fn new(w: usize, h: usize, legend: bool) -> Self {
        let mut tile_w = w.clamp(1, TILE_MAX_W);
        let mut tile_h = (h * tile_w / w.max(1)).max(1);
        if tile_w < MIN_COL_W {
            let k = MIN_COL_W.div_ceil(tile_w).min((TILE_MAX_W / tile_h).max(1));
            tile_w *= k;
            tile_h *= k;
        }
        let col_w = tile_w.max(MIN_COL_W);
        let scale = scale_for(col_w);
        Layout {
            tile_w,
            tile_h,
            col_w,
            scale,
            caption_h: 11 * scale,
            gap: 4 * scale,
            legend_h: if legend {
                legend::strip_height(scale)
            } else {
                0
            },
        }
    }

    /// The panel's `(width, height)`.
    pub fn size(&self) -> (usize, usize) {
        (
            4 * self.col_w + 3 * self.gap,
            self.caption_h + self.tile_h + self.legend_h,
        )
    }

    /// The left edge of column `i`.
    pub fn col_x(&self, i: usize) -> usize {
        i * (self.col_w + self.gap)
    }

    /// The left edge of tile `i` (centred in its column).
    pub fn tile_x(&self, i: usize) -> usize {
        self.col_x(i) + (self.col_w - self.tile_w) / 2
    }

    /// Caption `i` as drawn (the first of [`CAPTIONS`]`[i]` that fits its column) and its box.
    pub fn caption(&self, i: usize) -> (&'static str, Rect) {
        let s = self.scale;
        let text = legend::fit(CAPTIONS[i], self.col_w.saturating_sub(2 * s), s);
        let r = Rect {
            x: self.col_x(i) + s,
            y: 2 * s,
            w: font::text_width(text, s),
            h: font::text_height(s),
        };
        (text, r)
    }

    /// The boxes of every label the panel draws: the four captions and, with legends, the
    /// depth legend's (colours on `scale`) and the confidence legend's.
    pub fn label_boxes(&self, scale: &picture::DepthScale) -> Vec<Rect> {
        let mut boxes: Vec<Rect> = (0..4).map(|i| self.caption(i).1).collect();
        if self.legend_h > 0 {
            let y = self.caption_h + self.tile_h;
            boxes.extend(
                picture::depth_legend_layout(self.col_x(1), y, self.col_w, scale).label_boxes(),
            );
            boxes.extend(
                picture::confidence_legend_layout(self.col_x(3), y, self.col_w).label_boxes(),
            );
        }
        boxes
    }
}

/// Renders the panel of `r` (which needs its colours, ground and confidence maps).
pub fn render(r: &Frame<'_>, opts: &PictureOptions) -> Canvas {
    let (w, h) = (r.width, r.height);
    let lay = Layout::new(w, h, opts.legend);
    let (pw, ph) = lay.size();
    let mut c = Canvas::new(pw, ph, BG);
    let rgb: Vec<u8> = if r.rgb.len() == w * h * 3 {
        r.rgb.to_vec()
    } else {
        vec![128; w * h * 3]
    };
    let scale = picture::depth_scale(r, opts);
    let mut depth = super::colormap::colorize_range(r.disp, scale.vmin, scale.vmax);
    let mut rgb = rgb;
    super::outside::dim_rgb(&mut rgb, r.disp);
    let mut ground = rgb.clone();
    for (px, &p) in ground.chunks_exact_mut(3).zip(r.ground_prob) {
        if p > 0.5 {
            let t = super::bev::tint([px[0], px[1], px[2]]);
            px.copy_from_slice(&t);
        }
    }
    let mut conf: Vec<u8> = r
        .confidence
        .iter()
        .flat_map(|&v| {
            let g = picture::confidence_byte(v);
            [g, g, g]
        })
        .collect();
    super::outside::hatch_rgb(&mut depth, r.disp, w);
    super::outside::hatch_rgb(&mut conf, r.disp, w);
    let (tw, th, s) = (lay.tile_w, lay.tile_h, lay.scale);
    for (i, tile) in [&rgb, &depth, &ground, &conf].into_iter().enumerate() {
        let (text, r) = lay.caption(i);
        c.text(r.x, r.y, text, s, legend::FG);
        c.blit(
            lay.tile_x(i),
            lay.caption_h,
            tw,
            th,
            &resize_nearest(tile, w, h, 3, tw, th),
        );
    }
    if opts.legend {
        let y = lay.caption_h + th;
        picture::draw_depth_legend(&mut c, lay.col_x(1), y, lay.col_w, &scale);
        picture::draw_confidence_legend(&mut c, lay.col_x(3), y, lay.col_w);
    }
    c
}
