//! Official composition: analytic cases (one-hot logits, masked planes, stability).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use planedepth_core::mixture::{compose_official, Composition};
use planedepth_core::planes::{plane_maps, PlaneMaps, PlaneSet};
use planedepth_core::rectify::CropGrid;

fn maps_tiny() -> PlaneMaps {
    plane_maps(&PlaneSet::default(), &[], &CropGrid::full(8, 6)).unwrap()
}

fn at(c: &Composition, r: usize, col: usize) -> (f32, f32, f32, u32) {
    let i = r * c.width + col;
    (c.disp[i], c.ground_prob[i], c.confidence[i], c.argmax[i])
}

#[test]
fn one_hot_logits_give_that_planes_disparity() {
    let maps = maps_tiny();
    let hw = 48;
    for k in [0usize, 17, 48] {
        let mut logits = vec![0f32; 63 * hw];
        logits[k * hw..(k + 1) * hw].fill(200.0);
        let sigma = vec![0.5f32; 63 * hw];
        let c = compose_official(&logits, &sigma, &maps, 49).unwrap();
        let (d, g, conf, a) = at(&c, 4, 3);
        assert_eq!(d, maps.disp[k * hw]);
        assert_eq!((g, conf, a), (0.0, 1.0, k as u32));
    }
    // a ground plane one-hot below the horizon
    let k = 49 + 5;
    let mut logits = vec![0f32; 63 * hw];
    logits[k * hw..(k + 1) * hw].fill(1000.0);
    let sigma = vec![1f32; 63 * hw];
    let c = compose_official(&logits, &sigma, &maps, 49).unwrap();
    let (d, g, _, a) = at(&c, 5, 0);
    assert_eq!(d, maps.disp[k * hw + 5 * 8]);
    assert_eq!((g, a), (1.0, k as u32));
    // above the horizon that plane is masked: its logit becomes 0 and its weight 0
    let (_, g, _, a) = at(&c, 0, 0);
    assert_eq!(g, 0.0);
    assert!(a < 49);
}

#[test]
fn masked_planes_get_zero_weight_and_uniform_logits_average() {
    let maps = maps_tiny();
    let hw = 48;
    let logits = vec![0.3f32; 63 * hw];
    let sigma = vec![0.2f32; 63 * hw];
    let c = compose_official(&logits, &sigma, &maps, 49).unwrap();
    // row 0 is above the horizon: only the 49 vertical planes count, uniformly
    let mean_v: f64 = (0..49).map(|i| maps.disp[i * hw] as f64).sum::<f64>() / 49.0;
    let (d, g, conf, _) = at(&c, 0, 2);
    assert!((d as f64 - mean_v).abs() / mean_v < 1e-6);
    assert_eq!(g, 0.0);
    assert!((conf - 1.0 / 49.0).abs() < 1e-6);
    // last row: all 63 planes valid, ground share 14/63
    let (_, g, conf, _) = at(&c, 5, 2);
    assert!((g - 14.0 / 63.0).abs() < 1e-6);
    assert!((conf - 1.0 / 63.0).abs() < 1e-6);
}

#[test]
fn sigma_is_clamped_and_large_logits_are_stable() {
    let maps = maps_tiny();
    let hw = 48;
    let mut logits = vec![-1e30f32; 63 * hw];
    logits[..2 * hw].fill(1e30);
    // σ below the clamp: both planes at 0.01 → equal weights
    let mut sigma = vec![1f32; 63 * hw];
    sigma[..hw].fill(1e-9);
    sigma[hw..2 * hw].fill(0.01);
    let c = compose_official(&logits, &sigma, &maps, 49).unwrap();
    let want = 0.5 * (maps.disp[0] + maps.disp[hw]);
    for &d in &c.disp {
        assert!((d - want).abs() / want < 1e-6 && d.is_finite());
    }
    assert!(compose_official(&logits[1..], &sigma, &maps, 49).is_err());
    assert!(compose_official(&logits, &sigma, &maps, 64).is_err());
}
