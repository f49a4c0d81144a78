//! Property tests (proptest) over random crops, poses, logits and σ.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Rotation3, Vector3};
use planedepth_core::camera::Intrinsics;
use planedepth_core::homography::PlaneWarp;
use planedepth_core::mixture::{compose_density, compose_density_naive, compose_official};
use planedepth_core::planes::{plane_maps, PlaneMaps, PlaneSet};
use planedepth_core::rectify::{rectified_ground_normal, rectify_plane, rectify_pose, CropGrid};
use proptest::prelude::*;

const W: usize = 7;
const H: usize = 5;

fn maps_for(fs: f64, gx0: f64, gy0: f64, res: &[f32]) -> PlaneMaps {
    let grid = CropGrid::from_crop(W, H, fs, gx0, gy0).unwrap();
    plane_maps(&PlaneSet::default(), res, &grid).unwrap()
}

/// f64 reference of the official rule at one pixel.
fn official_f64(l: &[f32], s: &[f32], d: &[f32], m: &[f32]) -> f64 {
    let lm: Vec<f64> = l
        .iter()
        .zip(m)
        .map(|(&l, &m)| l as f64 * m as f64)
        .collect();
    let mx = lm.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let w: Vec<f64> = (0..l.len())
        .map(|i| (lm[i] - mx).exp() * m[i] as f64 / (s[i] as f64).clamp(0.01, 1.0))
        .collect();
    let z: f64 = w.iter().sum();
    w.iter().zip(d).map(|(&w, &d)| w * d as f64).sum::<f64>() / z
}

fn pixel(buf: &[f32], hw: usize, p: usize) -> Vec<f32> {
    (0..63).map(|i| buf[i * hw + p]).collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn rectified_ground_normal_is_closed_form(fs in 0.2f64..1.5, gx0 in -0.8f64..0.8, gy0 in -0.8f64..0.8) {
        let g = CropGrid::from_crop(W, H, fs, gx0, gy0).unwrap();
        let (n, s) = rectify_plane(&g.rc(), &Vector3::y(), 1.0).unwrap();
        let (n2, s2) = rectified_ground_normal(fs, gy0, 1.92);
        prop_assert!((n - n2).norm() < 1e-12 && (s - s2).abs() < 1e-12);
        prop_assert!((n.norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn rectified_pose_relation(fs in 0.2f64..1.5, gx0 in -0.8f64..0.8, gy0 in -0.8f64..0.8,
                               a in -0.1f64..0.1, b in -0.1f64..0.1, c in -0.1f64..0.1,
                               tx in -1.0f64..1.0, tz in -1.0f64..1.0,
                               px in -5.0f64..5.0, pz in 1.0f64..40.0) {
        let rc = CropGrid::from_crop(W, H, fs, gx0, gy0).unwrap().rc();
        let r = Rotation3::from_euler_angles(a, b, c).into_inner();
        let t = Vector3::new(tx, 0.05, tz);
        let (rt, tt) = rectify_pose(&rc, &r, &t).unwrap();
        let w = Vector3::new(px, 1.0, pz);
        prop_assert!((rc * (r * w + t) - (rt * (rc * w) + tt)).norm() < 1e-9);
    }

    #[test]
    fn homography_round_trip(a in -0.1f64..0.1, b in -0.1f64..0.1, tx in -0.6f64..0.6,
                             tz in -0.5f64..0.5, delta in 0.5f64..30.0,
                             x in 0.0f64..63.0, y in 0.0f64..19.0) {
        let k = Intrinsics::kitti(64, 20);
        let r = Rotation3::from_euler_angles(a, b, 0.0).into_inner();
        let w = PlaneWarp::new(k, r, Vector3::new(tx, 0.0, tz), Vector3::z(), delta).unwrap();
        if let Some((u, v)) = w.map(x, y) {
            let hp = w.h * Vector3::new(x, y, 1.0);
            prop_assert!((hp.x / hp.z - u).abs() < 1e-6 && (hp.y / hp.z - v).abs() < 1e-6);
            let (bx, by) = w.map_back(u, v).unwrap();
            prop_assert!((bx - x).abs() < 1e-6 && (by - y).abs() < 1e-6);
        }
    }

    #[test]
    fn official_rule_matches_f64_and_stays_in_range(
        fs in 0.3f64..1.0, gy0 in -0.6f64..0.6,
        res in proptest::collection::vec(-0.49f32..0.49, 63),
        scale in 0.1f32..80.0,
        seed in any::<u64>(),
    ) {
        let maps = maps_for(fs, 0.1, gy0, &res);
        let hw = W * H;
        let mut rng = seed;
        let mut next = || { rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); ((rng >> 40) as f32) / (1u64 << 24) as f32 };
        let logits: Vec<f32> = (0..63 * hw).map(|_| (next() - 0.5) * scale).collect();
        let sigma: Vec<f32> = (0..63 * hw).map(|_| next() * 1.1).collect();
        let c = compose_official(&logits, &sigma, &maps, 49).unwrap();
        for p in 0..hw {
            let (l, s, d, m) = (pixel(&logits, hw, p), pixel(&sigma, hw, p), pixel(&maps.disp, hw, p), pixel(&maps.mask, hw, p));
            let want = official_f64(&l, &s, &d, &m);
            prop_assert!(((c.disp[p] as f64) - want).abs() <= 2e-5 * want, "{} vs {want}", c.disp[p]);
            let valid: Vec<f32> = d.iter().zip(&m).filter(|(_, &m)| m > 0.0).map(|(&d, _)| d).collect();
            let lo = valid.iter().cloned().fold(f32::INFINITY, f32::min);
            let hi = valid.iter().cloned().fold(0.0, f32::max);
            prop_assert!(c.disp[p] >= lo * 0.99999 && c.disp[p] <= hi * 1.00001);
            prop_assert!((0.0..=1.0).contains(&c.ground_prob[p]));
            prop_assert!(c.confidence[p] * valid.len() as f32 >= 0.99999 && c.confidence[p] <= 1.0 + 1e-6);
            prop_assert!(m[c.argmax[p] as usize] > 0.0);
        }
        // adding a constant to every logit changes nothing where all planes are valid
        let shifted: Vec<f32> = logits.iter().map(|&l| l + 3.0).collect();
        let c2 = compose_official(&shifted, &sigma, &maps, 49).unwrap();
        for p in 0..hw {
            if (0..63).all(|i| maps.mask[i * hw + p] > 0.0) {
                prop_assert!((c2.disp[p] - c.disp[p]).abs() <= 1e-4 * c.disp[p]);
            }
        }
    }

    #[test]
    fn pruned_density_equals_naive(
        fs in 0.3f64..1.0, gy0 in -0.6f64..0.6,
        scale in 0.1f32..40.0, smax in 0.02f32..1.0,
        seed in any::<u64>(),
    ) {
        let maps = maps_for(fs, -0.1, gy0, &[]);
        let hw = W * H;
        let mut rng = seed;
        let mut next = || { rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); ((rng >> 40) as f32) / (1u64 << 24) as f32 };
        let logits: Vec<f32> = (0..63 * hw).map(|_| (next() - 0.5) * scale).collect();
        let sigma: Vec<f32> = (0..63 * hw).map(|_| next() * smax).collect();
        let a = compose_density(&logits, &sigma, &maps, 49).unwrap();
        let b = compose_density_naive(&logits, &sigma, &maps, 49).unwrap();
        prop_assert_eq!(a, b);
    }
}
