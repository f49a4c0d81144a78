//! Ground metrics (`planedepth_core::metrics::ground`) and `.npy` masks: analytic cases.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use planedepth_core::metrics::ground::{
    ground_roughness, nearest_index, pred_disparity_px, resize_mask_nearest, summarize,
    GroundResult, MaskCounts,
};
use planedepth_core::metrics::{EvalOptions, PredKind};

fn mask(rows: &[&str]) -> Vec<bool> {
    rows.iter()
        .flat_map(|r| r.bytes().map(|b| b == b'#'))
        .collect()
}

#[test]
fn iou_precision_recall_of_a_known_pair() {
    let p = mask(&["##..", "##..", "...."]);
    let g = mask(&[".##.", ".##.", ".##."]);
    let c = MaskCounts::of(&p, &g).unwrap();
    assert_eq!(
        c,
        MaskCounts {
            pred: 4,
            gt: 6,
            inter: 2
        }
    );
    assert_eq!(c.union(), 8);
    assert_eq!(c.iou(), 0.25);
    assert_eq!(c.precision(), 0.5);
    assert_eq!(c.recall(), 2.0 / 6.0);
}

#[test]
fn empty_sets_count_as_perfect() {
    let none = vec![false; 6];
    let some = mask(&["#..", "..."]);
    let both_empty = MaskCounts::of(&none, &none).unwrap();
    assert_eq!(
        (
            both_empty.iou(),
            both_empty.precision(),
            both_empty.recall()
        ),
        (1.0, 1.0, 1.0)
    );
    let missed = MaskCounts::of(&none, &some).unwrap();
    assert_eq!(
        (missed.iou(), missed.precision(), missed.recall()),
        (0.0, 1.0, 0.0)
    );
    let false_alarm = MaskCounts::of(&some, &none).unwrap();
    assert_eq!(
        (
            false_alarm.iou(),
            false_alarm.precision(),
            false_alarm.recall()
        ),
        (0.0, 0.0, 1.0)
    );
    assert!(MaskCounts::of(&none, &some[..5]).is_err());
}

#[test]
fn roughness_of_planar_ramps_is_the_slope() {
    let (w, h) = (7usize, 5usize);
    let all = vec![true; w * h];
    let ramp = |a: f64, b: f64| -> Vec<f64> {
        (0..w * h)
            .map(|i| a * (i / w) as f64 + b * (i % w) as f64 + 2.0)
            .collect()
    };
    // D = 0.75·row: dy = 0.75 everywhere, dx = 0.
    let r = ground_roughness(&ramp(0.75, 0.0), &all, w, h, "t").unwrap();
    assert_eq!(r, Some(0.75));
    // D = 3·row + 4·col: |∇D| = 5.
    let r = ground_roughness(&ramp(3.0, 4.0), &all, w, h, "t").unwrap();
    assert_eq!(r, Some(5.0));
    // Constant: 0.
    assert_eq!(
        ground_roughness(&vec![9.0; w * h], &all, w, h, "t").unwrap(),
        Some(0.0)
    );
}

#[test]
fn roughness_uses_only_pixels_with_ground_neighbours() {
    // Ground: a 2x2 block at rows 1-2, columns 1-2, plus an isolated pixel at (0, 4).
    let g = mask(&["....#", ".##..", ".##..", "....."]);
    let (w, h) = (5, 4);
    // Only (1, 1) has its right and lower neighbours on the ground.
    let mut d = vec![0.0; w * h];
    d[w + 2] = 3.0; // right of (1, 1)
    d[2 * w + 1] = 4.0; // below (1, 1)
    d[4] = 100.0; // isolated ground pixel: not used
    d[3 * w] = f64::NAN; // off the ground: not used
    assert_eq!(ground_roughness(&d, &g, w, h, "t").unwrap(), Some(5.0));
    // No qualifying pixel at all.
    let lone = mask(&["#....", "....#", ".....", "....."]);
    assert_eq!(ground_roughness(&d, &lone, w, h, "t").unwrap(), None);
    // A non-finite disparity that is used is an error naming the image.
    d[w + 1] = f64::INFINITY;
    let e = ground_roughness(&d, &g, w, h, "image `x`").unwrap_err();
    assert!(e.to_string().contains("image `x`"), "{e}");
    assert!(ground_roughness(&d[1..], &g, w, h, "t").is_err());
}

#[test]
fn nearest_resize_uses_pixel_centres() {
    // 2x down: destination d samples source floor((d + 0.5)·2) = 2d + 1.
    assert_eq!(
        (0..4).map(|d| nearest_index(d, 8, 4)).collect::<Vec<_>>(),
        [1, 3, 5, 7]
    );
    // 2x up: floor((d + 0.5)/2).
    assert_eq!(
        (0..6).map(|d| nearest_index(d, 3, 6)).collect::<Vec<_>>(),
        [0, 0, 1, 1, 2, 2]
    );
    // 3 -> 4: floor((d + 0.5)·0.75) = 0, 1, 1, 2.
    assert_eq!(
        (0..4).map(|d| nearest_index(d, 3, 4)).collect::<Vec<_>>(),
        [0, 1, 1, 2]
    );
    let src = mask(&["#.", ".#"]);
    let up = resize_mask_nearest(&src, 2, 2, 4, 2).unwrap();
    assert_eq!(up, mask(&["##..", "..##"]));
    assert_eq!(resize_mask_nearest(&src, 2, 2, 2, 2).unwrap(), src);
    assert!(resize_mask_nearest(&src, 3, 2, 4, 4).is_err());
    assert!(resize_mask_nearest(&src, 2, 2, 0, 4).is_err());
}

#[test]
fn disparity_at_gt_width() {
    let opts = EvalOptions {
        pred_kind: PredKind::Disparity,
        baseline: 0.5,
        fx_norm: 0.5,
        ..EvalOptions::default()
    };
    // Constant 8 px at width 16 -> depth 0.25·16/8 = 0.5 m -> 0.25·4/0.5 = 2 px at width 4.
    let d = pred_disparity_px(&[8.0; 16 * 2], (16, 2), (4, 3), &opts).unwrap();
    assert_eq!(d, vec![2.0; 12]);
    // Depth predictions: D = baseline·fx_norm·gt_w / depth.
    let opts = EvalOptions {
        pred_kind: PredKind::Depth,
        ..opts
    };
    let d = pred_disparity_px(&[0.5; 8], (4, 2), (4, 2), &opts).unwrap();
    assert_eq!(d, vec![2.0; 8]);
}

#[test]
fn summary_means_and_pooled_iou() {
    let a = GroundResult::compute(
        &mask(&["##", ".."]),
        &mask(&["#.", ".."]),
        &[0.0, 1.0, 0.0, 1.0],
        2,
        2,
        "a",
    )
    .unwrap();
    let b = GroundResult::compute(
        &mask(&["##", "##"]),
        &mask(&["##", "##"]),
        &[0.0, 1.0, 1.0, 2.0],
        2,
        2,
        "b",
    )
    .unwrap();
    assert_eq!((a.iou, a.precision, a.recall), (0.5, 0.5, 1.0));
    assert_eq!(a.roughness, None);
    assert_eq!(b.roughness, Some(2f64.sqrt()));
    let s = summarize(&[a, b]).unwrap();
    assert_eq!(s.iou, 0.75);
    assert_eq!(s.precision, 0.75);
    assert_eq!(s.recall, 1.0);
    assert_eq!(s.roughness, Some(2f64.sqrt()));
    assert_eq!(s.n_roughness, 1);
    // Pooled: inter 1 + 4, union 2 + 4.
    assert_eq!(s.iou_pooled, 5.0 / 6.0);
    assert!(summarize(&[]).is_none());
}
