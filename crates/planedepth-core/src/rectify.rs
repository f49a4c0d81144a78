//! Orthogonality-preserved resize-crop augmentation (paper Sec. 3.2, supplement Sec. A.1):
//! the crop grid (NPE input), its scale `f_s` and centre `(gx0, gy0)`, the matrix `R_C`,
//! and the rectification of planes and poses.
//!
//! Coordinates follow the official code: the grid holds, for every pixel of the network
//! input, its normalised position `g ∈ [-1, 1]²` in the *original* full image
//! (`torch.linspace(-1, 1)`, i.e. `align_corners=True`). The crop quantities are
//! `fs = (gx[W-1] − gx[0])/2`, `gx0 = (gx[W-1] + gx[0])/2`, `gy0 = (gy[H-1] + gy[0])/2`
//! (official `trainer.predict_poses` and `DepthDecoder.forward`).

use nalgebra::{Matrix3, Vector3};

use crate::camera::{Intrinsics, KITTI_FX_NORM, KITTI_FY_NORM};
use crate::{Error, Result};

/// The affine crop grid of a `width × height` network input: pixel `(col, row)` sits at
/// normalised original coordinates `gx = linspace(gx_first, gx_last, W)[col]`,
/// `gy = linspace(gy_first, gy_last, H)[row]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CropGrid {
    /// Network input width `W`.
    pub width: usize,
    /// Network input height `H`.
    pub height: usize,
    /// `gx` of column 0.
    pub gx_first: f64,
    /// `gx` of column `W-1`.
    pub gx_last: f64,
    /// `gy` of row 0.
    pub gy_first: f64,
    /// `gy` of row `H-1`.
    pub gy_last: f64,
}

fn linspace_at(first: f64, last: f64, n: usize, i: usize) -> f64 {
    if n <= 1 {
        return first;
    }
    first + (last - first) * i as f64 / (n - 1) as f64
}

impl CropGrid {
    /// The whole image (evaluation / `--no_crop`): `linspace(-1, 1)` on both axes, `fs = 1`.
    pub fn full(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            gx_first: -1.0,
            gx_last: 1.0,
            gy_first: -1.0,
            gy_last: 1.0,
        }
    }

    /// A crop covering the fraction `fs` of the original width *and* height, centred at
    /// `(gx0, gy0)` (the `planedepth planes --crop-*` flags). `fs ∈ (0, 1]` is not required:
    /// any positive, finite value is accepted (a crop may extend past the image).
    pub fn from_crop(width: usize, height: usize, fs: f64, gx0: f64, gy0: f64) -> Result<Self> {
        if !(fs.is_finite() && fs > 0.0 && gx0.is_finite() && gy0.is_finite()) {
            return Err(Error::InvalidArgument(format!(
                "crop needs a positive finite scale and a finite centre, got fs={fs} gx={gx0} gy={gy0}"
            )));
        }
        if width == 0 || height == 0 {
            return Err(Error::InvalidArgument(format!(
                "crop grid of size {width}x{height} is empty"
            )));
        }
        Ok(Self {
            width,
            height,
            gx_first: gx0 - fs,
            gx_last: gx0 + fs,
            gy_first: gy0 - fs,
            gy_last: gy0 + fs,
        })
    }

    /// The official `RandomResizeCrop` grid: the full image resized to `resized_w × resized_h`
    /// has grid `linspace(-1, 1)`; the crop is the window of `width × height` pixels whose
    /// top-left pixel is `(x0, y0)` in the resized image.
    pub fn resize_crop(
        resized_w: usize,
        resized_h: usize,
        x0: usize,
        y0: usize,
        width: usize,
        height: usize,
    ) -> Result<Self> {
        if width == 0 || height == 0 || x0 + width > resized_w || y0 + height > resized_h {
            return Err(Error::InvalidArgument(format!(
                "crop {width}x{height} at ({x0}, {y0}) does not fit in {resized_w}x{resized_h}"
            )));
        }
        Ok(Self {
            width,
            height,
            gx_first: linspace_at(-1.0, 1.0, resized_w, x0),
            gx_last: linspace_at(-1.0, 1.0, resized_w, x0 + width - 1),
            gy_first: linspace_at(-1.0, 1.0, resized_h, y0),
            gy_last: linspace_at(-1.0, 1.0, resized_h, y0 + height - 1),
        })
    }

    /// Reads the crop from a `[2][H][W]` grid buffer (the ONNX `grid` input), the way the
    /// official code does: from its corner values. Errors on a wrong length or non-finite
    /// corners.
    pub fn from_grid(grid: &[f32], width: usize, height: usize) -> Result<Self> {
        let hw = width * height;
        if hw == 0 || grid.len() != 2 * hw {
            return Err(Error::Shape(format!(
                "grid has {} values, expected 2x{height}x{width} = {}",
                grid.len(),
                2 * hw
            )));
        }
        let c = Self {
            width,
            height,
            gx_first: grid[0] as f64,
            gx_last: grid[width - 1] as f64,
            gy_first: grid[hw] as f64,
            gy_last: grid[hw + (height - 1) * width] as f64,
        };
        if ![c.gx_first, c.gx_last, c.gy_first, c.gy_last]
            .iter()
            .all(|v| v.is_finite())
        {
            return Err(Error::InvalidValue {
                what: "grid".into(),
                msg: "non-finite corner values".into(),
            });
        }
        Ok(c)
    }

    /// Crop scale `f_s = (gx[W-1] − gx[0])/2`: the fraction of the original width covered
    /// (official `fs`; 1 at test time).
    pub fn fs(&self) -> f64 {
        (self.gx_last - self.gx_first) / 2.0
    }

    /// Crop centre, x: `(gx[W-1] + gx[0])/2` (official `gx0`).
    pub fn gx0(&self) -> f64 {
        (self.gx_last + self.gx_first) / 2.0
    }

    /// Crop centre, y: `(gy[H-1] + gy[0])/2` (official `gy0`).
    pub fn gy0(&self) -> f64 {
        (self.gy_last + self.gy_first) / 2.0
    }

    /// Normalised original column of input column `col`.
    pub fn gx(&self, col: usize) -> f64 {
        linspace_at(self.gx_first, self.gx_last, self.width, col)
    }

    /// Normalised original row of input row `row` (`gy/2 = (y − c_y)/H_orig`).
    pub fn gy(&self, row: usize) -> f64 {
        linspace_at(self.gy_first, self.gy_last, self.height, row)
    }

    /// The `[2][H][W]` grid buffer (channel 0 = x, channel 1 = y): the ONNX model's `grid`
    /// input and the official `inputs["grid"]`.
    pub fn grid(&self) -> Vec<f32> {
        let (w, h) = (self.width, self.height);
        let mut out = vec![0f32; 2 * w * h];
        let (xs, ys) = out.split_at_mut(w * h);
        for r in 0..h {
            let gy = self.gy(r) as f32;
            for c in 0..w {
                xs[r * w + c] = self.gx(c) as f32;
                ys[r * w + c] = gy;
            }
        }
        out
    }

    /// The grid of the horizontally flipped input (official flip branch: x negated, then
    /// the W axis flipped).
    pub fn flipped(&self) -> Self {
        Self {
            gx_first: -self.gx_last,
            gx_last: -self.gx_first,
            ..*self
        }
    }

    /// `R_C` for KITTI's normalised intrinsics, exactly as the official code builds it:
    /// the identity with its third column replaced by `(−gx0/(2·0.58), −gy0/(2·1.92), fs)`.
    pub fn rc(&self) -> Matrix3<f64> {
        rc_normalised(
            self.fs(),
            self.gx0(),
            self.gy0(),
            KITTI_FX_NORM,
            KITTI_FY_NORM,
        )
    }
}

/// `R_C` of paper Eq. Rc / supplement Eq. sm_eq:rc with normalised inputs: crop scale `fs`,
/// centre `(gx0, gy0)` in `[-1, 1]` original coordinates, focal lengths as fractions of the
/// original size (`fx_norm = fx/W_orig`). Since `p_x − c_x = (gx0/2)·W_orig`, the entry
/// `(c_x − p_x)/f_x` equals `−gx0/(2·fx_norm)`.
pub fn rc_normalised(fs: f64, gx0: f64, gy0: f64, fx_norm: f64, fy_norm: f64) -> Matrix3<f64> {
    Matrix3::new(
        1.0,
        0.0,
        -gx0 / (2.0 * fx_norm),
        0.0,
        1.0,
        -gy0 / (2.0 * fy_norm),
        0.0,
        0.0,
        fs,
    )
}

/// `R_C` of paper Eq. Rc in pixels: `[[1, 0, (c_x − p_x)/f_x], [0, 1, (c_y − p_y)/f_y],
/// [0, 0, f_s]]` for a crop of scale `fs` centred at original pixel `(px, py)`.
pub fn rc_pixels(k: &Intrinsics, fs: f64, px: f64, py: f64) -> Matrix3<f64> {
    Matrix3::new(
        1.0,
        0.0,
        (k.cx - px) / k.fx,
        0.0,
        1.0,
        (k.cy - py) / k.fy,
        0.0,
        0.0,
        fs,
    )
}

/// Rectified plane (paper Eq. ground_planes_rc): `ñ = R_C^{-T}n/‖R_C^{-T}n‖`,
/// `δ̃ = δ/‖R_C^{-T}n‖`. Errors when `R_C` is singular (`fs = 0`) or `n = 0`.
pub fn rectify_plane(
    rc: &Matrix3<f64>,
    n: &Vector3<f64>,
    delta: f64,
) -> Result<(Vector3<f64>, f64)> {
    let inv = rc
        .try_inverse()
        .ok_or_else(|| Error::InvalidArgument("R_C is singular (fs = 0?)".into()))?;
    let m = inv.transpose() * n;
    let norm = m.norm();
    if !(norm.is_finite() && norm > 0.0) {
        return Err(Error::InvalidArgument("plane normal is zero".into()));
    }
    Ok((m / norm, delta / norm))
}

/// Rectified pose (paper Eq. dn_Dn_Rn_tn): `R̃ = R_C·R·R_C^{-1}`, `t̃ = R_C·t`. The official
/// code leaves `t̃ = 0` with a pose network (it fills `Rt_Rc` from zeros); this function
/// applies the paper's `t̃ = R_C·t`.
pub fn rectify_pose(
    rc: &Matrix3<f64>,
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
) -> Result<(Matrix3<f64>, Vector3<f64>)> {
    let inv = rc
        .try_inverse()
        .ok_or_else(|| Error::InvalidArgument("R_C is singular (fs = 0?)".into()))?;
    Ok((rc * r * inv, rc * t))
}

/// The rectified ground normal in the official closed form (supplement Eq. sm_eq:normals_rc
/// with `(p_y − c_y)/(f_y·f_s) = gy0/(2·1.92·fs)`): `(0, 1, b)/√(1+b²)`, `b = gy0/(2·fy_norm·fs)`,
/// together with the factor `1/√(1+b²)` that scales ground distances.
pub fn rectified_ground_normal(fs: f64, gy0: f64, fy_norm: f64) -> (Vector3<f64>, f64) {
    let b = gy0 / (2.0 * fy_norm * fs);
    let s = 1.0 / (1.0 + b * b).sqrt();
    (Vector3::new(0.0, s, b * s), s)
}
