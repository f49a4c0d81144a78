//! The warnings of `infer` about inputs the model was not made for, each printed once per run
//! (see [`crate::warn`]; the per-frame ones name the first frame and, at the end, the count): an aspect ratio far from the model's, metric scale resting on the
//! KITTI focal-length default, a model trained on synthetic frames only.

use std::path::Path;

use planedepth::{Camera, ModelInfo};

/// Largest ratio between the input's and the model's aspect ratios taken without a word.
pub const ASPECT_TOLERANCE: f64 = 1.2;
/// Aspect ratio of a KITTI raw frame (1242 × 375).
pub const KITTI_ASPECT: f64 = 1242.0 / 375.0;
/// Largest ratio to [`KITTI_ASPECT`] still taken for a KITTI-shaped frame.
pub const KITTI_ASPECT_TOLERANCE: f64 = 1.05;

fn ratio_apart(a: f64, b: f64) -> f64 {
    a.max(b) / a.min(b).max(1e-12)
}

/// Whether a `w × h` input is squashed by more than 20 % to the model's `mw × mh`.
pub fn aspect_differs(w: usize, h: usize, mw: usize, mh: usize) -> bool {
    let r_in = w as f64 / h.max(1) as f64;
    let r_model = mw as f64 / mh.max(1) as f64;
    ratio_apart(r_in, r_model) > ASPECT_TOLERANCE
}

/// Warns when an input's aspect ratio is more than 20 % from the model's: in full at the first
/// such frame, and at the end of the run the first and how many more ([`crate::warn::per_frame`]).
pub fn aspect(path: &Path, w: usize, h: usize, mw: usize, mh: usize) {
    if aspect_differs(w, h, mw, mh) {
        crate::warn::per_frame(
            "aspect",
            &path.display().to_string(),
            || {
                format!(
                    "{} is {w}x{h} (aspect {:.2}) but the model takes {mw}x{mh} ({:.2}): frames are \
                     squashed to it, which distorts depth (crop your frames to about {:.2} for better results)",
                    path.display(),
                    w as f64 / h.max(1) as f64,
                    mw as f64 / mh.max(1) as f64,
                    mw as f64 / mh.max(1) as f64,
                )
            },
            || {
                format!(
                    "were squashed to the model's aspect {:.2}",
                    mw as f64 / mh.max(1) as f64
                )
            },
        );
    }
}

/// Warns when metres rest on the KITTI focal-length default for a frame that is not
/// KITTI-shaped: in full at the first such frame, and at the end of the run the first and how
/// many more.
pub fn kitti_focal(camera: &Camera, path: &Path, w: usize, h: usize) {
    let kitti_shaped =
        ratio_apart(w as f64 / h.max(1) as f64, KITTI_ASPECT) <= KITTI_ASPECT_TOLERANCE;
    if matches!(camera, Camera::Kitti) && !kitti_shaped {
        crate::warn::per_frame(
            "kitti-focal",
            &path.display().to_string(),
            || {
                format!(
                    "metric scale rests on the KITTI focal-length default (fx = 0.58 x width) for \
                     {} ({w}x{h}), which is not KITTI-shaped: pass --intrinsics fx,fy,cx,cy or \
                     --calib for depths in metres you can trust",
                    path.display()
                )
            },
            || "that are not KITTI-shaped have metres from the KITTI focal-length default".into(),
        );
    }
}

/// The device a run uses; with `--device auto`, says on stderr which it is and why (unless
/// `--quiet`).
pub fn device_choice(
    p: &planedepth::Predictor,
    requested: planedepth::Device,
) -> anyhow::Result<planedepth::Device> {
    let choice = p.device()?;
    if requested == planedepth::Device::Auto && !crate::warn::quiet() {
        match &choice.note {
            Some(why) => crate::errln!("device auto: the CPU ({why})"),
            None => crate::errln!("device auto: {}", choice.device),
        }
    }
    Ok(choice.device)
}

/// Warns (once) when the model was trained on synthetic frames only.
pub fn synthetic(info: &ModelInfo, model: &Path) {
    if info.synthetic_only(model) {
        crate::warn::once("synthetic", || {
            format!(
                "{} was trained on synthetic frames only: expect rough depth on real photos",
                model.display()
            )
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aspect_rule() {
        assert!(!aspect_differs(621, 188, 192, 64)); // 3.30 vs 3.00
        assert!(aspect_differs(4000, 3000, 192, 64)); // 1.33 vs 3.00
        assert!(aspect_differs(192, 64, 640, 640));
        assert!(!aspect_differs(1242, 375, 1280, 384));
    }
}
