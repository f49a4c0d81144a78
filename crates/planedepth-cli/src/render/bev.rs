//! Bird's-eye view of a coloured point cloud (the drivable-space picture of the paper's
//! Fig. 1): 0–40 m ahead (image top = far), ±20 m sideways, ground points tinted violet (a
//! colour no road scene's objects are confused with), range rings every 10 m with labels,
//! the camera marked at the bottom centre and the axes named.

use super::canvas::Canvas;
use super::ply::Point;

/// Metres ahead covered by the view.
pub const RANGE_AHEAD_M: f32 = 40.0;
/// Metres to each side covered by the view.
pub const RANGE_SIDE_M: f32 = 20.0;
/// Cell size in metres (one output pixel).
pub const CELL_M: f32 = 0.1;

/// Spacing of the range rings, metres.
pub const RING_M: f32 = 10.0;
/// Colour of empty cells.
pub const EMPTY: [u8; 3] = [24, 24, 24];
/// The colour ground points are mixed with (half and half).
pub const GROUND_TINT: [u8; 3] = [160, 60, 255];
/// Colour of the range rings.
pub const RING: [u8; 3] = [150, 150, 150];
/// Colour of the camera marker.
pub const CAMERA: [u8; 3] = [255, 255, 255];

/// Output size `(width, height)` in pixels.
pub fn size() -> (usize, usize) {
    (
        (2.0 * RANGE_SIDE_M / CELL_M).round() as usize,
        (RANGE_AHEAD_M / CELL_M).round() as usize,
    )
}

/// A ground point's colour: half its own, half [`GROUND_TINT`].
pub fn tint(rgb: [u8; 3]) -> [u8; 3] {
    let mix = |a: u8, b: u8| ((a as u16 + b as u16) / 2) as u8;
    [
        mix(rgb[0], GROUND_TINT[0]),
        mix(rgb[1], GROUND_TINT[1]),
        mix(rgb[2], GROUND_TINT[2]),
    ]
}

/// Renders the points (camera frame: x right, y down, z forward) into an interleaved RGB
/// image of [`size`]. Per cell the highest point (smallest y) wins, so obstacles cover the
/// road; points flagged ground are [`tint`]ed; empty cells are [`EMPTY`]. The rings, labels
/// and camera marker of [`draw_guides`] are drawn on top.
pub fn render(points: &[Point], ground: &[bool]) -> Vec<u8> {
    let (w, h) = size();
    let mut best = vec![f32::INFINITY; w * h];
    let mut img: Vec<u8> = EMPTY.repeat(w * h);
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
            tint(p.rgb)
        } else {
            p.rgb
        };
        img[cell * 3..cell * 3 + 3].copy_from_slice(&rgb);
    }
    let mut canvas = Canvas {
        width: w,
        height: h,
        data: img,
    };
    draw_guides(&mut canvas);
    canvas.data
}

/// The pixel of the point `r` metres from the camera at `angle` radians from the right
/// (pi/2 = straight ahead), if inside the view.
fn at_range(r: f32, angle: f32) -> Option<(usize, usize)> {
    let (w, h) = size();
    let x = (w as f32 / 2.0 + r / CELL_M * angle.cos()).round();
    let y = (h as f32 - r / CELL_M * angle.sin()).round();
    (x >= 0.0 && y >= 0.0 && (x as usize) < w && (y as usize) < h)
        .then_some((x as usize, y as usize))
}

/// Range rings every [`RING_M`] around the camera with their distance, the camera as a
/// triangle at the bottom centre pointing forward, and FORWARD / LEFT / RIGHT.
pub fn draw_guides(c: &mut Canvas) {
    let (w, h) = size();
    let bg = [0, 0, 0];
    let mut r = RING_M;
    while r <= RANGE_AHEAD_M + 1e-3 {
        let steps = (std::f32::consts::PI * r / CELL_M * 2.0) as usize;
        for k in 0..=steps {
            let angle = std::f32::consts::PI * k as f32 / steps as f32;
            if let Some((x, y)) = at_range(r, angle) {
                c.put(x, y, RING);
            }
        }
        if let Some((x, y)) = at_range(r, 70f32.to_radians()) {
            c.label(
                x + 2,
                y.saturating_sub(3),
                &format!("{r:.0} M"),
                1,
                RING,
                bg,
            );
        }
        r += RING_M;
    }
    let (cx, bottom) = (w / 2, h - 1);
    for dy in 0..12 {
        let half = dy / 2;
        c.fill(cx - half, bottom - 11 + dy, 2 * half + 1, 1, CAMERA);
    }
    c.label(cx - 50, bottom - 10, "CAMERA", 1, CAMERA, bg);
    let fw = super::font::text_width("FORWARD", 1);
    c.label((w - fw) / 2 - 1, 1, "FORWARD", 1, CAMERA, bg);
    c.label(1, bottom - 10, "LEFT", 1, CAMERA, bg);
    let rw = super::font::text_width("RIGHT", 1);
    c.label(w - rw - 3, bottom - 10, "RIGHT", 1, CAMERA, bg);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn places_points_in_cells_under_the_guides() {
        let (w, h) = size();
        assert_eq!((w, h), (400, 400));
        let pts = [
            Point {
                xyz: [-15.05, 1.5, 35.05],
                rgb: [200, 0, 0],
            }, // far left: row 49, col 49
            Point {
                xyz: [15.05, 1.0, 5.05],
                rgb: [0, 0, 200],
            }, // near right, ground: row 349, col 350
            Point {
                xyz: [0.0, 0.0, 50.0],
                rgb: [1, 2, 3],
            }, // out of range
        ];
        let img = render(&pts, &[false, true, false]);
        let px = |x: usize, y: usize| {
            let i = (y * w + x) * 3;
            [img[i], img[i + 1], img[i + 2]]
        };
        assert_eq!(px(49, 49), [200, 0, 0]);
        assert_eq!(px(350, 349), [80, 30, 227]);
        assert_eq!(tint([0, 0, 200]), [80, 30, 227]);
        assert!(!img.chunks_exact(3).any(|c| c == [1, 2, 3]));
        // rings straight ahead at 10, 20 and 30 m; the camera at the bottom centre
        for r in [100, 200, 300] {
            assert_eq!(px(200, 400 - r), RING, "ring at {r} px");
        }
        assert_eq!(px(200, 398), CAMERA);
        assert_eq!(px(100, 200), EMPTY);
    }
}
