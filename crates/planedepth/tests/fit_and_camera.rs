//! `Fit::Crop` and the cameras without calibration, on the bundled model: a crop of a frame
//! that already has the model's aspect is the squash bit for bit; the band of a taller
//! frame is the prediction of the band alone, placed at its rows with NaN around it, with
//! the full frame's camera; a 35 mm-equivalent focal length scales depth by f / (0.58 W).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use planedepth::{
    Band, Camera, Fit, Image, Intrinsics, Maps, PredictOptions, Predictor, RuntimeOptions,
};

fn predictor() -> Predictor {
    let model =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/planedepth-tiny-synth.onnx");
    Predictor::open(&model, &RuntimeOptions::with_threads(1)).unwrap()
}

/// The example frame's left 564 columns: 564×188, exactly the model's 3:1.
fn model_shaped() -> Image {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/synth_0000.png");
    let img = image::open(path).unwrap().to_rgb8();
    let (w, h) = (564usize, img.height() as usize);
    let mut rgb = Vec::with_capacity(w * h * 3);
    for row in img.into_raw().chunks_exact(621 * 3) {
        rgb.extend_from_slice(&row[..w * 3]);
    }
    Image {
        width: w,
        height: h,
        rgb,
    }
}

fn opts(fit: Fit) -> PredictOptions {
    PredictOptions {
        fit,
        ..PredictOptions::default()
    }
}

#[test]
fn crop_of_a_model_shaped_frame_is_the_squash() {
    let p = predictor();
    let img = model_shaped();
    let squash = p
        .predict(&[img.view()], &Camera::Kitti, &opts(Fit::Squash))
        .unwrap();
    let crop = p
        .predict(&[img.view()], &Camera::Kitti, &opts(Fit::Crop { y: 0.9 }))
        .unwrap();
    let (a, b) = (&squash[0], &crop[0]);
    assert!(a.disparity == b.disparity && a.depth_m == b.depth_m);
    assert!(a.ground_prob == b.ground_prob && a.confidence == b.confidence);
    assert_eq!((a.intrinsics, a.band), (b.intrinsics, b.band));
    assert!(crop[0].band.is_whole(564, 188));
    assert_eq!(
        squash[0].at_input_size(Maps::ALL).unwrap(),
        crop[0].at_input_size(Maps::ALL).unwrap()
    );
}

#[test]
fn the_band_of_a_taller_frame_is_the_band_alone_in_the_frames_camera() {
    let p = predictor();
    let band_img = model_shaped();
    let (w, bh) = (band_img.width, band_img.height);
    // 564×423 (4:3): grey above, the band at rows 118..306 (y = 0.5), noise below.
    let h = 423;
    let y0 = 118;
    let mut rgb = vec![90u8; w * h * 3];
    for (i, v) in rgb.iter_mut().enumerate().skip((y0 + bh) * w * 3) {
        *v = (i * 7919 % 251) as u8;
    }
    rgb[y0 * w * 3..(y0 + bh) * w * 3].copy_from_slice(&band_img.rgb);
    let tall = Image {
        width: w,
        height: h,
        rgb,
    };
    let fixed = Intrinsics::new(500.0, 480.0, 280.0, 200.0).unwrap();
    let shifted = Intrinsics::new(500.0, 480.0, 280.0, 200.0 - y0 as f64).unwrap();
    for (camera, band_camera) in [
        (Camera::Kitti, Camera::Kitti),
        (Camera::Intrinsics(fixed), Camera::Intrinsics(shifted)),
    ] {
        let crop = p
            .predict(&[tall.view()], &camera, &opts(Fit::Crop { y: 0.5 }))
            .unwrap()
            .remove(0);
        assert_eq!(
            crop.band,
            Band {
                x: 0,
                y: y0,
                width: w,
                height: bh
            }
        );
        let alone = p
            .predict(&[band_img.view()], &band_camera, &opts(Fit::Squash))
            .unwrap()
            .remove(0);
        // The same network input; the same fx, so the same metres.
        assert_eq!(crop.disparity, alone.disparity);
        assert_eq!(crop.depth_m, alone.depth_m);
        let full = crop.at_input_size(Maps::ALL).unwrap();
        let part = alone.at_input_size(Maps::ALL).unwrap();
        for (name, f, b) in [
            ("depth", &full.depth_m, &part.depth_m),
            ("disparity", &full.disparity, &part.disparity),
            ("ground", &full.ground_prob, &part.ground_prob),
            ("confidence", &full.confidence, &part.confidence),
        ] {
            assert_eq!(&f[y0 * w..(y0 + bh) * w], &b[..], "{name} inside the band");
            let outside = f[..y0 * w].iter().chain(&f[(y0 + bh) * w..]);
            assert!(outside.into_iter().all(|v| v.is_nan()), "{name} outside");
        }
        // The points keep the frame's coordinates: with cy shifted by the band's top,
        // the band alone gives the same points.
        let pf: Vec<[f32; 3]> = full.points().into_iter().map(|(x, _)| x).collect();
        let pb: Vec<[f32; 3]> = part.points().into_iter().map(|(x, _)| x).collect();
        assert_eq!(pf.len(), pb.len());
        if matches!(camera, Camera::Intrinsics(_)) {
            assert_eq!(pf, pb);
        }
    }
    // Kitti in the tall frame: cy = 423 / 2, fy = fx = 0.58 W.
    let crop = p
        .predict(&[tall.view()], &Camera::Kitti, &opts(Fit::Crop { y: 0.5 }))
        .unwrap();
    assert_eq!(
        crop[0].intrinsics,
        [0.58 * 564.0, 0.58 * 564.0, 282.0, 211.5]
    );
}

#[test]
fn a_35mm_focal_length_scales_depth_by_f_over_the_kitti_focal() {
    let p = predictor();
    let img = model_shaped();
    let kitti = p
        .predict(&[img.view()], &Camera::Kitti, &opts(Fit::Squash))
        .unwrap();
    let exif = Camera::focal_35mm(26.0).unwrap();
    let phone = p.predict(&[img.view()], &exif, &opts(Fit::Squash)).unwrap();
    let f = (26.0 / 43.27 * ((564.0f64).powi(2) + 188.0f64.powi(2)).sqrt()) as f32;
    assert_eq!(phone[0].intrinsics, [f, f, 282.0, 94.0]);
    assert_eq!(phone[0].camera, exif);
    assert_eq!(phone[0].disparity, kitti[0].disparity);
    let ratio = f / (0.58 * 564.0);
    let (a, b) = (
        kitti[0].at_input_size(Maps::default()).unwrap(),
        phone[0].at_input_size(Maps::default()).unwrap(),
    );
    for (&zk, &zp) in a.depth_m.iter().zip(&b.depth_m) {
        assert!(zk > 0.0);
        assert!(
            (zp / zk - ratio).abs() <= 1e-6 * ratio,
            "{zp} / {zk} vs {ratio}"
        );
    }
}
