//! `_panel.png`: the picture people share. Four captioned tiles side by side, input | depth
//! | ground | confidence, each at most [`TILE_MAX_W`] wide, with the depth and confidence
//! legends under their tiles when legends are on.

use super::canvas::{resize_nearest, scale_for, Canvas};
use super::legend;
use super::picture::{self, PictureOptions};
use super::Frame;

/// Widest tile, pixels (wider inputs are shrunk to it, keeping their aspect).
pub const TILE_MAX_W: usize = 480;
/// Background between and around the tiles.
pub const BG: [u8; 3] = [0, 0, 0];
/// The tiles' captions, left to right.
pub const CAPTIONS: [&str; 4] = ["INPUT", "DEPTH", "GROUND (VIOLET)", "CONFIDENCE"];

/// The layout of a panel: tile size, text scale, caption height and gap, all in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Tile width.
    pub tile_w: usize,
    /// Tile height.
    pub tile_h: usize,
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
        let tile_w = w.clamp(1, TILE_MAX_W);
        let tile_h = (h * tile_w / w.max(1)).max(1);
        let scale = scale_for(tile_w);
        Layout {
            tile_w,
            tile_h,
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
            4 * self.tile_w + 3 * self.gap,
            self.caption_h + self.tile_h + self.legend_h,
        )
    }

    /// The left edge of tile `i`.
    pub fn tile_x(&self, i: usize) -> usize {
        i * (self.tile_w + self.gap)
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
        let x = lay.tile_x(i);
        c.text(x + s, 2 * s, CAPTIONS[i], s, legend::FG);
        c.blit(
            x,
            lay.caption_h,
            tw,
            th,
            &resize_nearest(tile, w, h, 3, tw, th),
        );
    }
    if opts.legend {
        let y = lay.caption_h + th;
        picture::draw_depth_legend(&mut c, lay.tile_x(1), y, tw, &scale);
        picture::draw_confidence_legend(&mut c, lay.tile_x(3), y, tw);
    }
    c
}
