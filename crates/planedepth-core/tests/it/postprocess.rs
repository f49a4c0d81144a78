//! Flip post-processing: the official mean and monodepth2's edge ramp.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use planedepth_core::postprocess::{flip_horizontal, post_process, PostProcess};

#[test]
fn consistent_predictions_are_unchanged() {
    let (h, w) = (3, 40);
    let d: Vec<f32> = (0..h * w).map(|i| 1.0 + (i % 7) as f32).collect();
    let f = flip_horizontal(&d, h, w).unwrap();
    for rule in [PostProcess::Plain, PostProcess::Edge] {
        assert_eq!(post_process(rule, &d, &f, h, w).unwrap(), d);
    }
}

#[test]
fn mean_and_edge_ramp_values() {
    let (h, w) = (2, 41); // l = c/40: the ramp runs over l ∈ [0.05, 0.1] = columns 2..4
    let d = vec![10.0f32; h * w];
    let f = vec![20.0f32; h * w]; // flipped back: 20 everywhere
    let mean = post_process(PostProcess::Plain, &d, &f, h, w).unwrap();
    assert!(mean.iter().all(|&v| v == 15.0));
    let e = post_process(PostProcess::Edge, &d, &f, h, w).unwrap();
    // left border: the flipped branch (no left-side occlusion artefact); right border: d
    assert_eq!((e[0], e[1], e[2]), (20.0, 20.0, 20.0));
    assert!((e[3] - 17.5).abs() < 1e-5); // l = 0.075 → l_mask = 0.5: ½·20 + ½·15
    assert_eq!((e[4], e[20]), (15.0, 15.0));
    assert_eq!((e[40], e[38]), (10.0, 10.0));
    assert!((e[37] - 12.5).abs() < 1e-5);
    assert!(post_process(PostProcess::Plain, &d[1..], &f, h, w).is_err());
}

#[test]
fn none_keeps_the_prediction_and_flip_rows_mirrors_each_row() {
    let (h, w) = (2, 3);
    let d = vec![1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0];
    let f = vec![9.0f32; h * w];
    assert!(!PostProcess::None.flips() && PostProcess::Plain.flips());
    assert_eq!(post_process(PostProcess::None, &d, &f, h, w).unwrap(), d);
    let mut m = d.clone();
    planedepth_core::postprocess::flip_rows(&mut m, w);
    assert_eq!(m, flip_horizontal(&d, h, w).unwrap());
    assert_eq!(m, vec![3.0, 2.0, 1.0, 6.0, 5.0, 4.0]);
}
