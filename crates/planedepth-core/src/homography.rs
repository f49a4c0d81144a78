//! Plane-induced homographies (paper Eq. homography; official `HomographyWarp`).
//!
//! A plane `nᵀw = δ` in the first camera's frame (the target view, where the planes are
//! defined) and a relative pose `w' = R·w + t` give `H = K(R + t·nᵀ/δ)K⁻¹`, mapping first-view
//! pixels to second-view pixels. A mapping is valid when the first camera's ray through the
//! pixel meets the plane in front of it and the point lies in front of the second camera.

use nalgebra::{Matrix3, Vector3};

use crate::camera::Intrinsics;
use crate::{Error, Result};

/// `z` below which a point counts as behind the camera (official clamp `z > 1e-7`).
pub const MIN_DEPTH: f64 = 1e-7;

/// `H = K(R + t·nᵀ/δ)K⁻¹` (paper Eq. homography). Errors when `δ` is zero or not finite.
pub fn plane_homography(
    k: &Intrinsics,
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    n: &Vector3<f64>,
    delta: f64,
) -> Result<Matrix3<f64>> {
    if !(delta.is_finite() && delta != 0.0) {
        return Err(Error::InvalidArgument(format!(
            "plane distance δ = {delta} must be finite and non-zero"
        )));
    }
    Ok(k.matrix() * (r + t * n.transpose() / delta) * k.inverse())
}

/// A plane seen from two cameras: the homography plus what the validity test needs.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneWarp {
    /// Intrinsics shared by both views.
    pub k: Intrinsics,
    /// Rotation from the first view to the second.
    pub r: Matrix3<f64>,
    /// Translation from the first view to the second.
    pub t: Vector3<f64>,
    /// Plane normal in the first view.
    pub n: Vector3<f64>,
    /// Plane distance in the first view (`nᵀw = δ`).
    pub delta: f64,
    /// `H = K(R + t·nᵀ/δ)K⁻¹`.
    pub h: Matrix3<f64>,
}

impl PlaneWarp {
    /// Builds the warp; errors as [`plane_homography`].
    pub fn new(
        k: Intrinsics,
        r: Matrix3<f64>,
        t: Vector3<f64>,
        n: Vector3<f64>,
        delta: f64,
    ) -> Result<Self> {
        let h = plane_homography(&k, &r, &t, &n, delta)?;
        Ok(Self {
            k,
            r,
            t,
            n,
            delta,
            h,
        })
    }

    /// Maps first-view pixel `(x, y)` to the second view; `None` when the ray misses the
    /// plane in front of the first camera or the point is behind the second camera.
    pub fn map(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let ray = self.k.inverse() * Vector3::new(x, y, 1.0);
        let denom = self.n.dot(&ray);
        if denom == 0.0 {
            return None;
        }
        let lambda = self.delta / denom;
        if lambda <= 0.0 {
            return None;
        }
        let w2 = self.r * (ray * lambda) + self.t;
        if w2.z <= MIN_DEPTH {
            return None;
        }
        let q = self.k.matrix() * w2;
        Some((q.x / q.z, q.y / q.z))
    }

    /// Maps second-view pixel `(x, y)` back to the first view (the backward sampling of
    /// the official warp, `H⁻¹·p`); `None` when the second camera's ray misses the plane in
    /// front of it or the point is behind the first camera.
    pub fn map_back(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        // the plane in the second frame: (R n)ᵀ w' = δ + (R n)ᵀ t
        let n2 = self.r * self.n;
        let d2 = self.delta + n2.dot(&self.t);
        let ray = self.k.inverse() * Vector3::new(x, y, 1.0);
        let denom = n2.dot(&ray);
        if denom == 0.0 {
            return None;
        }
        let lambda = d2 / denom;
        if lambda <= 0.0 {
            return None;
        }
        let w1 = self.r.transpose() * (ray * lambda - self.t);
        if w1.z <= MIN_DEPTH {
            return None;
        }
        let q = self.k.matrix() * w1;
        Some((q.x / q.z, q.y / q.z))
    }
}
