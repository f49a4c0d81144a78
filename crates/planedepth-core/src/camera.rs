//! Camera model: KITTI normalised intrinsics, explicit pinhole intrinsics and the stereo
//! disparity ↔ depth conversions.
//!
//! The official code (like monodepth2) hard-codes the normalised KITTI intrinsics
//! `K = [[0.58, 0, 0.5], [0, 1.92, 0.5], [0, 0, 1]]`, scaled by the network input size
//! `(W, H)`: the principal point sits exactly at the image centre. Disparities are pixels at
//! the *current* width `W`; the network's "net" depth is `0.1·0.58·W/d` (a nominal baseline of
//! 0.1) and metric depth is `5.4·net` (`STEREO_SCALE_FACTOR`), i.e. `0.54·0.58·W/d` metres.

use nalgebra::Matrix3;

use crate::{Error, Result};

/// KITTI stereo baseline in metres (official `STEREO_SCALE_FACTOR = 5.4 = 0.54/0.1`).
pub const KITTI_BASELINE_M: f64 = 0.54;
/// Horizontal focal length as a fraction of the image width (official `K[0,0] = 0.58`).
pub const KITTI_FX_NORM: f64 = 0.58;
/// Vertical focal length as a fraction of the image height (official `K[1,1] = 1.92`).
pub const KITTI_FY_NORM: f64 = 1.92;
/// The nominal baseline of the network's "net" units (official `stereo_T_r` has `t_x = 0.1`).
pub const NET_BASELINE: f64 = 0.1;
/// Metres per net depth unit: `KITTI_BASELINE_M / NET_BASELINE` = 5.4 (official
/// `STEREO_SCALE_FACTOR`).
pub const STEREO_SCALE_FACTOR: f64 = KITTI_BASELINE_M / NET_BASELINE;

/// Pinhole intrinsics in pixels: `K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Intrinsics {
    /// Horizontal focal length (px).
    pub fx: f64,
    /// Vertical focal length (px).
    pub fy: f64,
    /// Principal point, column (px).
    pub cx: f64,
    /// Principal point, row (px).
    pub cy: f64,
}

impl Intrinsics {
    /// Explicit intrinsics for any camera; focal lengths must be positive and all values finite.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64) -> Result<Self> {
        let ok = [fx, fy, cx, cy].iter().all(|v| v.is_finite()) && fx > 0.0 && fy > 0.0;
        if !ok {
            return Err(Error::InvalidArgument(format!(
                "intrinsics need finite values and positive focal lengths, got fx={fx} fy={fy} cx={cx} cy={cy}"
            )));
        }
        Ok(Self { fx, fy, cx, cy })
    }

    /// The official KITTI intrinsics for a `width × height` input: `fx = 0.58·W`,
    /// `fy = 1.92·H`, `cx = 0.5·W`, `cy = 0.5·H` (monodepth2 `KITTIDataset.K` scaled by `(W, H)`).
    pub fn kitti(width: usize, height: usize) -> Self {
        let (w, h) = (width as f64, height as f64);
        Self {
            fx: KITTI_FX_NORM * w,
            fy: KITTI_FY_NORM * h,
            cx: 0.5 * w,
            cy: 0.5 * h,
        }
    }

    /// The 3×3 matrix `K`.
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// The closed-form inverse `K⁻¹`.
    pub fn inverse(&self) -> Matrix3<f64> {
        Matrix3::new(
            1.0 / self.fx,
            0.0,
            -self.cx / self.fx,
            0.0,
            1.0 / self.fy,
            -self.cy / self.fy,
            0.0,
            0.0,
            1.0,
        )
    }

    /// Intrinsics of the same camera after resizing the image by `(sx, sy)`.
    pub fn scaled(&self, sx: f64, sy: f64) -> Self {
        Self {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: self.cx * sx,
            cy: self.cy * sy,
        }
    }
}

/// A rectified stereo pair: intrinsics plus baseline; `depth = B·fx/d` (paper Eq. d_space,
/// `δ = B·f_x/d`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoCamera {
    /// Intrinsics of the (left) camera at the resolution disparities are measured in.
    pub intrinsics: Intrinsics,
    /// Baseline in metres.
    pub baseline_m: f64,
}

impl StereoCamera {
    /// The KITTI rig at `width × height` (baseline 0.54 m, official intrinsics).
    pub fn kitti(width: usize, height: usize) -> Self {
        Self {
            intrinsics: Intrinsics::kitti(width, height),
            baseline_m: KITTI_BASELINE_M,
        }
    }

    /// Metric depth of a pixel disparity: `B·fx/d` (∞ for `d = 0`).
    pub fn depth_from_disparity(&self, disp_px: f64) -> f64 {
        self.baseline_m * self.intrinsics.fx / disp_px
    }

    /// Pixel disparity of a metric depth: `B·fx/Z`.
    pub fn disparity_from_depth(&self, depth_m: f64) -> f64 {
        self.baseline_m * self.intrinsics.fx / depth_m
    }
}

/// Net depth (official `depth`, nominal baseline 0.1) of a pixel disparity at width `W`:
/// `0.1·0.58·W/d` (official `DepthDecoder`: `depth = 0.1*0.58*W/disp`).
pub fn disparity_to_net_depth(disp_px: f64, width: usize) -> f64 {
    NET_BASELINE * KITTI_FX_NORM * width as f64 / disp_px
}

/// Pixel disparity at width `W` of a net depth: `0.1·0.58·W/Z`.
pub fn net_depth_to_disparity(depth_net: f64, width: usize) -> f64 {
    NET_BASELINE * KITTI_FX_NORM * width as f64 / depth_net
}

/// KITTI metric depth of a pixel disparity at width `W`: `0.54·0.58·W/d` (official eval:
/// `5.4 × 0.1·0.58·W/disp`; 400.9/d at W = 1280). For a crop of scale `fs` divide by `fs`.
pub fn disparity_to_depth_m(disp_px: f64, width: usize) -> f64 {
    KITTI_BASELINE_M * KITTI_FX_NORM * width as f64 / disp_px
}

/// Pixel disparity at width `W` of a KITTI metric depth: `0.54·0.58·W/Z`.
pub fn depth_m_to_disparity(depth_m: f64, width: usize) -> f64 {
    KITTI_BASELINE_M * KITTI_FX_NORM * width as f64 / depth_m
}

/// [`disparity_to_depth_m`] over a buffer, in `f32` (0 disparity gives `+∞`).
pub fn disparity_map_to_depth_m(disp_px: &[f32], width: usize) -> Vec<f32> {
    let k = (KITTI_BASELINE_M * KITTI_FX_NORM * width as f64) as f32;
    disp_px.iter().map(|&d| k / d).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kitti_matrix_and_inverse() {
        let k = Intrinsics::kitti(640, 192);
        assert!((k.fx - 371.2).abs() < 1e-9 && (k.fy - 368.64).abs() < 1e-9);
        assert_eq!((k.cx, k.cy), (320.0, 96.0));
        let id = k.matrix() * k.inverse();
        assert!((id - Matrix3::identity()).norm() < 1e-12);
    }

    #[test]
    fn disparity_depth_round_trip() {
        // 1280 px: 0.54·0.58·1280 = 400.896 → 400.9/d as in the official eval.
        assert!((disparity_to_depth_m(1.0, 1280) - 400.896).abs() < 1e-9);
        let z = disparity_to_depth_m(37.5, 640);
        assert!((depth_m_to_disparity(z, 640) - 37.5).abs() < 1e-12);
        let s = StereoCamera::kitti(640, 192);
        assert!((s.depth_from_disparity(37.5) - z).abs() < 1e-12);
        assert!(
            (disparity_to_net_depth(2.0, 640) * STEREO_SCALE_FACTOR - 0.54 * 0.58 * 320.0).abs()
                < 1e-9
        );
        assert!(Intrinsics::new(0.0, 1.0, 0.0, 0.0).is_err());
    }
}
