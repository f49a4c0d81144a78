//! Calibration parsing plus the velodyne projection built from it (must never panic).
#![no_main]

use libfuzzer_sys::fuzz_target;
use planedepth_core::kitti::{Calib, Side, VeloProjection};

fuzz_target!(|data: &[u8]| {
    if let Ok(c) = Calib::parse_bytes(data, "fuzz") {
        let _ = c.numbers("P_rect_02", 12);
        // The same text as both files: exercises R/T and the S_rect size checks.
        if let Ok(p) = VeloProjection::from_calib(&c, &c, Side::Left) {
            let d = planedepth_core::kitti::velodyne_depth_map(&p, &[[1.0, 0.5, -0.5, 0.0]]);
            assert_eq!(d.data.len(), p.width * p.height);
        }
    }
});
