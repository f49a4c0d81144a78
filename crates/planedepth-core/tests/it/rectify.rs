//! R_C rectification: analytic cases of paper Eqs. Rc, ground_planes_rc, dn_Dn_Rn_tn and the
//! supplement's derivation.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix3, Vector3};
use planedepth_core::camera::Intrinsics;
use planedepth_core::rectify::{
    rc_pixels, rectified_ground_normal, rectify_plane, rectify_pose, CropGrid,
};

#[test]
fn full_image_and_centred_unscaled_crop_give_identity() {
    assert_eq!(CropGrid::full(640, 192).rc(), Matrix3::identity());
    let g = CropGrid::from_crop(64, 20, 1.0, 0.0, 0.0).unwrap();
    assert_eq!((g.fs(), g.gx0(), g.gy0()), (1.0, 0.0, 0.0));
    assert_eq!(g.rc(), Matrix3::identity());
    let (n, d) = rectify_plane(&g.rc(), &Vector3::y(), 1.5).unwrap();
    assert_eq!((n, d), (Vector3::y(), 1.5));
}

#[test]
fn normalised_rc_equals_the_pixel_form() {
    // original image 1242×375 with KITTI intrinsics; crop centred at pixel (px, py)
    let (wo, ho) = (1242usize, 375usize);
    let k = Intrinsics::kitti(wo, ho);
    let g = CropGrid::from_crop(640, 192, 0.4, 0.3, 0.25).unwrap();
    let px = k.cx + g.gx0() / 2.0 * wo as f64;
    let py = k.cy + g.gy0() / 2.0 * ho as f64;
    let diff = g.rc() - rc_pixels(&k, 0.4, px, py);
    assert!(diff.norm() < 1e-12, "{diff}");
}

#[test]
fn rectified_normals_match_the_supplement_closed_form() {
    let k = Intrinsics::kitti(1242, 375);
    for &(fs, gx0, gy0) in &[(0.5, 0.1, 0.3), (0.34, -0.6, -0.2), (0.69, 0.0, 0.45)] {
        let g = CropGrid::from_crop(640, 192, fs, gx0, gy0).unwrap();
        let py = k.cy + gy0 / 2.0 * 375.0;
        // supplement Eq. normals_rc: (0, 1, (p_y − c_y)/(f_y f_s)) / norm
        let b = (py - k.cy) / (k.fy * fs);
        let want = Vector3::new(0.0, 1.0, b) / (1.0 + b * b).sqrt();
        let (n, delta) = rectify_plane(&g.rc(), &Vector3::y(), 1.0).unwrap();
        assert!((n - want).norm() < 1e-12);
        assert!((delta - 1.0 / (1.0 + b * b).sqrt()).abs() < 1e-12);
        let (n2, s) = rectified_ground_normal(fs, gy0, 1.92);
        assert!((n2 - want).norm() < 1e-12 && (s - delta).abs() < 1e-12);
        // vertical planes keep their normal, distances scale by fs
        let (nv, dv) = rectify_plane(&g.rc(), &Vector3::z(), 10.0).unwrap();
        assert!((nv - Vector3::z()).norm() < 1e-12 && (dv - 10.0 * fs).abs() < 1e-12);
    }
}

#[test]
fn rc_maps_world_points_as_the_supplement_derives() {
    // P̃ = (P − P_c)/f_s + S/2, D̃ = f_s·D and w̃ = D̃ K⁻¹ P̃ must equal R_C·w.
    let (w, h) = (1242.0, 375.0);
    let k = Intrinsics::kitti(1242, 375);
    let (fs, px, py) = (0.5, 800.0, 250.0);
    let rc = rc_pixels(&k, fs, px, py);
    for p in [Vector3::new(1.0, 1.2, 8.0), Vector3::new(-3.0, 0.4, 20.0)] {
        let q = k.matrix() * p;
        let (x, y, depth) = (q.x / q.z, q.y / q.z, p.z);
        let xt = (x - px) / fs + w / 2.0;
        let yt = (y - py) / fs + h / 2.0;
        let wt = k.inverse() * Vector3::new(xt, yt, 1.0) * (fs * depth);
        assert!((wt - rc * p).norm() < 1e-9, "{wt} vs {}", rc * p);
    }
}

#[test]
fn rectified_pose_satisfies_the_two_view_relation() {
    let rc = CropGrid::from_crop(64, 20, 0.6, -0.2, 0.35).unwrap().rc();
    let r = nalgebra::Rotation3::from_euler_angles(0.02, -0.03, 0.01).into_inner();
    let t = Vector3::new(-0.1, 0.01, 0.2);
    let (rt, tt) = rectify_pose(&rc, &r, &t).unwrap();
    for w in [Vector3::new(1.0, 2.0, 9.0), Vector3::new(-4.0, 0.5, 30.0)] {
        // R_C w^r = R̃ R_C w + t̃ with w^r = R w + t
        let lhs = rc * (r * w + t);
        let rhs = rt * (rc * w) + tt;
        assert!((lhs - rhs).norm() < 1e-12);
    }
    // t̃ is R_C·t, not zero (the official code's PoseNet path leaves it 0)
    assert!((tt - rc * t).norm() < 1e-15 && tt.norm() > 0.0);
}

#[test]
fn grids_resize_crop_from_buffer_and_flip() {
    let g = CropGrid::resize_crop(20, 12, 5, 4, 8, 6).unwrap();
    let buf = g.grid();
    assert!((buf[0] as f64 - (-1.0 + 2.0 * 5.0 / 19.0)).abs() < 1e-7);
    assert!((buf[48 + 47] as f64 - (-1.0 + 2.0 * 9.0 / 11.0)).abs() < 1e-7);
    let back = CropGrid::from_grid(&buf, 8, 6).unwrap();
    assert!((back.fs() - g.fs()).abs() < 1e-6 && (back.gy0() - g.gy0()).abs() < 1e-6);
    assert!(CropGrid::from_grid(&buf[1..], 8, 6).is_err());
    assert!(CropGrid::resize_crop(20, 12, 15, 4, 8, 6).is_err());
    assert!(CropGrid::from_crop(8, 6, 0.0, 0.0, 0.0).is_err());
    // flipped grid: x negated, W axis reversed
    let f = g.flipped().grid();
    for c in 0..8 {
        assert!((f[c] + buf[7 - c]).abs() < 1e-7);
    }
    assert_eq!(&f[48..], &buf[48..]);
}
