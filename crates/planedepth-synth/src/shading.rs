//! Materials and lighting: turns ray hits into linear RGB and refined class ids.
//!
//! Every pattern (asphalt grain, lane markings, paving joints, bricks, windows, wheels) is a
//! function of the 3-D surface point filtered to the pixel footprint, so both cameras and all
//! frames see the same surface texture; lighting is Lambert with a per-drive sun and an
//! ambient term per face code, darkened at the foot of vertical faces (no cast shadows). The
//! formulas are those of the former numpy `shading.py`, in float32.

use crate::raycast::{Hits, GROUND_CODE, KERB, LANE, ROAD, SIDEWALK, SKY, TERRAIN};
use crate::scene::{
    FrameBoxes, SceneData, BARK, BRICK, CONCRETE, GLASS, LEAVES, METAL, PAINT, PLASTER,
};
use crate::texture::{floor, pulse, Lines, NoiseTables, Texel};

/// A hit as the materials see it: world point, pixel footprint (m), face axis, box index.
struct Surf {
    p: [f32; 3],
    fp: f32,
    ax: u8,
    obj: usize,
}

/// Everything constant while one view is shaded.
pub struct Shader<'a> {
    /// the drive's scene
    pub scene: &'a SceneData,
    /// the noise pyramid
    pub tex: &'a NoiseTables,
    /// the boxes' per-frame tables
    pub frame: &'a FrameBoxes,
    /// world origin of the rays (float32)
    pub origin: [f32; 3],
    /// angle of one pixel (1 / f)
    pub pixel_angle: f32,
}

const SKY_HAZE: [f32; 3] = [0.86, 0.9, 0.95];
const SKY_ZENITH: [f32; 3] = [0.45, 0.62, 0.9];
const WINDOW_TINT: [f32; 3] = [0.8, 0.9, 1.0];

impl Shader<'_> {
    /// Linear RGB (3 floats a ray, before the per-frame gain and tint) and class ids
    /// (`cls` with lane markings set) of the hits of a ray grid (records dx, dy, dz, length).
    pub fn shade(&self, rays: &[f32], hits: &Hits, cls: &[u8]) -> (Vec<f32>, Vec<u8>) {
        let n = hits.t.len();
        let mut rgb = Vec::with_capacity(3 * n);
        let mut out_cls = cls.to_vec();
        for (i, r) in rays.chunks_exact(4).enumerate().take(n) {
            let d = [r[0], r[1], r[2]];
            let (col, lane) = self.pixel(d, r[3], hits.t[i], cls[i], hits.obj[i], hits.code[i]);
            rgb.extend_from_slice(&col);
            if lane {
                out_cls[i] = LANE;
            }
        }
        (rgb, out_cls)
    }

    /// Colour of one ray and whether it shows a lane marking.
    #[inline]
    fn pixel(
        &self,
        d: [f32; 3],
        len: f32,
        t: f32,
        cls: u8,
        obj: i32,
        code: u8,
    ) -> ([f32; 3], bool) {
        let sc = self.scene;
        if obj < 0 && cls == SKY {
            return (self.sky(d), false);
        }
        let o = self.origin;
        let p = [t * d[0] + o[0], t * d[1] + o[1], t * d[2] + o[2]];
        let is_box = obj >= 0;
        let (ax, code) = if is_box {
            (code >> 1, code)
        } else if cls == KERB {
            (1, if d[1] > 0.0 { 2 } else { 3 }) // kerb faces look back at the road
        } else {
            (2, GROUND_CODE)
        };
        let dax = d[ax as usize];
        let cos = (dax.abs() / len).max(0.03);
        let fp = t * len * self.pixel_angle / cos.sqrt();
        let s = Surf {
            p,
            fp,
            ax,
            obj: obj.max(0) as usize,
        };
        let (alb, lane) = if is_box {
            let style = sc.boxes.style.get(s.obj).copied().unwrap_or(METAL);
            (self.box_material(style, &s), false)
        } else {
            match cls {
                ROAD => self.road(&s),
                SIDEWALK => (self.sidewalk(&s), false),
                KERB => (self.kerb(&s), false),
                TERRAIN => (self.terrain(&s), false),
                _ => ([0.5; 3], false),
            }
        };
        let mut f = sc.lut[code.min(GROUND_CODE) as usize];
        if code != GROUND_CODE && !(is_box && ax == 2) {
            f *= (p[2] * -2.0).exp() * -0.3 + 1.0; // darkening at the foot of vertical faces
        }
        (alb.map(|c| c * f), lane)
    }

    /// Sky colour by direction: horizon haze to zenith blue, soft clouds.
    fn sky(&self, d: [f32; 3]) -> [f32; 3] {
        let [dx, dy, dz] = d;
        let e = (dz / (dx * dx + dy * dy + dz * dz).sqrt()).clamp(0.0, 1.0);
        let az = dy.atan2(dx);
        let k = (e / 0.45).clamp(0.0, 1.0).powf(0.7);
        let off = self.scene.sky_off;
        let cl =
            (self.tex.coarse(az * 40.0 + off[0], e * 80.0 + off[1], 1.0) * 0.5).clamp(0.0, 1.0);
        std::array::from_fn(|c| {
            (SKY_HAZE[c] * (1.0 - k) + SKY_ZENITH[c] * k) * (1.0 - cl) + cl * 0.97
        })
    }

    /// Asphalt grain and patches with the dashed centre line and optional solid lane lines.
    fn road(&self, s: &Surf) -> ([f32; 3], bool) {
        let (x, y, fp, tex) = (s.p[0], s.p[1], s.fp, self.tex);
        let m = &self.scene.marks;
        let n = tex.multi(x, y, fp, Texel::new(0.008));
        let mut g = 0.27 + 0.06 * n + 0.02 * tex.coarse(x * 0.11, y * 0.11, Texel::new(0.05).inv);
        let mut mark = 0.0f32;
        let half = (0.5 * 0.12f64) as f32;
        if m.centre_line {
            mark = pulse(y, half, fp);
            if mark != 0.0 {
                mark *= Lines::new(m.dash + m.gap, m.dash).coverage(x - (0.5 * m.dash) as f32, fp);
            }
        }
        if m.edge_lines {
            for yc in [m.lane_width, -m.lane_width] {
                mark = mark.max(pulse(y - yc as f32, half, fp));
            }
        }
        if mark != 0.0 {
            g += (0.78 + 0.1 * n.clamp(-1.0, 1.0) - g) * mark;
        }
        ([g, g, g * 1.02], mark > 0.5)
    }

    /// Paving slabs (0.3 m) with dark joints.
    fn sidewalk(&self, s: &Surf) -> [f32; 3] {
        let (x, y, fp) = (s.p[0], s.p[1], s.fp);
        let n = self.tex.multi(x + 300.0, y, fp, Texel::new(0.01));
        let slabs = Lines::new(0.3, 0.012);
        let joints = slabs
            .coverage(x, fp)
            .max(slabs.coverage(y - self.scene.ground.half_width, fp));
        let g = (0.5 + 0.07 * n) * (1.0 - 0.45 * joints);
        [g, g * 0.96, g * 0.92]
    }

    /// Granite kerb stones.
    fn kerb(&self, s: &Surf) -> [f32; 3] {
        let n = self.tex.noise(
            s.p[0] * 1.3,
            s.p[2] * 1.3 + 50.0,
            s.fp,
            Texel::new(0.008).inv,
        );
        [0.58 + 0.08 * n; 3]
    }

    /// Grass behind the sidewalk.
    fn terrain(&self, s: &Surf) -> [f32; 3] {
        let g = 1.0
            + 0.35
                * self
                    .tex
                    .multi(s.p[0], s.p[1] + 777.0, s.fp, Texel::new(0.012));
        [g * 0.22, g * 0.3, g * 0.12]
    }

    /// Surface coordinates (a, b) of a box face (horizontal, vertical) with the box's offsets.
    fn face_coords(&self, s: &Surf) -> (f32, f32) {
        let off = self
            .scene
            .boxes
            .tex_off
            .get(s.obj)
            .copied()
            .unwrap_or([0.0; 2]);
        let a = if s.ax == 0 { s.p[1] } else { s.p[0] };
        let b = if s.ax != 2 { s.p[2] } else { s.p[1] };
        (a + off[0], b + off[1])
    }

    fn color(&self, s: &Surf) -> [f32; 3] {
        self.scene
            .boxes
            .color
            .get(s.obj)
            .copied()
            .unwrap_or([0.5; 3])
    }

    /// The material of a box style.
    fn box_material(&self, style: u8, s: &Surf) -> [f32; 3] {
        match style {
            PLASTER | BRICK => self.facade(s, style == BRICK),
            CONCRETE => self.noisy(s, 0.12, 0.01, 1.0, 1.0, true),
            LEAVES => self.noisy(s, 0.55, 0.01, 1.7, 1.7, true),
            BARK => self.noisy(s, 0.3, 0.01, 3.0, 0.6, false),
            PAINT => self.paint(s),
            GLASS => self.noisy(s, 0.12, 0.02, 0.3, 1.0, false),
            _ => self.noisy(s, 0.06, 0.01, 1.0, 1.0, false), // METAL
        }
    }

    /// Base colour modulated by (multi-)noise of the face coordinates.
    fn noisy(
        &self,
        s: &Surf,
        contrast: f32,
        texel: f64,
        sa: f32,
        sb: f32,
        multi: bool,
    ) -> [f32; 3] {
        let (a, b) = self.face_coords(s);
        let (sa_, sb_, fp) = (a * sa, b * sb, s.fp * sa.max(sb));
        let tx = Texel::new(texel);
        let n = if multi {
            self.tex.multi(sa_, sb_, fp, tx)
        } else {
            self.tex.noise(sa_, sb_, fp, tx.inv)
        };
        let f = (1.0 + contrast * n).clamp(0.15, 3.0);
        self.color(s).map(|c| c * f)
    }

    /// Plaster or brick walls with a centred window grid on vertical faces.
    fn facade(&self, s: &Surf, brick: bool) -> [f32; 3] {
        let (a, b) = self.face_coords(s);
        let (z, fp) = (s.p[2], s.fp);
        let f = 1.0 + 0.08 * self.tex.multi(a, b, fp, Texel::new(0.012));
        let mut alb = self.color(s).map(|c| c * f);
        if brick {
            let ri = floor(z * (1.0 / 0.075f64) as f32) as i32; // brick course
            let ab = (ri & 1) as f32 * 0.12 + a; // every other course shifted by half a brick
            let mortar = Lines::new(0.075, 0.012)
                .coverage(z, fp)
                .max(Lines::new(0.24, 0.012).coverage(ab, fp));
            let mut h = (floor(ab * (1.0 / 0.24f64) as f32) as i32 as u32).wrapping_mul(73_856_093);
            h ^= (ri as u32).wrapping_mul(19_349_663);
            h ^= h >> 13;
            h = h.wrapping_mul(1_274_126_177);
            let mut jit = (h & 0xffff) as f32 * (0.25 / 65535.0f64) as f32 - 0.125; // per-brick brightness
            jit *= (1.0 - fp * 20.0).clamp(0.0, 1.0); // fades out once bricks are sub-pixel
            jit = (jit + 1.0) * (1.0 - mortar);
            alb = alb.map(|c| c * jit + mortar * 0.72);
        }
        let has = self
            .scene
            .boxes
            .windows
            .get(s.obj)
            .is_some_and(|w| w[0] > 0.0)
            && s.ax != 2;
        if has {
            self.window(&mut alb, s, a);
        }
        alb
    }

    /// Paint the framed dark window of the box's grid nearest to the hit (in place).
    fn window(&self, alb: &mut [f32; 3], s: &Surf, a: f32) {
        let Some(w) = self.frame.windows.get(s.obj) else {
            return;
        };
        let (p, fp) = (s.p, s.fp);
        let mut ac = if s.ax != 0 { p[0] - w.ox } else { p[1] - w.oy };
        ac /= w.sx; // window column coordinate: centres at integers
        ac -= floor(ac + 0.5);
        ac *= w.sx;
        let storey = floor(p[2] / w.fh);
        let zc = p[2] - storey * w.fh - w.zmid; // height within the storey, from the window centre
        let near = ac.abs() < w.hx + fp && zc.abs() < w.hz + fp && (storey + 1.0) * w.fh <= w.roof;
        if !near {
            return;
        }
        let cov = pulse(ac, 0.5 * w.ww, fp) * pulse(zc, 0.5 * w.wh, fp);
        let frame = pulse(ac, 0.5 * (w.ww + 0.16), fp) * pulse(zc, 0.5 * (w.wh + 0.16), fp) - cov;
        let glass = 0.1
            + 0.05 * self.tex.coarse(a, p[2], Texel::new(0.1).inv)
            + 0.05 * (zc + w.zmid) / w.fh;
        let keep = 1.0 - cov - frame;
        let cg = cov * glass;
        let fr = frame * 0.85;
        for c in 0..3 {
            alb[c] = alb[c] * keep + (cg * WINDOW_TINT[c] + fr);
        }
    }

    /// Car body: low-texture paint, dark bumper band, wheels on the side faces.
    fn paint(&self, s: &Surf) -> [f32; 3] {
        let (a, b) = self.face_coords(s);
        let (p, fp) = (s.p, s.fp.max(1e-3));
        let f = 1.0 + 0.05 * self.tex.noise(a, b, fp, Texel::new(0.01).inv);
        let base = self.color(s).map(|c| c * f);
        let mut wheel = 0.0f32;
        if s.ax == 1 && p[2] < 0.66 + fp {
            let zs = (p[2] - 0.33) * (p[2] - 0.33);
            let centres = self
                .frame
                .wheels
                .get(s.obj)
                .copied()
                .unwrap_or([f32::NAN; 2]);
            let cov = centres.map(|c| (0.33 - ((p[0] - c) * (p[0] - c) + zs).sqrt()) / fp);
            wheel = (cov[0].max(cov[1]) + 0.5).clamp(0.0, 1.0);
        }
        let dark = wheel.max(0.6 * ((0.4 - p[2]) / fp + 0.5).clamp(0.0, 1.0));
        base.map(|c| c * (1.0 - dark) + 0.06 * dark)
    }
}
