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

#[test]
fn density_one_hot_component_gives_its_laplace_profile() {
    use planedepth_core::mixture::compose_density;
    let maps = plane_maps(&PlaneSet::default(), &[], &CropGrid::full(640, 2)).unwrap();
    let hw = 1280;
    let k = 30usize;
    let mut logits = vec![-500f32; 63 * hw];
    logits[k * hw..(k + 1) * hw].fill(500.0);
    let sigma = vec![0.25f32; 63 * hw];
    let c = compose_density(&logits, &sigma, &maps, 49).unwrap();
    // row 0 (above the horizon): only vertical planes; p_i ∝ exp(−|D_i − D_k|/σ)
    let depth = |i: usize| 0.1 * 0.58 * 640.0 / maps.disp[i * hw] as f64;
    let p: Vec<f64> = (0..49)
        .map(|i| (-(depth(i) - depth(k)).abs() / 0.25).exp())
        .collect();
    let z: f64 = p.iter().sum();
    let dhat: f64 = (0..49).map(|i| p[i] * depth(i)).sum::<f64>() / z;
    assert!(((c.confidence[0] as f64) - 1.0 / z).abs() < 1e-6);
    assert!(((c.disp[0] as f64) - 37.12 / dhat).abs() < 1e-4 * 37.12 / dhat);
    assert_eq!((c.argmax[0], c.ground_prob[0]), (k as u32, 0.0));
}

#[test]
fn pruned_density_is_identical_to_naive_on_a_peaked_image() {
    use planedepth_core::mixture::{compose_density, compose_density_naive};
    let maps = plane_maps(&PlaneSet::default(), &[], &CropGrid::full(96, 8)).unwrap();
    let hw = 96 * 8;
    let mut state = 7u64;
    let mut next = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
        ((state >> 40) as f32) / (1u64 << 24) as f32
    };
    // trained-network-like: one dominant plane per pixel, small σ
    let mut logits: Vec<f32> = (0..63 * hw).map(|_| next() * 4.0).collect();
    for p in 0..hw {
        logits[(p * 7 % 63) * hw + p] += 12.0;
    }
    let sigma: Vec<f32> = (0..63 * hw).map(|_| 0.01 + next() * 0.2).collect();
    let a = compose_density(&logits, &sigma, &maps, 49).unwrap();
    let b = compose_density_naive(&logits, &sigma, &maps, 49).unwrap();
    assert_eq!(a, b);
}

#[test]
fn row_constant_planes_compose_identically() {
    use planedepth_core::mixture::compose_official_rows;
    use planedepth_core::planes::plane_rows;
    let set = PlaneSet::default();
    let grid = CropGrid::from_crop(33, 9, 0.6, 0.1, 0.2).unwrap();
    let res: Vec<f32> = (0..63)
        .map(|i| ((i * 37) % 97) as f32 / 97.0 - 0.5)
        .collect();
    let rows = plane_rows(&set, &res, &grid).unwrap();
    let maps = plane_maps(&set, &res, &grid).unwrap();
    assert_eq!(rows.to_maps(), maps);
    let hw = 33 * 9;
    let logits: Vec<f32> = (0..63 * hw)
        .map(|i| ((i * 7919) % 1013) as f32 / 50.0 - 10.0)
        .collect();
    let sigma: Vec<f32> = (0..63 * hw)
        .map(|i| ((i * 104729) % 997) as f32 / 900.0)
        .collect();
    let a = compose_official(&logits, &sigma, &maps, 49).unwrap();
    let b = compose_official_rows(&logits, &sigma, &rows, 49).unwrap();
    assert_eq!(a, b);
    assert!(compose_official_rows(&logits[1..], &sigma, &rows, 49).is_err());
}
