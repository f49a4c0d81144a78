//! An RGB drawing surface for the pictures: filled rectangles, lines, text (the 5×7
//! [`super::font`]) and copies of other images, clipped to the canvas.

use super::font;

/// An interleaved RGB image being drawn.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Canvas {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `height × width × 3` bytes, row-major.
    pub data: Vec<u8>,
}

impl Canvas {
    /// A canvas filled with `bg`.
    pub fn new(width: usize, height: usize, bg: [u8; 3]) -> Self {
        Canvas {
            width,
            height,
            data: bg.repeat(width * height),
        }
    }

    /// The colour at `(x, y)`, `None` outside.
    pub fn get(&self, x: usize, y: usize) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y * self.width + x) * 3;
        Some([self.data[i], self.data[i + 1], self.data[i + 2]])
    }

    /// Sets `(x, y)` to `c` (ignored outside).
    pub fn put(&mut self, x: usize, y: usize, c: [u8; 3]) {
        if x < self.width && y < self.height {
            let i = (y * self.width + x) * 3;
            self.data[i..i + 3].copy_from_slice(&c);
        }
    }

    /// Mixes `c` into `(x, y)` with weight `alpha` in `[0, 1]` (ignored outside).
    pub fn blend(&mut self, x: usize, y: usize, c: [u8; 3], alpha: f32) {
        if let Some(old) = self.get(x, y) {
            let mix = |o: u8, n: u8| (o as f32 * (1.0 - alpha) + n as f32 * alpha).round() as u8;
            self.put(
                x,
                y,
                [mix(old[0], c[0]), mix(old[1], c[1]), mix(old[2], c[2])],
            );
        }
    }

    /// Fills the rectangle at `(x, y)` of `w × h` with `c`.
    pub fn fill(&mut self, x: usize, y: usize, w: usize, h: usize, c: [u8; 3]) {
        for yy in y..(y + h).min(self.height) {
            for xx in x..(x + w).min(self.width) {
                self.put(xx, yy, c);
            }
        }
    }

    /// Draws `text` at `scale` with its top-left corner at `(x, y)`.
    pub fn text(&mut self, x: usize, y: usize, text: &str, scale: usize, c: [u8; 3]) {
        font::for_each_pixel(text, x, y, scale, |px, py| self.put(px, py, c));
    }

    /// Draws `text` on a filled box (`pad` pixels around it) so it reads on any background.
    pub fn label(
        &mut self,
        x: usize,
        y: usize,
        text: &str,
        scale: usize,
        fg: [u8; 3],
        bg: [u8; 3],
    ) {
        let pad = scale;
        let w = font::text_width(text, scale) + 2 * pad;
        let h = font::text_height(scale) + 2 * pad;
        self.fill(x, y, w, h, bg);
        self.text(x + pad, y + pad, text, scale, fg);
    }

    /// Copies the interleaved RGB image `src` (`w × h`) with its top-left corner at `(x, y)`.
    pub fn blit(&mut self, x: usize, y: usize, w: usize, h: usize, src: &[u8]) {
        for row in 0..h {
            for col in 0..w {
                let i = (row * w + col) * 3;
                if let Some(c) = src.get(i..i + 3) {
                    self.put(x + col, y + row, [c[0], c[1], c[2]]);
                }
            }
        }
    }

    /// The canvas as one grey byte per pixel (the mean of the three channels).
    pub fn to_gray(&self) -> Vec<u8> {
        self.data
            .chunks_exact(3)
            .map(|c| ((c[0] as u16 + c[1] as u16 + c[2] as u16) / 3) as u8)
            .collect()
    }
}

/// Text scale for a picture `width` pixels wide: 1 up to 500 px, then one step per 500 px
/// with no upper bound, so a label stays about as legible on a 4000-pixel frame shown
/// whole as on a 500-pixel one (its glyphs at least `width / 72` pixels tall).
pub fn scale_for(width: usize) -> usize {
    width / 500 + 1
}

/// A rectangle of pixels: `x..x + w` by `y..y + h`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    /// Left edge.
    pub x: usize,
    /// Top edge.
    pub y: usize,
    /// Width.
    pub w: usize,
    /// Height.
    pub h: usize,
}

impl Rect {
    /// Whether the two rectangles share a pixel.
    pub fn intersects(&self, o: &Rect) -> bool {
        self.x < o.x + o.w && o.x < self.x + self.w && self.y < o.y + o.h && o.y < self.y + self.h
    }

    /// Whether the rectangle lies inside a `width × height` canvas.
    pub fn inside(&self, width: usize, height: usize) -> bool {
        self.x + self.w <= width && self.y + self.h <= height
    }

    /// Whether `(px, py)` is one of its pixels.
    pub fn contains(&self, px: usize, py: usize) -> bool {
        (self.x..self.x + self.w).contains(&px) && (self.y..self.y + self.h).contains(&py)
    }
}

/// Whether no two of `boxes` share a pixel and all lie inside a `width × height` canvas;
/// else the first problem, in words.
pub fn check_apart_and_inside(boxes: &[Rect], width: usize, height: usize) -> Result<(), String> {
    for (i, a) in boxes.iter().enumerate() {
        if !a.inside(width, height) {
            return Err(format!("{a:?} is not inside {width}x{height}"));
        }
        if let Some(b) = boxes[i + 1..].iter().find(|b| a.intersects(b)) {
            return Err(format!("{a:?} overlaps {b:?}"));
        }
    }
    Ok(())
}

/// Nearest-neighbour resize of an interleaved image with `channels` bytes per pixel.
pub fn resize_nearest(
    src: &[u8],
    w: usize,
    h: usize,
    channels: usize,
    nw: usize,
    nh: usize,
) -> Vec<u8> {
    let mut out = Vec::with_capacity(nw * nh * channels);
    for y in 0..nh {
        let sy = (y * h / nh.max(1)).min(h.saturating_sub(1));
        for x in 0..nw {
            let sx = (x * w / nw.max(1)).min(w.saturating_sub(1));
            let i = (sy * w + sx) * channels;
            match src.get(i..i + channels) {
                Some(px) => out.extend_from_slice(px),
                None => out.extend(std::iter::repeat_n(0, channels)),
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_clipped_and_reads_back() {
        let mut c = Canvas::new(10, 8, [1, 2, 3]);
        c.fill(8, 6, 5, 5, [9, 9, 9]);
        assert_eq!(c.get(9, 7), Some([9, 9, 9]));
        assert_eq!(c.get(7, 7), Some([1, 2, 3]));
        assert_eq!(c.get(10, 0), None);
        c.blend(0, 0, [201, 202, 203], 0.5);
        assert_eq!(c.get(0, 0), Some([101, 102, 103]));
        c.text(0, 0, "1", 1, [255, 255, 255]);
        assert_eq!(c.get(2, 0), Some([255, 255, 255]));
        assert_eq!(c.to_gray()[2], 255);
        let small = resize_nearest(&[1, 2, 3, 4], 2, 2, 1, 1, 1);
        assert_eq!(small, vec![1]);
        assert_eq!(resize_nearest(&[7, 8], 2, 1, 1, 4, 1), vec![7, 7, 8, 8]);
        let a = Rect {
            x: 0,
            y: 0,
            w: 4,
            h: 2,
        };
        let b = Rect {
            x: 4,
            y: 0,
            w: 4,
            h: 2,
        };
        assert!(
            !a.intersects(&b)
                && a.intersects(&Rect {
                    x: 3,
                    y: 1,
                    w: 1,
                    h: 1
                })
        );
        assert!(b.inside(8, 2) && !b.inside(7, 2));
        assert!(check_apart_and_inside(&[a, b], 8, 2).is_ok());
        assert!(check_apart_and_inside(&[a, b, a], 8, 2).is_err());
        assert_eq!(
            (scale_for(300), scale_for(1242), scale_for(4000)),
            (1, 3, 9)
        );
    }
}
