//! Bird's-eye view of a coloured point cloud (the drivable-space picture of the paper's
//! Fig. 1): 0–40 m ahead (image top = far), ±20 m sideways, ground points tinted green.

use crate::ply::Point;

/// Metres ahead covered by the view.
pub const RANGE_AHEAD_M: f32 = 40.0;
/// Metres to each side covered by the view.
pub const RANGE_SIDE_M: f32 = 20.0;
/// Cell size in metres (one output pixel).
pub const CELL_M: f32 = 0.1;

/// Output size `(width, height)` in pixels.
pub fn size() -> (usize, usize) {
    (
        (2.0 * RANGE_SIDE_M / CELL_M).round() as usize,
        (RANGE_AHEAD_M / CELL_M).round() as usize,
    )
}

/// Renders the points (camera frame: x right, y down, z forward) into an interleaved RGB
/// image of [`size`]. Per cell the highest point (smallest y) wins, so obstacles cover the
/// road; points flagged ground are blended 50% with green; empty cells are dark grey.
pub fn render(points: &[Point], ground: &[bool]) -> Vec<u8> {
    let (w, h) = size();
    let mut best = vec![f32::INFINITY; w * h];
    let mut img: Vec<u8> = [24u8, 24, 24].repeat(w * h);
    for (i, p) in points.iter().enumerate() {
        let [x, y, z] = p.xyz;
        if !(z > 0.0 && z < RANGE_AHEAD_M && x > -RANGE_SIDE_M && x < RANGE_SIDE_M && y.is_finite())
        {
            continue;
        }
        let col = ((x + RANGE_SIDE_M) / CELL_M) as usize;
        let row = ((RANGE_AHEAD_M - z) / CELL_M) as usize;
        if col >= w || row >= h {
            continue;
        }
        let cell = row * w + col;
        if y >= best[cell] {
            continue;
        }
        best[cell] = y;
        let rgb = if ground.get(i).copied().unwrap_or(false) {
            [p.rgb[0] / 2, p.rgb[1] / 2 + 110, p.rgb[2] / 2]
        } else {
            p.rgb
        };
        img[cell * 3..cell * 3 + 3].copy_from_slice(&rgb);
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn places_points_in_cells() {
        let (w, h) = size();
        assert_eq!((w, h), (400, 400));
        let pts = [
            Point {
                xyz: [0.05, 1.5, 39.95],
                rgb: [200, 0, 0],
            }, // far, centre: row 0, col 200
            Point {
                xyz: [-19.95, 1.0, 0.05],
                rgb: [0, 0, 200],
            }, // near-left: row 399, col 0
            Point {
                xyz: [0.0, 0.0, 50.0],
                rgb: [255; 3],
            }, // out of range
        ];
        let img = render(&pts, &[false, true, false]);
        assert_eq!(&img[200 * 3..200 * 3 + 3], &[200, 0, 0]);
        let c = (399 * w) * 3;
        assert_eq!(&img[c..c + 3], &[0, 110, 100]);
        assert_eq!(img.iter().filter(|&&v| v == 255).count(), 0);
    }
}
