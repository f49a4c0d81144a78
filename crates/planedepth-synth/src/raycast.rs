//! Exact ray casting of the synthetic street: analytic ray-plane hits of the ground (road,
//! raised sidewalk/terrain, kerb faces) and the slab test of axis-aligned boxes on the grid
//! rectangles their projection covers, nearest box first.
//!
//! Rays are a row-major grid of records (dx, dy, dz, length) in world axes from one origin;
//! the hit parameter t is along (dx, dy, dz) (camera rays have camera z = 1, so t is depth).

/// Class ids of the ground (`scene.py`).
pub const SKY: u8 = 0;
/// Road surface between the kerbs.
pub const ROAD: u8 = 1;
/// Lane marking (set by shading on road pixels).
pub const LANE: u8 = 2;
/// Raised sidewalk.
pub const SIDEWALK: u8 = 3;
/// Vertical kerb face.
pub const KERB: u8 = 4;
/// Terrain behind the sidewalk.
pub const TERRAIN: u8 = 5;

/// Face code of a horizontal ground hit; box faces are 0..5 = lo x, hi x, lo y, hi y, lo z,
/// hi z (outward normals -x, +x, -y, +y, -z, +z), kerb faces use 2 and 3.
pub const GROUND_CODE: u8 = 6;

/// The street cross-section (`scene.Road`), in float32 as the cast uses it.
#[derive(Clone, Copy, Debug)]
pub struct Ground {
    /// Half width of the road between the kerbs (m).
    pub half_width: f32,
    /// Height of the kerb, sidewalk and terrain above the road (m).
    pub kerb_height: f32,
    /// Width of the sidewalk beyond the kerb (m).
    pub sidewalk_width: f32,
}

/// A box relative to the ray origin, prepared for the specialised slab test.
struct Slab {
    lo: [f32; 3],
    hi: [f32; 3],
    /// whether the origin is outside the slab of each axis (only those can be the entry)
    out: [bool; 3],
    near: [f32; 3],
    far: [f32; 3],
    /// face code of an entry through each axis' near plane
    code: [u8; 3],
}

impl Slab {
    fn new(lo: [f32; 3], hi: [f32; 3]) -> Self {
        let mut s = Slab {
            lo,
            hi,
            out: [false; 3],
            near: [0.0; 3],
            far: [0.0; 3],
            code: [0; 3],
        };
        for a in 0..3 {
            s.out[a] = lo[a] > 0.0 || hi[a] < 0.0;
            let below = lo[a] > 0.0; // the origin is below the slab: it enters through lo
            (s.near[a], s.far[a]) = if below {
                (lo[a], hi[a])
            } else {
                (hi[a], lo[a])
            };
            s.code[a] = 2 * a as u8 + u8::from(!below);
        }
        s
    }
}

/// 1 / d with exact zeros (|d| < 1e-12) nudged so the slab test never sees 0 * inf.
#[inline]
fn safe_inverse(d: f32) -> f32 {
    1.0 / if d.abs() < 1e-12 { 1e-12 } else { d }
}

/// Per-ray safe inverses of a ray grid (records of 4 floats).
pub fn inverses(rays: &[f32]) -> Vec<[f32; 3]> {
    rays.chunks_exact(4)
        .map(|r| [safe_inverse(r[0]), safe_inverse(r[1]), safe_inverse(r[2])])
        .collect()
}

/// Nearest ground hit (t, class id; t = inf and class 0 for none) of direction d from origin
/// o (above the kerbs). Road at Z = 0 for |Y| < half width, sidewalk (to half width +
/// sidewalk width) and terrain at Z = kerb height beyond, kerb faces at |Y| = half width.
#[inline]
pub fn ground_hit(d: [f32; 3], o: [f32; 3], g: &Ground) -> (f32, u8) {
    let [_, dy, dz] = d;
    if dz.is_nan() || dz >= 0.0 {
        return (f32::INFINITY, SKY);
    }
    let (rw, hk, oy, oz) = (g.half_width, g.kerb_height, o[1], o[2]);
    let inv_dz = 1.0 / dz;
    let mut t_road = inv_dz * -oz;
    if (t_road * dy + oy).abs() >= rw {
        t_road = f32::INFINITY;
    }
    let mut t_up = inv_dz * (hk - oz);
    let y_up = (t_up * dy + oy).abs();
    if y_up < rw {
        t_up = f32::INFINITY;
    }
    let mut t = t_road.min(t_up);
    let mut t_kerb = f32::NAN; // never equal to t
    if oy.abs() < rw {
        let face = if dy > 0.0 { rw } else { -rw } - oy;
        let tk = face / dy;
        let zk = tk * dz + oz;
        if zk >= 0.0 && zk <= hk && tk > 0.0 {
            t_kerb = tk;
            t = t.min(tk);
        }
    }
    if t < 0.0 || !t.is_finite() {
        return (f32::INFINITY, SKY);
    }
    let cls = if t == t_kerb {
        KERB
    } else if t == t_road {
        ROAD
    } else if y_up < rw + g.sidewalk_width {
        SIDEWALK
    } else {
        TERRAIN
    };
    (t, cls)
}

/// The boxes worth testing against a grid: rectangle (r0, r1, c0, c1) of grid rows/columns,
/// box index and a lower bound of the ray parameter of any of its hits (None: test in order).
pub struct Cull<'a> {
    /// (r0, r1, c0, c1) per tested box, within the grid
    pub rects: &'a [[usize; 4]],
    /// box index per rectangle
    pub ids: &'a [usize],
    /// lower bound of the hit parameter per rectangle
    pub bound: Option<&'a [f32]>,
}

/// The per-ray hit buffers of a grid.
pub struct Hits {
    /// ray parameter of the nearest hit (inf = none)
    pub t: Vec<f32>,
    /// box index of the hit, -1 = ground or nothing
    pub obj: Vec<i32>,
    /// face code of the hit (see `GROUND_CODE`; meaningful on box hits)
    pub code: Vec<u8>,
}

/// The slab test of every box of `cull` on its rectangle, nearest bound first (ties in the
/// given order); a box replaces the current hit of a ray only if strictly nearer, so ties go
/// to what was there before and to the box tested first. `lo`/`hi` are the boxes relative to
/// the origin, `inv` the safe inverses of the grid (`cols` rays a row).
///
/// Specialised test (exact): for a slab the origin lies outside of, the entry and exit
/// planes are known from the side it lies on (a ray going the other way gets entry > exit);
/// a slab the origin lies inside only bounds the exit; a box containing the origin is not
/// seen. The entry face is the outside slab with the largest entry (the first on ties).
pub fn cast_boxes(
    inv: &[[f32; 3]],
    cols: usize,
    lo: &[[f32; 3]],
    hi: &[[f32; 3]],
    cull: &Cull,
    hits: &mut Hits,
) {
    let mut order: Vec<usize> = (0..cull.ids.len()).collect();
    if let Some(b) = cull.bound {
        order.sort_by(|&i, &j| b[i].total_cmp(&b[j])); // stable
    }
    for k in order {
        let id = cull.ids[k];
        let s = Slab::new(lo[id], hi[id]);
        if !s.out.iter().any(|&o| o) {
            continue; // the origin is inside: it sees nothing of this box
        }
        let bound = cull.bound.map_or(f32::NEG_INFINITY, |b| b[k]);
        let [r0, r1, c0, c1] = cull.rects[k];
        for r in r0..r1 {
            let (a, b) = (r * cols + c0, r * cols + c1);
            let rows = inv[a..b]
                .iter()
                .zip(&mut hits.t[a..b])
                .zip(&mut hits.obj[a..b])
                .zip(&mut hits.code[a..b]);
            for (((iv, ts), ob), cd) in rows {
                if *ts < bound {
                    continue; // already hit something nearer than any point of the box
                }
                if let Some((tn, face)) = slab(&s, iv) {
                    if tn < *ts {
                        *ts = tn;
                        *ob = id as i32;
                        *cd = s.code[face];
                    }
                }
            }
        }
    }
}

/// Entry parameter and entry axis of a ray (safe inverse `iv`) through a box, if it hits.
#[inline]
fn slab(s: &Slab, iv: &[f32; 3]) -> Option<(f32, usize)> {
    let mut tn = f32::NEG_INFINITY;
    let mut tf = f32::INFINITY;
    let mut face = 0;
    for (a, &ia) in iv.iter().enumerate() {
        if s.out[a] {
            let te = ia * s.near[a];
            if te > tn {
                tn = te;
                face = a;
            }
            tf = tf.min(ia * s.far[a]);
        } else {
            tf = tf.min((ia * s.lo[a]).max(ia * s.hi[a]));
        }
    }
    (tn <= tf).then_some((tn, face))
}

/// Nearest hit of every ray of the grid (records dx, dy, dz, length; `cols` a row) from world
/// origin `o`: the ground, then the boxes of `cull` (`lo`/`hi` relative to `o`). Returns the
/// hits and the class ids (ground class, or `box_cls` of the box hit).
pub fn cast(
    rays: &[f32],
    cols: usize,
    o: [f32; 3],
    ground: &Ground,
    boxes: (&[[f32; 3]], &[[f32; 3]], &[u8]),
    cull: &Cull,
) -> (Hits, Vec<u8>) {
    let n = rays.len() / 4;
    let mut hits = Hits {
        t: Vec::with_capacity(n),
        obj: vec![-1; n],
        code: vec![GROUND_CODE; n],
    };
    let mut cls = Vec::with_capacity(n);
    for r in rays.chunks_exact(4) {
        let (t, c) = ground_hit([r[0], r[1], r[2]], o, ground);
        hits.t.push(t);
        cls.push(c);
    }
    let inv = inverses(rays);
    let (lo, hi, box_cls) = boxes;
    cast_boxes(&inv, cols, lo, hi, cull, &mut hits);
    for (c, &ob) in cls.iter_mut().zip(&hits.obj) {
        if ob >= 0 {
            *c = box_cls.get(ob as usize).copied().unwrap_or(0);
        }
    }
    (hits, cls)
}
