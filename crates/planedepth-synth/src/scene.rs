//! What shading needs to know of a drive's scene (`scene.Scene`): the road's markings, the
//! boxes' shading attributes and the lighting, plus the per-frame box tables derived from the
//! boxes' world positions (window grids, wheel centres).

use crate::raycast::Ground;

/// Box surface styles (`scene.py`).
pub const PLASTER: u8 = 0;
/// Brick walls (facade with courses).
pub const BRICK: u8 = 1;
/// Concrete walls.
pub const CONCRETE: u8 = 2;
/// Hedges and tree crowns.
pub const LEAVES: u8 = 3;
/// Tree trunks.
pub const BARK: u8 = 4;
/// Poles.
pub const METAL: u8 = 5;
/// Car bodies.
pub const PAINT: u8 = 6;
/// Car cabins.
pub const GLASS: u8 = 7;

/// Road markings (`scene.Road`).
#[derive(Clone, Copy, Debug)]
pub struct Markings {
    /// Lane width (m): solid edge lines at Y = +-lane width.
    pub lane_width: f64,
    /// Dashed centre line at Y = 0.
    pub centre_line: bool,
    /// Solid lane lines.
    pub edge_lines: bool,
    /// Dash length (m).
    pub dash: f64,
    /// Gap between dashes (m).
    pub gap: f64,
}

/// Per-box shading attributes (constant over a drive).
pub struct BoxAttrs {
    /// class id written for hits of the box
    pub cls: Vec<u8>,
    /// surface style (PLASTER..GLASS)
    pub style: Vec<u8>,
    /// albedo (linear RGB)
    pub color: Vec<[f32; 3]>,
    /// texture offsets (m) of the face coordinates
    pub tex_off: Vec<[f32; 2]>,
    /// window grid: spacing, storey height, width, height, sill (spacing 0 = no windows)
    pub windows: Vec<[f32; 5]>,
}

/// One drive's scene as shading sees it.
pub struct SceneData {
    /// the ground of the cast
    pub ground: Ground,
    /// the road markings
    pub marks: Markings,
    /// per-box attributes
    pub boxes: BoxAttrs,
    /// Lambert + ambient factor per face code (0..5 box faces, 6 horizontal ground)
    pub lut: [f32; 7],
    /// per-drive sky cloud offset
    pub sky_off: [f32; 2],
}

/// Outward normals of the face codes 0..5 and 6 (horizontal ground).
const CODE_NORMALS: [[f32; 3]; 7] = [
    [-1.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, -1.0],
    [0.0, 0.0, 1.0],
    [0.0, 0.0, 1.0],
];

/// The Lambert + ambient LUT of `shading.shade`: amb + (1 - amb) 1.1 max(n . sun, 0).
pub fn light_lut(sun: [f32; 3], ambient: f64) -> [f32; 7] {
    let amb = ambient as f32;
    let k = ((1.0 - ambient) * 1.1) as f32;
    CODE_NORMALS.map(|n| amb + k * (n[0] * sun[0] + n[1] * sun[1] + n[2] * sun[2]).max(0.0))
}

/// Window grid of a box at this frame (`shading._window_table`), float32.
#[derive(Clone, Copy, Default)]
pub struct WindowGrid {
    /// first window centre along x (faces along x) and along y (faces along y)
    pub ox: f32,
    /// see `ox`
    pub oy: f32,
    /// spacing of the columns
    pub sx: f32,
    /// storey height
    pub fh: f32,
    /// window centre height within a storey
    pub zmid: f32,
    /// roof height + 0.01
    pub roof: f32,
    /// half extents + 0.1 m frame margin across and up
    pub hx: f32,
    /// see `hx`
    pub hz: f32,
    /// window width
    pub ww: f32,
    /// window height
    pub wh: f32,
}

/// Per-frame tables of the boxes from their world extents.
pub struct FrameBoxes {
    /// window grid per box (zero spacing for none)
    pub windows: Vec<WindowGrid>,
    /// x of the two wheel centres per box (cars)
    pub wheels: Vec<[f32; 2]>,
}

impl FrameBoxes {
    /// The tables of boxes with world extents lo/hi (float64, as numpy computed them).
    pub fn new(attrs: &BoxAttrs, lo: &[[f64; 3]], hi: &[[f64; 3]]) -> Self {
        let windows = attrs
            .windows
            .iter()
            .zip(lo.iter().zip(hi))
            .map(|(w, (l, h))| {
                let [sx, fh, ww, wh, sill] = w.map(f64::from);
                let centre = |a: usize| {
                    let slack = if sx > 0.0 {
                        0.5 * (h[a] - l[a]).rem_euclid(sx)
                    } else {
                        0.0
                    };
                    (l[a] + slack + 0.5 * sx) as f32
                };
                let zmid = sill + 0.5 * wh;
                WindowGrid {
                    ox: centre(0),
                    oy: centre(1),
                    sx: sx as f32,
                    fh: fh as f32,
                    zmid: zmid as f32,
                    roof: (h[2] + 0.01) as f32,
                    hx: ww as f32 * 0.5 + 0.1,
                    hz: wh as f32 * 0.5 + 0.1,
                    ww: ww as f32,
                    wh: wh as f32,
                }
            })
            .collect();
        let wheels = lo
            .iter()
            .zip(hi)
            .map(|(l, h)| {
                [
                    (0.82 * l[0] + 0.18 * h[0]) as f32,
                    (0.18 * l[0] + 0.82 * h[0]) as f32,
                ]
            })
            .collect();
        Self { windows, wheels }
    }
}
