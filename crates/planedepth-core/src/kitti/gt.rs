//! Ground-truth depth maps for the Eigen split, exactly as monodepth2's
//! `generate_depth_map(calib_dir, velo_filename, cam, vel_depth=True)` builds them (used by
//! PlaneDepth's `splits/eigen_raw/export_gt_depth.py`), plus the improved (annotated) 16-bit
//! PNG ground truth (`splits/eigen_improved/prepare_groundtruth.py`).

use super::calib::Calib;
use super::split::Side;
use crate::{Error, Result};

/// A dense depth map in metres, row-major `[row][col]`; 0 = no measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `width * height` depths.
    pub data: Vec<f32>,
}

/// The velodyne → image projection of one camera: `P_velo2im = P_rect_0c · R_rect_00 ·
/// [R|T]` (3×4) and the rectified image size `S_rect_0c`.
#[derive(Debug, Clone, PartialEq)]
pub struct VeloProjection {
    /// The 3×4 projection matrix, row-major.
    pub p: [[f64; 4]; 3],
    /// Image width from `S_rect_0c` (truncated to an integer, as `astype(np.int32)`).
    pub width: usize,
    /// Image height from `S_rect_0c`.
    pub height: usize,
}

/// Largest accepted `S_rect` side, so a corrupt calibration cannot request a huge buffer
/// (docs/limits.md).
pub const MAX_SIDE: usize = 16_384;
/// Largest accepted `S_rect` area in pixels (2^26: a 256 MiB `f32` depth map).
pub const MAX_PIXELS: usize = 1 << 26;

/// The image size `(width, height)` stored under `key` (`S_rect_0c`) of a
/// `calib_cam_to_cam.txt`, truncated to integers as `astype(np.int32)`: each side must be in
/// `[1, MAX_SIDE]` and the area at most [`MAX_PIXELS`]; an error names the file and the key.
pub fn rect_size(cam_to_cam: &Calib, key: &str) -> Result<(usize, usize)> {
    let s = cam_to_cam.numbers(key, 2)?;
    let bad = |msg: String| Error::Parse {
        what: cam_to_cam.what.clone(),
        msg: format!("`{key}` {msg}"),
    };
    let side = |v: f64| -> Result<usize> {
        if (1.0..=MAX_SIDE as f64).contains(&v) {
            Ok(v as usize)
        } else {
            Err(bad(format!("image size {v} is not in [1, {MAX_SIDE}]")))
        }
    };
    let (w, h) = (side(s[0])?, side(s[1])?);
    if w * h > MAX_PIXELS {
        return Err(bad(format!(
            "image size {w}x{h} is over the limit of {MAX_PIXELS} pixels"
        )));
    }
    Ok((w, h))
}

fn matmul(a: &[[f64; 4]], b: &[[f64; 4]; 4]) -> Vec<[f64; 4]> {
    a.iter()
        .map(|row| {
            let mut out = [0.0; 4];
            for (j, o) in out.iter_mut().enumerate() {
                *o = (0..4).fold(0.0, |s, k| s + row[k] * b[k][j]);
            }
            out
        })
        .collect()
}

impl VeloProjection {
    /// Builds the projection of `side`'s camera from the two calibration files: keys `R`
    /// (9) and `T` (3) of `calib_velo_to_cam.txt`; `R_rect_00` (9), `P_rect_0c` (12) and
    /// `S_rect_0c` (2) of `calib_cam_to_cam.txt` (c = 2 for `l`, 3 for `r`). A missing key is
    /// an error naming the file and the key.
    pub fn from_calib(cam_to_cam: &Calib, velo_to_cam: &Calib, side: Side) -> Result<Self> {
        let c = side.camera();
        let r = velo_to_cam.numbers("R", 9)?;
        let t = velo_to_cam.numbers("T", 3)?;
        let r_rect = cam_to_cam.numbers("R_rect_00", 9)?;
        let p_rect = cam_to_cam.numbers(&format!("P_rect_0{c}"), 12)?;
        let (width, height) = rect_size(cam_to_cam, &format!("S_rect_0{c}"))?;
        let mut velo2cam = [[0.0; 4]; 4];
        let mut cam2rect = [[0.0; 4]; 4];
        for i in 0..3 {
            for j in 0..3 {
                velo2cam[i][j] = r[3 * i + j];
                cam2rect[i][j] = r_rect[3 * i + j];
            }
            velo2cam[i][3] = t[i];
        }
        velo2cam[3][3] = 1.0;
        cam2rect[3][3] = 1.0;
        let p: Vec<[f64; 4]> = (0..3)
            .map(|i| {
                [
                    p_rect[4 * i],
                    p_rect[4 * i + 1],
                    p_rect[4 * i + 2],
                    p_rect[4 * i + 3],
                ]
            })
            .collect();
        let pr = matmul(&p, &cam2rect);
        let m = matmul(&pr, &velo2cam);
        Ok(VeloProjection {
            p: [m[0], m[1], m[2]],
            width,
            height,
        })
    }
}

/// `np.round` (round half to even) for `f64`. For |v| < 2^51, adding and subtracting
/// 1.5·2^52 rounds to an integer in the default ties-to-even mode (exact, no libm call);
/// larger values are already integers, NaN and ±inf pass through.
#[inline]
fn round_half_even(v: f64) -> f64 {
    if v.abs() < 2_251_799_813_685_248.0 {
        (v + ROUND_MAGIC) - ROUND_MAGIC
    } else {
        v
    }
}

/// 1.5·2^52: adding it to |v| < 2^51 leaves `round(v)` (ties to even) as an integer.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;

/// Projects velodyne points into a depth map with monodepth2's `generate_depth_map`
/// semantics (`vel_depth=True`): points with x < 0 are dropped; `(u, v) = (X/Z, Y/Z)` of
/// `P_velo2im · [x y z 1]`; the pixel is `round(u) − 1, round(v) − 1` (`np.round`: half to
/// even); only `0 ≤ u < W`, `0 ≤ v < H` are kept; the depth is the forward distance `x`;
/// where several points hit one pixel the smallest depth wins; negative depths become 0.
pub fn velodyne_depth_map(proj: &VeloProjection, points: &[[f32; 4]]) -> DepthMap {
    let mut data = Vec::new();
    velodyne_depth_map_into(proj, points.iter().copied(), &mut data);
    DepthMap {
        width: proj.width,
        height: proj.height,
        data,
    }
}

/// [`velodyne_depth_map`] over any point iterator, into a caller-owned `width·height`
/// buffer (overwritten), so batch exporters can reuse one allocation per thread.
pub fn velodyne_depth_map_into(
    proj: &VeloProjection,
    points: impl IntoIterator<Item = [f32; 4]>,
    data: &mut Vec<f32>,
) {
    velodyne_depth_map_with(proj, points, &mut VeloScratch::default(), data);
}

/// Per-thread scratch of the velodyne projection: the points in front of the sensor and
/// the pixel index and depth of those that land in the image, reused across frames.
#[derive(Debug, Default)]
pub struct VeloScratch {
    front: Vec<[f32; 3]>,
    hits: Vec<(u32, f32)>,
    n_hits: usize,
}

impl VeloScratch {
    /// The `(pixel index, depth x)` of the points that the last projection with this
    /// scratch put inside the image (row-major index, possibly repeated, in point order).
    pub fn hits(&self) -> &[(u32, f32)] {
        &self.hits[..self.n_hits]
    }

    /// The pixel indices of [`VeloScratch::hits`].
    pub fn touched(&self) -> impl Iterator<Item = usize> + '_ {
        self.hits().iter().map(|&(i, _)| i as usize)
    }

    /// Forgets the last projection's hits ([`VeloScratch::hits`] becomes empty).
    pub fn forget_hits(&mut self) {
        self.n_hits = 0;
    }
}

/// The pixels that `points` land on, before the per-pixel minimum: projects them with
/// monodepth2's rule (see [`velodyne_depth_map`]) and returns the `(pixel index, x)` of
/// those inside the image, in point order (also kept as [`VeloScratch::hits`]).
pub fn velodyne_hits<'s>(
    proj: &VeloProjection,
    points: impl IntoIterator<Item = [f32; 4]>,
    scratch: &'s mut VeloScratch,
) -> &'s [(u32, f32)] {
    scratch.n_hits = project_hits(proj, points, scratch);
    scratch.hits()
}

/// Passes 0 and 1 of [`velodyne_depth_map_with`]: leaves the `(pixel, x)` of the points that
/// land in the image in `scratch.hits[..n]` and returns `n`.
fn project_hits(
    proj: &VeloProjection,
    points: impl IntoIterator<Item = [f32; 4]>,
    scratch: &mut VeloScratch,
) -> usize {
    let w = proj.width;
    let m = &proj.p;
    let (wf, hf) = (w as f64, proj.height as f64);
    // Pass 0: keep the points in front (x >= 0, false for NaN) without branching, so only
    // those pay for the two divisions.
    let front = &mut scratch.front;
    let mut nf = 0usize;
    for pt in points {
        let p3 = [pt[0], pt[1], pt[2]];
        match front.get_mut(nf) {
            Some(slot) => *slot = p3,
            None => front.push(p3),
        }
        nf += usize::from(pt[0] >= 0.0);
    }
    let hits = &mut scratch.hits;
    if hits.len() < nf {
        hits.resize(nf, (0, 0.0));
    }
    // Pass 1 in blocks: the projection of a block is straight-line code (no dependence on
    // the compaction, so it can use SIMD), then the block is compacted.
    const BLOCK: usize = 32;
    let mut k = 0usize;
    for chunk in front[..nf].chunks(BLOCK) {
        let (mut idx, mut keep) = ([0u32; BLOCK], [false; BLOCK]);
        for ((pt, i), kp) in chunk.iter().zip(&mut idx).zip(&mut keep) {
            let v = [pt[0] as f64, pt[1] as f64, pt[2] as f64, 1.0];
            let row = |i: usize| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2] + m[i][3] * v[3];
            let z = row(2);
            let (a, b) = (row(0) / z, row(1) / z);
            let u = round_half_even(a) - 1.0;
            let vv = round_half_even(b) - 1.0;
            // `contains` is false for NaN (e.g. z = 0).
            *kp = (0.0..wf).contains(&u) & (0.0..hf).contains(&vv);
            // The integer pixel without float-to-int casts (whose saturation is costly):
            // for |a| < 2^51 the low 32 bits of `a + 1.5·2^52` are `round(a)` (two's
            // complement). That is exact whenever `keep` holds (w, h ≤ 65535, so the index
            // fits in u32); any other value is harmless, since it is overwritten.
            let int = |v: f64| ((v + ROUND_MAGIC).to_bits() as u32).wrapping_sub(1);
            *i = int(b).wrapping_mul(w as u32).wrapping_add(int(a));
        }
        for ((pt, &i), &kp) in chunk.iter().zip(&idx).zip(&keep) {
            hits[k] = (i, pt[0]);
            k += usize::from(kp);
        }
    }
    k
}

/// `min` scatter of the hits into `map` (pass 2).
fn scatter_min(hits: &[(u32, f32)], map: &mut [f32]) {
    for &(idx, x) in hits {
        if let Some(d) = map.get_mut(idx as usize) {
            if x < *d {
                *d = x;
            }
        }
    }
}

/// The output value of a pixel's minimum: 0 where nothing landed (`+inf`) or the depth is
/// negative (monodepth2's `depth[depth < 0] = 0`).
#[inline]
fn finish(d: f32) -> f32 {
    let keep = (d != f32::INFINITY) & (d >= 0.0);
    if keep {
        d
    } else {
        0.0
    }
}

/// [`velodyne_depth_map_into`] with caller-owned scratch (same result, bit for bit).
///
/// Passes without data-dependent branches (random point order would make branches
/// mispredict), each compacting into `scratch` by advancing its write position only for the
/// points kept: (0) the points with `x ≥ 0`; (1) their `(pixel, x)` where the pixel is inside
/// the image; (2) the scatter of those into the map with a `min`.
pub fn velodyne_depth_map_with(
    proj: &VeloProjection,
    points: impl IntoIterator<Item = [f32; 4]>,
    scratch: &mut VeloScratch,
    data: &mut Vec<f32>,
) {
    data.clear();
    data.resize(proj.width * proj.height, f32::INFINITY);
    scatter_min(velodyne_hits(proj, points, scratch), data);
    for d in data.iter_mut() {
        *d = finish(*d);
    }
}

/// Converts a decoded 16-bit KITTI depth PNG (`proj_depth/groundtruth/image_0c/*.png`) to
/// metres: `depth = value / scale`, 0 = invalid. KITTI's devkit uses `scale = 256`;
/// PlaneDepth's `prepare_groundtruth.py` divides by 255.
pub fn improved_depth(values: &[u16], width: usize, height: usize, scale: f32) -> Result<DepthMap> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(Error::InvalidArgument(format!(
            "PNG depth scale must be positive, got {scale}"
        )));
    }
    if width.checked_mul(height) != Some(values.len()) {
        return Err(Error::Shape(format!(
            "{} PNG values for a {width}x{height} image",
            values.len()
        )));
    }
    Ok(DepthMap {
        width,
        height,
        data: values.iter().map(|&v| v as f32 / scale).collect(),
    })
}
