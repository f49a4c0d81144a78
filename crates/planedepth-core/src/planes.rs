//! The orthogonal plane set (paper Sec. 3.1, Eqs. planes, d_space, h_space) and its
//! per-pixel disparity maps as the official `DepthDecoder.forward` renders them.
//!
//! Plane order is the official one: `n_vertical` vertical planes (normal `(0,0,1)`), then
//! `n_ground` ground planes (normal `(0,1,0)`). The network's per-image residuals
//! `r ∈ (−0.5, 0.5)` are added to the plane *index*.
//!
//! Units: vertical planes are pixel disparities at the current input width `W`; ground
//! heights are configured in metres and used in net units (`h/5.4`). The official code
//! hard-codes `xz_min = 0.1852`, `xz_max = 0.3704` (= 1.00008 m and 2.00016 m): we use
//! exactly `h_min/5.4`, `h_max/5.4` (a 8e-5 relative difference, see docs/geometry.md).

use rayon::prelude::*;

use crate::camera::{KITTI_FX_NORM, KITTI_FY_NORM, NET_BASELINE, STEREO_SCALE_FACTOR};
use crate::rectify::CropGrid;
use crate::{Error, Result};

/// `gy` below which a ground plane is invalid (above or at the horizon); `gy` is clamped
/// to it (official `padding_mask = grid_y >= 1e-7`, `grid_y.clamp(min=1e-7)`).
pub const GROUND_GY_EPS: f64 = 1e-7;

/// The plane set: counts and ranges of paper Eqs. d_space and h_space (official
/// `DepthDecoder` constructor defaults `disp_levels=49, disp_min=2, disp_max=300,
/// xz_levels=14, xz_min/xz_max = 1 m/2 m, yz_levels=0`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlaneSet {
    /// Number of vertical (fronto-parallel) planes `N_v`.
    pub n_vertical: usize,
    /// Smallest vertical-plane disparity `d_min` (px at the current width).
    pub d_min: f64,
    /// Largest vertical-plane disparity `d_max` (px at the current width).
    pub d_max: f64,
    /// Number of ground planes `N_g`.
    pub n_ground: usize,
    /// Lowest camera height above the ground `h_min` (metres).
    pub h_min: f64,
    /// Highest camera height above the ground `h_max` (metres).
    pub h_max: f64,
    /// Side-wall planes (official `yz_levels`); only 0 is supported (the official default).
    pub n_side: usize,
}

impl Default for PlaneSet {
    fn default() -> Self {
        Self {
            n_vertical: 49,
            d_min: 2.0,
            d_max: 300.0,
            n_ground: 14,
            h_min: 1.0,
            h_max: 2.0,
            n_side: 0,
        }
    }
}

impl PlaneSet {
    /// Total number of planes `N = N_v + N_g` (+ side planes).
    pub fn n_planes(&self) -> usize {
        self.n_vertical + self.n_ground + self.n_side
    }

    /// Checks counts and ranges; errors name the offending field.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::InvalidArgument(format!("plane set: {m}")));
        if self.n_side != 0 {
            return bad("side-wall planes (n_side > 0) are not supported".into());
        }
        if self.n_vertical + self.n_ground == 0 {
            return bad("no planes".into());
        }
        if self.n_vertical > 0 && !(self.d_min > 0.0 && self.d_max > 0.0 && self.d_max.is_finite())
        {
            return bad(format!(
                "d_min={} and d_max={} must be positive",
                self.d_min, self.d_max
            ));
        }
        if self.n_ground > 0 && !(self.h_min > 0.0 && self.h_max > 0.0 && self.h_max.is_finite()) {
            return bad(format!(
                "h_min={} and h_max={} must be positive",
                self.h_min, self.h_max
            ));
        }
        Ok(())
    }

    /// Vertical-plane disparity, paper Eq. d_space:
    /// `d_k = d_max·(d_min/d_max)^((k + r_k)/(N_v − 1))` (px at the current width).
    pub fn vertical_disparity(&self, k: usize, r: f64) -> f64 {
        let denom = self.n_vertical.saturating_sub(1).max(1) as f64;
        self.d_max * (self.d_min / self.d_max).powf((k as f64 + r) / denom)
    }

    /// Ground-plane camera height in metres, paper Eq. h_space:
    /// `h_j = h_min + (j + r_j)/(N_g − 1)·(h_max − h_min)`.
    pub fn ground_height_m(&self, j: usize, r: f64) -> f64 {
        let denom = self.n_ground.saturating_sub(1).max(1) as f64;
        self.h_min + (j as f64 + r) / denom * (self.h_max - self.h_min)
    }

    /// The ground height in net units (`h_m/5.4`, official `xz` distances).
    pub fn ground_height_net(&self, j: usize, r: f64) -> f64 {
        self.ground_height_m(j, r) / STEREO_SCALE_FACTOR
    }

    /// All `N_v` vertical disparities for a residual vector (`residual` = all `N` planes'
    /// offsets, or empty for zeros).
    pub fn vertical_disparities(&self, residual: &[f32]) -> Result<Vec<f64>> {
        self.check_residual(residual)?;
        Ok((0..self.n_vertical)
            .map(|k| self.vertical_disparity(k, res_at(residual, k)))
            .collect())
    }

    /// All `N_g` ground heights in metres (`residual` as in [`Self::vertical_disparities`]).
    pub fn ground_heights_m(&self, residual: &[f32]) -> Result<Vec<f64>> {
        self.check_residual(residual)?;
        Ok((0..self.n_ground)
            .map(|j| self.ground_height_m(j, res_at(residual, self.n_vertical + j)))
            .collect())
    }

    /// Errors unless `residual` is empty or has `N` finite values.
    pub fn check_residual(&self, residual: &[f32]) -> Result<()> {
        if !residual.is_empty() && residual.len() != self.n_planes() {
            return Err(Error::Shape(format!(
                "residual has {} values, the plane set has {} planes",
                residual.len(),
                self.n_planes()
            )));
        }
        if residual.iter().any(|v| !v.is_finite()) {
            return Err(Error::InvalidValue {
                what: "residual".into(),
                msg: "non-finite value".into(),
            });
        }
        Ok(())
    }
}

fn res_at(residual: &[f32], i: usize) -> f64 {
    residual.get(i).copied().unwrap_or(0.0) as f64
}

/// Ground-plane disparity of a pixel at original normalised row `gy` (official
/// `DepthDecoder`): net depth `Z = fs·h·1.92/(gy/2)` with `gy` clamped to `1e-7`, disparity
/// `0.1·0.58·W/Z`. `h_net` is the camera height in net units.
pub fn ground_disparity(h_net: f64, gy: f64, fs: f64, width: usize) -> f64 {
    let gy = gy.max(GROUND_GY_EPS);
    let z = fs * h_net * KITTI_FY_NORM / (gy / 2.0);
    NET_BASELINE * KITTI_FX_NORM * width as f64 / z
}

/// Horizon mask of a ground plane at original row `gy`: 1 strictly below the original
/// principal row (`gy ≥ 1e-7`), else 0 (official `padding_mask`).
pub fn ground_mask(gy: f64) -> f32 {
    if gy >= GROUND_GY_EPS {
        1.0
    } else {
        0.0
    }
}

/// Per-pixel plane disparities and validity masks, `[plane][row][col]` contiguous `f32`
/// (official `disp_layered` and `padding_mask`).
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneMaps {
    /// Number of planes `N`.
    pub n_planes: usize,
    /// Input height `H`.
    pub height: usize,
    /// Input width `W`.
    pub width: usize,
    /// Plane disparity in px at width `W`, `N·H·W` values.
    pub disp: Vec<f32>,
    /// 1 where the plane is valid, 0 where masked (ground planes at/above the horizon).
    pub mask: Vec<f32>,
}

impl PlaneMaps {
    /// The slice of plane `i`, row `r` in a `[N][H][W]` buffer laid out like these maps.
    pub fn row_range(&self, i: usize, r: usize) -> std::ops::Range<usize> {
        let start = (i * self.height + r) * self.width;
        start..start + self.width
    }

    /// Number of values of one `[N][H][W]` tensor of this shape.
    pub fn len(&self) -> usize {
        self.n_planes * self.height * self.width
    }

    /// True when the maps hold no pixels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Plane disparities and masks that are constant along each row, `[plane][row]` (every
/// plane of an affine crop grid is: vertical planes are constant, ground planes depend on
/// the original row only). [`PlaneRows::to_maps`] expands them to [`PlaneMaps`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneRows {
    /// Number of planes `N`.
    pub n_planes: usize,
    /// Input height `H`.
    pub height: usize,
    /// Input width `W`.
    pub width: usize,
    /// Plane disparity in px at width `W`, `N·H` values.
    pub disp: Vec<f32>,
    /// 1 where the plane is valid, 0 where masked, `N·H` values.
    pub mask: Vec<f32>,
}

impl PlaneRows {
    /// Expands to full `[N][H][W]` maps.
    pub fn to_maps(&self) -> PlaneMaps {
        let w = self.width;
        let expand = |v: &[f32]| -> Vec<f32> {
            let mut out = vec![0f32; v.len() * w];
            if w > 0 {
                out.par_chunks_mut(w)
                    .zip(v.par_iter())
                    .for_each(|(row, &x)| row.fill(x));
            }
            out
        };
        PlaneMaps {
            n_planes: self.n_planes,
            height: self.height,
            width: w,
            disp: expand(&self.disp),
            mask: expand(&self.mask),
        }
    }
}

/// The per-row planes of [`plane_maps`] (same values, `[N][H]`); see [`PlaneRows`].
pub fn plane_rows(set: &PlaneSet, residual: &[f32], grid: &CropGrid) -> Result<PlaneRows> {
    set.validate()?;
    set.check_residual(residual)?;
    let (w, h) = (grid.width, grid.height);
    if w == 0 || h == 0 {
        return Err(Error::InvalidArgument(format!(
            "input size {w}x{h} is empty"
        )));
    }
    let fs = grid.fs();
    if !(fs.is_finite() && fs > 0.0) {
        return Err(Error::InvalidArgument(format!(
            "crop scale fs = {fs} must be positive (grid x must increase)"
        )));
    }
    let n = set.n_planes();
    let mut disp = vec![0f32; n * h];
    let mut mask = vec![1f32; n * h];
    for i in 0..n {
        for r in 0..h {
            if i < set.n_vertical {
                disp[i * h + r] = set.vertical_disparity(i, res_at(residual, i)) as f32;
            } else {
                let h_net = set.ground_height_net(i - set.n_vertical, res_at(residual, i));
                let gy = grid.gy(r);
                disp[i * h + r] = ground_disparity(h_net, gy, fs, w) as f32;
                mask[i * h + r] = ground_mask(gy);
            }
        }
    }
    Ok(PlaneRows {
        n_planes: n,
        height: h,
        width: w,
        disp,
        mask,
    })
}

/// Renders the plane set for one image exactly as the official `DepthDecoder.forward`:
/// vertical planes constant `d_k` (Eq. d_space), ground planes `d_j(gy)` from
/// [`ground_disparity`] with `fs` and the per-row `gy` of `grid`, masks from [`ground_mask`].
/// `residual` holds the network's `N` per-image offsets (empty = zeros). The width used
/// for disparities is `grid.width`. (For the composition alone, [`plane_rows`] with
/// [`crate::mixture::compose_official_rows`] avoids the two `[N][H][W]` buffers.)
pub fn plane_maps(set: &PlaneSet, residual: &[f32], grid: &CropGrid) -> Result<PlaneMaps> {
    Ok(plane_rows(set, residual, grid)?.to_maps())
}
