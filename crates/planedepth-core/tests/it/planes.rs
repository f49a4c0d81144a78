//! Plane set and plane maps: analytic values of paper Eqs. d_space / h_space and the
//! official ground-plane formula.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use planedepth_core::camera::{Intrinsics, STEREO_SCALE_FACTOR};
use planedepth_core::planes::{plane_maps, PlaneSet};
use planedepth_core::rectify::CropGrid;

#[test]
fn default_set_matches_the_official_constructor() {
    let s = PlaneSet::default();
    assert_eq!((s.n_vertical, s.n_ground, s.n_planes()), (49, 14, 63));
    let d = s.vertical_disparities(&[]).unwrap();
    assert!((d[0] - 300.0).abs() < 1e-12 && (d[48] - 2.0).abs() < 1e-12);
    // log-uniform: constant ratio (2/300)^(1/48)
    let ratio = (2.0f64 / 300.0).powf(1.0 / 48.0);
    for k in 1..49 {
        assert!((d[k] / d[k - 1] - ratio).abs() < 1e-12);
    }
    let h = s.ground_heights_m(&[]).unwrap();
    assert!((h[0] - 1.0).abs() < 1e-12 && (h[13] - 2.0).abs() < 1e-12);
    assert!((h[1] - (1.0 + 1.0 / 13.0)).abs() < 1e-12);
}

#[test]
fn residual_shifts_the_plane_index() {
    let s = PlaneSet::default();
    let mut r = vec![0f32; 63];
    r[3] = 0.25;
    r[49 + 2] = -0.5;
    let d = s.vertical_disparities(&r).unwrap();
    let want = 300.0 * (2.0f64 / 300.0).powf(3.25 / 48.0);
    assert!((d[3] - want).abs() < 1e-5);
    let h = s.ground_heights_m(&r).unwrap();
    assert!((h[2] - (1.0 + 1.5 / 13.0)).abs() < 1e-6);
    assert!(s.vertical_disparities(&r[..10]).is_err());
}

#[test]
fn flat_ground_depth_is_h_fy_over_y_minus_cy() {
    // Full image (fs = 1): disparity d_j at row y must give metric depth h·f_y/(y − c_y).
    let (w, h) = (64usize, 20usize);
    let s = PlaneSet::default();
    let grid = CropGrid::full(w, h);
    let maps = plane_maps(&s, &[], &grid).unwrap();
    let k = Intrinsics::kitti(w, h);
    let heights = s.ground_heights_m(&[]).unwrap();
    for (j, &hm) in heights.iter().enumerate() {
        let i = 49 + j;
        for r in 0..h {
            let gy = grid.gy(r);
            // original-image row of this pixel: y − c_y = (gy/2)·H
            let y_minus_cy = gy / 2.0 * h as f64;
            let idx = maps.row_range(i, r).start + 5;
            if gy >= 1e-7 {
                assert_eq!(maps.mask[idx], 1.0);
                let depth = 0.54 * k.fx / maps.disp[idx] as f64;
                let want = hm * k.fy / y_minus_cy;
                assert!(
                    (depth - want).abs() / want < 1e-6,
                    "row {r}: {depth} vs {want}"
                );
            } else {
                assert_eq!(maps.mask[idx], 0.0);
                assert!(maps.disp[idx] < 1e-5);
            }
        }
    }
    // vertical planes are constant over the image, mask 1
    let rr = maps.row_range(10, 7);
    assert!(maps.disp[rr.clone()]
        .iter()
        .all(|&v| v == maps.disp[10 * h * w]));
    assert!(maps.mask[rr].iter().all(|&v| v == 1.0));
}

#[test]
fn crop_scales_ground_depth_by_fs_and_keeps_the_original_horizon() {
    let (w, h) = (32usize, 16usize);
    let s = PlaneSet::default();
    let grid = CropGrid::from_crop(w, h, 0.5, 0.2, 0.3).unwrap();
    let maps = plane_maps(&s, &[], &grid).unwrap();
    let hnet = s.ground_height_net(4, 0.0);
    for r in 0..h {
        let gy = grid.gy(r);
        let idx = maps.row_range(49 + 4, r).start;
        assert_eq!(maps.mask[idx], if gy >= 1e-7 { 1.0 } else { 0.0 });
        if gy > 1e-7 {
            let z = 0.1 * 0.58 * w as f64 / maps.disp[idx] as f64;
            let want = 0.5 * hnet * 1.92 / (gy / 2.0);
            assert!((z - want).abs() / want < 1e-6);
        }
    }
    // the rows at/above gy = 0 are masked: the crop spans gy ∈ [-0.2, 0.8]
    assert_eq!(maps.mask[maps.row_range(49, 0).start], 0.0);
    assert!((hnet * STEREO_SCALE_FACTOR - (1.0 + 4.0 / 13.0)).abs() < 1e-12);
}
