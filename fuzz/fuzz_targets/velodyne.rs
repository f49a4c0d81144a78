//! Velodyne decoding and projection with a fixed KITTI-like camera (must never panic).
#![no_main]

use libfuzzer_sys::fuzz_target;
use planedepth_core::kitti::{decode_points, velodyne_depth_map, VeloProjection};

fuzz_target!(|data: &[u8]| {
    if let Ok(pts) = decode_points(data, "fuzz") {
        assert_eq!(pts.len() * 16, data.len());
        let proj = VeloProjection {
            p: [
                [609.0, -721.0, 0.0, 44.0],
                [172.0, 0.0, -721.0, 0.2],
                [1.0, 0.0, 0.0, 0.003],
            ],
            width: 64,
            height: 32,
        };
        let d = velodyne_depth_map(&proj, &pts);
        assert!(d.data.iter().all(|&v| v >= 0.0 && !v.is_nan()));
    }
});
