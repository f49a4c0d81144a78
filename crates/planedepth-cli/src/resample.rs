//! Area-average resizing of RGB8 rows as they arrive: a decoder hands its rows one at a time
//! and only the output and the few output rows still open are held, so a 200 MP photo is
//! shrunk without its full-size copy in memory (docs/limits.md).

/// Each output pixel is the mean of the source area it covers (fractional pixels weighted by
/// their overlap); an enlarged axis gives the source pixels under each output pixel.
pub struct AreaResize {
    src: (usize, usize),
    dst: (usize, usize),
    /// Per output column: the source columns it covers and their weights (summing to 1).
    xtaps: Vec<Vec<(usize, f32)>>,
    /// The current source row, resized to the output width (`3 × dst.0`).
    row: Vec<f32>,
    /// Output rows still open: their index and their running sums.
    open: std::collections::VecDeque<(usize, Vec<f32>)>,
    /// Source rows pushed so far.
    y: usize,
    /// The finished output rows, RGB8.
    out: Vec<u8>,
}

/// The source interval `[a, b)` output pixel `i` of `n` covers on a source axis of `len`.
fn interval(i: usize, n: usize, len: usize) -> (f64, f64) {
    let s = len as f64 / n as f64;
    (i as f64 * s, ((i + 1) as f64 * s).min(len as f64))
}

impl AreaResize {
    /// A resize of `src` (width, height) to `dst`; both at least 1×1.
    pub fn new(src: (usize, usize), dst: (usize, usize)) -> Self {
        let xtaps = (0..dst.0)
            .map(|i| {
                let (a, b) = interval(i, dst.0, src.0);
                let first = a.floor() as usize;
                let last = (b.ceil() as usize).clamp(first + 1, src.0);
                (first..last)
                    .filter_map(|x| {
                        let ov = b.min(x as f64 + 1.0) - a.max(x as f64);
                        (ov > 0.0).then_some((x, (ov / (b - a)) as f32))
                    })
                    .collect()
            })
            .collect();
        AreaResize {
            src,
            dst,
            xtaps,
            row: vec![0.0; 3 * dst.0],
            open: Default::default(),
            y: 0,
            out: Vec::with_capacity(3 * dst.0 * dst.1),
        }
    }

    /// Adds the next source row (`3 × src.0` bytes of RGB8). Rows past the last are ignored.
    pub fn push(&mut self, rgb: &[u8]) {
        let (sh, dh) = (self.src.1, self.dst.1);
        if self.y >= sh || rgb.len() < 3 * self.src.0 {
            return;
        }
        for (dx, taps) in self.xtaps.iter().enumerate() {
            let mut px = [0f32; 3];
            for &(x, w) in taps {
                for c in 0..3 {
                    px[c] += w * rgb[3 * x + c] as f32;
                }
            }
            self.row[3 * dx..3 * dx + 3].copy_from_slice(&px);
        }
        let y = self.y;
        let (top, bottom) = (y as f64, (y + 1) as f64);
        let mut oy = ((top * dh as f64 / sh as f64).floor() as usize).min(dh - 1);
        while oy < dh {
            let (a, b) = interval(oy, dh, sh);
            if a >= bottom {
                break;
            }
            let ov = b.min(bottom) - a.max(top);
            if ov > 0.0 {
                let w = (ov / (b - a)) as f32;
                if self.open.back().is_none_or(|(o, _)| *o < oy) {
                    self.open.push_back((oy, vec![0.0; 3 * self.dst.0]));
                }
                if let Some((_, acc)) = self.open.iter_mut().find(|(o, _)| *o == oy) {
                    for (a, r) in acc.iter_mut().zip(&self.row) {
                        *a += w * r;
                    }
                }
            }
            oy += 1;
        }
        self.y += 1;
        // Output rows whose source interval ends within the rows pushed are done.
        while let Some((o, _)) = self.open.front() {
            let (_, b) = interval(*o, dh, sh);
            if b > self.y as f64 + 1e-9 && self.y < sh {
                break;
            }
            if let Some((_, acc)) = self.open.pop_front() {
                self.out
                    .extend(acc.iter().map(|v| v.round().clamp(0.0, 255.0) as u8));
            }
        }
    }

    /// The output image (RGB8, `dst.0 × dst.1`), or `None` when fewer source rows than its
    /// height were pushed.
    pub fn finish(self) -> Option<Vec<u8>> {
        (self.y == self.src.1 && self.out.len() == 3 * self.dst.0 * self.dst.1).then_some(self.out)
    }
}

/// Writes the RGB8 form of a row of `channels`-sample pixels (grey, grey + alpha, RGB, RGBA:
/// alpha dropped, as `into_rgb8` does) into `out`.
pub fn to_rgb<'a>(row: &'a [u8], channels: usize, out: &'a mut Vec<u8>) -> &'a [u8] {
    if channels == 3 {
        return row;
    }
    out.clear();
    for px in row.chunks_exact(channels.max(1)) {
        match channels {
            1 | 2 => out.extend_from_slice(&[px[0]; 3]),
            _ => out.extend_from_slice(&px[..3]),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn resize(src: &[u8], s: (usize, usize), d: (usize, usize)) -> Vec<u8> {
        let mut r = AreaResize::new(s, d);
        for row in src.chunks(3 * s.0) {
            r.push(row);
        }
        r.finish().unwrap()
    }

    #[test]
    fn halving_is_the_mean_of_each_2x2_block() {
        // 4x2 grey levels 0, 10, 20, 30 / 40, 50, 60, 70 -> 2x1: (0+10+40+50)/4, (20+30+60+70)/4.
        let g = [0u8, 10, 20, 30, 40, 50, 60, 70];
        let src: Vec<u8> = g.iter().flat_map(|&v| [v, v, 255 - v]).collect();
        assert_eq!(resize(&src, (4, 2), (2, 1)), [25, 25, 230, 45, 45, 210]);
    }

    #[test]
    fn a_third_weights_fractional_pixels_and_keeps_constants() {
        // 3 columns -> 2: [0, 1.5) and [1.5, 3): (a + b/2) / 1.5, (b/2 + c) / 1.5.
        let src = [30u8, 30, 30, 60, 60, 60, 90, 90, 90];
        assert_eq!(resize(&src, (3, 1), (2, 1)), [40, 40, 40, 80, 80, 80]);
        let flat = vec![77u8; 3 * 7 * 5];
        assert_eq!(resize(&flat, (7, 5), (3, 2)), vec![77u8; 3 * 3 * 2]);
        // Enlarged: each output pixel takes the source pixel under it.
        assert_eq!(
            resize(&[0, 0, 0, 200, 200, 200], (2, 1), (4, 2)),
            [[0u8; 6], [200; 6], [0; 6], [200; 6]].concat()
        );
        let mut short = AreaResize::new((2, 2), (1, 1));
        short.push(&[1, 2, 3, 4, 5, 6]);
        assert!(short.finish().is_none());
        let mut buf = Vec::new();
        assert_eq!(to_rgb(&[9, 1, 8, 2], 2, &mut buf), [9, 9, 9, 8, 8, 8]);
        assert_eq!(to_rgb(&[1, 2, 3, 4], 4, &mut buf), [1, 2, 3]);
    }
}
