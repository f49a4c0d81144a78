//! Eigen metrics: analytic values of `compute_errors`, masks, crop, median scaling, clipping,
//! disparity conversion and the errors for bad predictions.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use planedepth_core::metrics::{
    compute_errors, eigen_crop, evaluate_image, mean_errors, median, Crop, EvalOptions, ImageRef,
    PredKind,
};

#[test]
fn compute_errors_analytic() {
    let gt = [10.0, 20.0];
    let pred = [12.0, 20.0];
    let e = compute_errors(&gt, &pred);
    assert!((e.abs_rel - 0.1).abs() < 1e-15); // (0.2 + 0)/2
    assert!((e.sq_rel - 0.2).abs() < 1e-15); // (4/10)/2
    assert!((e.rmse - 2.0f64.sqrt()).abs() < 1e-15);
    assert!((e.rmse_log - ((1.2f64).ln().powi(2) / 2.0).sqrt()).abs() < 1e-15);
    assert_eq!((e.a1, e.a2, e.a3), (1.0, 1.0, 1.0));
    let e = compute_errors(&[1.0, 1.0, 1.0, 1.0], &[1.0, 1.3, 1.6, 2.0]);
    assert_eq!((e.a1, e.a2, e.a3), (0.25, 0.5, 0.75));
}

#[test]
fn eigen_crop_at_kitti_size() {
    // int(0.40810811*375)=153, int(0.99189189*375)=371, int(0.03594771*1242)=44,
    // int(0.96405229*1242)=1197.
    assert_eq!(eigen_crop(375, 1242), (153, 371, 44, 1197));
}

#[test]
fn median_like_numpy() {
    assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
    assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
}

#[test]
fn mask_clip_and_scaling() {
    // 2x3 GT; crop none; one pixel invalid (0), one beyond max (100).
    let gt = [10.0, 0.0, 100.0, 20.0, 40.0, 5.0];
    let pred = [20.0f32; 6];
    let o = EvalOptions {
        crop: Crop::None,
        ..Default::default()
    };
    let r = evaluate_image(
        ImageRef::new(&gt, 3, 2),
        ImageRef::new(&pred, 3, 2),
        &o,
        "x",
    )
    .unwrap();
    assert_eq!(r.n_pixels, 4);
    let want = compute_errors(&[10.0, 20.0, 40.0, 5.0], &[20.0; 4]);
    assert!((r.errors.abs_rel - want.abs_rel).abs() < 1e-12);
    // Median scaling: median(gt)=15, median(pred)=20 -> ratio 0.75.
    let o2 = EvalOptions {
        median_scaling: true,
        ..o
    };
    let r = evaluate_image(
        ImageRef::new(&gt, 3, 2),
        ImageRef::new(&pred, 3, 2),
        &o2,
        "x",
    )
    .unwrap();
    assert!((r.scale - 0.75).abs() < 1e-12);
    // Clipping: a 500 m prediction counts as 80 m.
    let far = [500.0f32; 6];
    let r = evaluate_image(ImageRef::new(&gt, 3, 2), ImageRef::new(&far, 3, 2), &o, "x").unwrap();
    let want = compute_errors(&[10.0, 20.0, 40.0, 5.0], &[80.0; 4]);
    assert!((r.errors.rmse - want.rmse).abs() < 1e-9);
}

#[test]
fn disparity_conversion_uses_prediction_width() {
    // Prediction 4 px wide with disparity d: depth = 0.54*0.58*4/d. d = 0.0626 -> 20.0 m.
    let gt = [20.0f32; 8];
    let d = (0.54 * 0.58 * 4.0 / 20.0) as f32;
    let o = EvalOptions {
        crop: Crop::None,
        pred_kind: PredKind::Disparity,
        ..Default::default()
    };
    let r = evaluate_image(
        ImageRef::new(&gt, 4, 2),
        ImageRef::new(&[d; 4], 4, 1),
        &o,
        "x",
    )
    .unwrap();
    assert!(r.errors.abs_rel < 1e-6, "{:?}", r.errors);
    assert_eq!(r.errors.a1, 1.0);
}

#[test]
fn eigen_crop_limits_the_mask() {
    let (h, w) = (375, 1242);
    let gt = vec![10.0f32; h * w];
    let r = evaluate_image(
        ImageRef::new(&gt, w, h),
        ImageRef::new(&[10.0; 12], 4, 3),
        &EvalOptions::default(),
        "x",
    )
    .unwrap();
    assert_eq!(r.n_pixels, (371 - 153) * (1197 - 44));
}

#[test]
fn bad_predictions_are_errors_naming_the_image() {
    let gt = [10.0f32; 4];
    let o = EvalOptions {
        crop: Crop::None,
        ..Default::default()
    };
    for bad in [f32::NAN, f32::INFINITY, 0.0, -3.0] {
        let e = evaluate_image(
            ImageRef::new(&gt, 2, 2),
            ImageRef::new(&[bad; 4], 2, 2),
            &o,
            "image `000007`",
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("image `000007`: predicted depth"), "{e}");
        assert!(e.contains("not finite and positive"), "{e}");
    }
    let e = evaluate_image(
        ImageRef::new(&[0.0; 4], 2, 2),
        ImageRef::new(&[1.0; 4], 2, 2),
        &o,
        "im",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no ground-truth pixel"), "{e}");
    // NaN outside the mask (GT 0 there) is not an error.
    let pred = [f32::NAN, 10.0, 10.0, 10.0];
    let gt2 = [0.0, 10.0, 10.0, 10.0];
    let o1 = EvalOptions {
        crop: Crop::None,
        ..Default::default()
    };
    assert!(evaluate_image(
        ImageRef::new(&gt2, 2, 2),
        ImageRef::new(&pred, 2, 2),
        &o1,
        "im"
    )
    .is_ok());
}

#[test]
fn mean_over_images() {
    let o = EvalOptions {
        crop: Crop::None,
        ..Default::default()
    };
    let a = evaluate_image(
        ImageRef::new(&[10.0], 1, 1),
        ImageRef::new(&[12.0], 1, 1),
        &o,
        "a",
    )
    .unwrap();
    let b = evaluate_image(
        ImageRef::new(&[10.0; 2], 2, 1),
        ImageRef::new(&[10.0; 2], 2, 1),
        &o,
        "b",
    )
    .unwrap();
    let (m, n, px) = mean_errors(&[a, b]);
    assert_eq!((n, px), (2, 3));
    assert!((m.abs_rel - 0.1).abs() < 1e-7);
}
