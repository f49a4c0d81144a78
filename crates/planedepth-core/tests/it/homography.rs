//! Plane homographies (paper Eq. homography): analytic cases and validity.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix3, Rotation3, Vector3};
use planedepth_core::camera::Intrinsics;
use planedepth_core::homography::{plane_homography, PlaneWarp};

#[test]
fn fronto_parallel_plane_under_x_translation_shifts_by_b_fx_over_delta() {
    let k = Intrinsics::kitti(640, 192);
    let (b, delta) = (0.54, 12.5);
    // the second camera sits at +B on x: w' = w − (B, 0, 0)
    let w = PlaneWarp::new(
        k,
        Matrix3::identity(),
        Vector3::new(-b, 0.0, 0.0),
        Vector3::z(),
        delta,
    )
    .unwrap();
    let shift = b * k.fx / delta;
    for &(x, y) in &[(0.0, 0.0), (320.0, 96.0), (639.0, 191.0), (17.5, 150.25)] {
        let (u, v) = w.map(x, y).unwrap();
        assert!((u - (x - shift)).abs() < 1e-9 && (v - y).abs() < 1e-9);
    }
}

#[test]
fn identity_pose_gives_identity_homography() {
    let k = Intrinsics::kitti(64, 20);
    let h = plane_homography(
        &k,
        &Matrix3::identity(),
        &Vector3::zeros(),
        &Vector3::y(),
        1.5,
    )
    .unwrap();
    assert!((h - Matrix3::identity()).norm() < 1e-12);
    assert!(plane_homography(
        &k,
        &Matrix3::identity(),
        &Vector3::zeros(),
        &Vector3::y(),
        0.0
    )
    .is_err());
}

#[test]
fn ground_plane_rays_above_the_horizon_are_invalid() {
    let k = Intrinsics::kitti(64, 20);
    let w = PlaneWarp::new(
        k,
        Matrix3::identity(),
        Vector3::new(0.0, 0.0, -1.0),
        Vector3::y(),
        1.5,
    )
    .unwrap();
    assert!(w.map(30.0, 5.0).is_none()); // above c_y = 10: the ray never meets the ground
    assert!(w.map(30.0, 10.0).is_none()); // on the horizon
    assert!(w.map(30.0, 15.0).is_some());
    // a forward motion so large that the ground point ends behind the second camera
    let z = 1.5 * k.fy / 5.0; // depth of row 15
    let far = PlaneWarp::new(
        k,
        Matrix3::identity(),
        Vector3::new(0.0, 0.0, -(z + 1.0)),
        Vector3::y(),
        1.5,
    )
    .unwrap();
    assert!(far.map(30.0, 15.0).is_none());
}

#[test]
fn homography_agrees_with_projecting_plane_points() {
    let k = Intrinsics::kitti(64, 20);
    let r = Rotation3::from_euler_angles(0.03, -0.02, 0.05).into_inner();
    let t = Vector3::new(0.2, -0.1, 0.5);
    let n = Vector3::new(0.1, 0.8, 0.3).normalize();
    let w = PlaneWarp::new(k, r, t, n, 2.0).unwrap();
    // a point on the plane nᵀp = 2
    for p in [Vector3::new(0.5, 2.0, 3.0), Vector3::new(-1.0, 1.0, 6.0)] {
        let p = p + n * (2.0 - n.dot(&p));
        let q1 = k.matrix() * p;
        let q2 = k.matrix() * (r * p + t);
        let (u, v) = w.map(q1.x / q1.z, q1.y / q1.z).unwrap();
        assert!((u - q2.x / q2.z).abs() < 1e-9 && (v - q2.y / q2.z).abs() < 1e-9);
        let (x, y) = w.map_back(u, v).unwrap();
        assert!((x - q1.x / q1.z).abs() < 1e-9 && (y - q1.y / q1.z).abs() < 1e-9);
    }
}
