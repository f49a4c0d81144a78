//! The camera of a run and the one rule that turns disparity into metres.
//!
//! The network predicts disparity in pixels of its own width (Eq. pred_depth). Resized to
//! an input of width `W_in`, a disparity `d` becomes `d · W_in / W_net` input pixels, and
//! metric depth is `z = B · fx / d_in` with the stereo baseline `B` of the model's
//! convention and `fx` the camera's focal length in input pixels. With the default camera
//! (`fx = fx_norm · W_in`) this is the official `0.54 · 0.58 · W_net / d_net`.
//!
//! `fy` never enters the depth; it places the points of a point cloud. When the camera is
//! not given ([`Camera::Kitti`], [`Camera::Focal35mm`]) the pixels are taken as square:
//! `fy = fx`.

use planedepth_core::camera::Intrinsics;

use crate::error::{Error, Result};

/// How the camera is known.
#[derive(Debug, Clone, PartialEq)]
pub enum Camera {
    /// KITTI stereo convention scaled to each input: the KITTI horizontal field of view
    /// (`fx = fx_norm·W`), square pixels (`fy = fx`), principal point at the centre.
    Kitti,
    /// A 35 mm-equivalent focal length in millimetres (EXIF `FocalLengthIn35mmFilm`): `f =
    /// f35 / 43.27 mm · √(W² + H²)` pixels (over the 43.27 mm diagonal of a full-frame
    /// sensor, as Apple's Depth Pro does), `fx = fy = f`, principal point at the centre.
    /// Build it with [`Camera::focal_35mm`].
    Focal35mm(f64),
    /// Fixed intrinsics in input pixels.
    Intrinsics(Intrinsics),
    /// KITTI calibration (`P_rect_02`): intrinsics at the size `S_rect_02` (when given),
    /// scaled to each input.
    Calib(Intrinsics, Option<(f64, f64)>),
}

/// Diagonal of a 35 mm full-frame sensor (36 × 24 mm), millimetres.
pub const FULL_FRAME_DIAGONAL_MM: f64 = 43.27;
/// Longest 35 mm-equivalent focal length taken from a file, millimetres (beyond any lens).
pub const MAX_FOCAL_35MM: f64 = 10_000.0;

/// Largest focal length or principal-point coordinate accepted, pixels.
pub const MAX_PIXELS_COORD: f64 = 1e7;
/// Smallest focal length accepted, pixels.
pub const MIN_FOCAL: f64 = 1e-3;

/// Intrinsics within physical ranges: `fx`, `fy` in `[MIN_FOCAL, MAX_PIXELS_COORD]`, `cx`,
/// `cy` in `[-MAX_PIXELS_COORD, MAX_PIXELS_COORD]` (so they stay finite and non-zero as
/// `f32`); an error names the field.
pub fn checked_intrinsics(v: [f64; 4]) -> std::result::Result<Intrinsics, String> {
    for (i, name) in ["fx", "fy", "cx", "cy"].iter().enumerate() {
        let lo = if i < 2 { MIN_FOCAL } else { -MAX_PIXELS_COORD };
        if !(lo..=MAX_PIXELS_COORD).contains(&v[i]) {
            return Err(format!(
                "{name} = {:?} is not in [{lo:?}, {MAX_PIXELS_COORD:?}] pixels",
                v[i]
            ));
        }
    }
    Intrinsics::new(v[0], v[1], v[2], v[3]).map_err(|e| e.to_string())
}

impl Camera {
    /// The camera of a 35 mm-equivalent focal length `f35` (millimetres), or `None` unless
    /// it is finite and in `(0, MAX_FOCAL_35MM]`.
    pub fn focal_35mm(f35: f64) -> Option<Camera> {
        (f35.is_finite() && f35 > 0.0 && f35 <= MAX_FOCAL_35MM).then_some(Camera::Focal35mm(f35))
    }

    /// The camera of a KITTI `calib_cam_to_cam.txt` (its bytes; `what` names it in
    /// errors): `P_rect_02`, at the size `S_rect_02` when the file gives one.
    pub fn from_calib(bytes: &[u8], what: &str) -> Result<Camera> {
        let calib = planedepth_core::kitti::calib::Calib::parse_bytes(bytes, what)?;
        let p = calib.numbers("P_rect_02", 12)?;
        let k = checked_intrinsics([p[0], p[5], p[2], p[6]]).map_err(|e| Error::Camera {
            message: format!("{what}: `P_rect_02`: {e}"),
        })?;
        let size = match calib.get("S_rect_02") {
            None => None,
            Some(_) => {
                let (w, h) = planedepth_core::kitti::rect_size(&calib, "S_rect_02")?;
                let (w, h) = (w as f64, h as f64);
                // The principal point lies near the image the intrinsics are given for; one
                // far outside says the size (`S_rect_02: 1 1`) or the matrix is wrong.
                if !((-w..=2.0 * w).contains(&k.cx) && (-h..=2.0 * h).contains(&k.cy)) {
                    return Err(Error::Camera {
                        message: format!(
                            "{what}: `P_rect_02`'s principal point ({}, {}) lies far outside \
                             the {w}x{h} image of `S_rect_02`: one of the two is wrong",
                            k.cx, k.cy
                        ),
                    });
                }
                Some((w, h))
            }
        };
        Ok(Camera::Calib(k, size))
    }

    /// `[fx, fy, cx, cy]` in pixels of an input of `w × h` pixels (`fx_norm`: the model's
    /// normalised focal length, used by [`Camera::Kitti`]). Intrinsics scaled to the input
    /// are checked again ([`checked_intrinsics`]): a calibration for another size can scale
    /// them out of range.
    pub fn at(&self, w: usize, h: usize, fx_norm: f32) -> Result<[f32; 4]> {
        let k = match self {
            Camera::Kitti => {
                let mut k = Intrinsics::kitti(w, h);
                k.fx = fx_norm as f64 * w as f64;
                k.fy = k.fx;
                k
            }
            Camera::Focal35mm(f35) => {
                let diagonal = ((w as f64).powi(2) + (h as f64).powi(2)).sqrt();
                let f = f35 / FULL_FRAME_DIAGONAL_MM * diagonal;
                let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
                checked_intrinsics([f, f, cx, cy]).map_err(|e| Error::Camera {
                    message: format!(
                        "the 35 mm-equivalent focal length {f35} mm gives out-of-range \
                         intrinsics for the {w}x{h} input: {e}"
                    ),
                })?
            }
            Camera::Intrinsics(k) => *k,
            Camera::Calib(k, None) => *k,
            Camera::Calib(k, Some((sw, sh))) => {
                let s = k.scaled(w as f64 / sw, h as f64 / sh);
                checked_intrinsics([s.fx, s.fy, s.cx, s.cy]).map_err(|e| Error::Camera {
                    message: format!(
                        "the calibration's intrinsics for {sw}x{sh} scaled to the {w}x{h} \
                         input are out of range: {e}"
                    ),
                })?
            }
        };
        Ok([k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32])
    }
}

/// Metric depth of input-pixel disparities: `z = bf / d` with `bf` = baseline (m) × fx
/// (input px); 0 where the disparity is not positive or the depth not finite.
pub fn depth_from_disparity(disp_in: &[f32], bf: f32) -> Vec<f32> {
    disp_in
        .iter()
        .map(|&d| {
            let z = bf / d;
            if d > 0.0 && z.is_finite() {
                z
            } else {
                0.0
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kitti_default_and_fixed_intrinsics() {
        let k = Camera::Kitti.at(1242, 375, 0.58).unwrap();
        assert_eq!(k, [0.58 * 1242.0, 0.58 * 1242.0, 621.0, 187.5]);
        // 26 mm equivalent on a 4000×3000 photo: 26 / 43.27 × 5000 px, square, centred.
        let phone = Camera::focal_35mm(26.0)
            .unwrap()
            .at(4000, 3000, 0.58)
            .unwrap();
        let f = (26.0 / 43.27 * 5000.0) as f32;
        assert_eq!(phone, [f, f, 2000.0, 1500.0]);
        for bad in [0.0, -5.0, f64::NAN, f64::INFINITY, 1e9] {
            assert_eq!(Camera::focal_35mm(bad), None);
        }
        let fixed = Intrinsics::new(700.0, 710.0, 600.0, 180.0).unwrap();
        assert_eq!(
            Camera::Intrinsics(fixed).at(10, 10, 0.58).unwrap(),
            [700.0, 710.0, 600.0, 180.0]
        );
        let half = Camera::Calib(fixed, Some((1242.0, 375.0)))
            .at(621, 375, 0.58)
            .unwrap();
        assert_eq!(half, [350.0, 710.0, 300.0, 180.0]);
        assert_eq!(
            depth_from_disparity(&[2.0, 0.0, -1.0], 10.0),
            vec![5.0, 0.0, 0.0]
        );
        let tiny = Camera::Calib(fixed, Some((1.0, 1.0))).at(40_000, 30_000, 0.58);
        assert!(tiny.unwrap_err().to_string().contains("scaled"));
        let calib = b"S_rect_02: 1 1\nP_rect_02: 40 0 20 0 0 40 12 0 0 0 1 0\n";
        let e = Camera::from_calib(calib, "c.txt").unwrap_err().to_string();
        assert!(e.contains("c.txt") && e.contains("S_rect_02"), "{e}");
        assert!(e.contains("far outside the 1x1 image"), "{e}");
        let tiny = Camera::Calib(fixed, Some((1.0, 1.0))).at(40_000, 30_000, 0.58);
        let e = tiny.unwrap_err().to_string();
        assert!(e.contains("scaled to the 40000x30000 input are"), "{e}");
        assert!(checked_intrinsics([0.0, 1.0, 0.0, 0.0])
            .unwrap_err()
            .starts_with("fx = 0.0"));
    }
}
