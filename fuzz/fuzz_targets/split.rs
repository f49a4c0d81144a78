//! Split-list parsing (must never panic; every entry round-trips its frame name).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(entries) = planedepth_core::kitti::parse_split(text, "fuzz") {
            for e in entries {
                assert_eq!(e.frame_name().parse::<u32>().ok(), Some(e.frame));
                let _ = (e.date(), e.drive());
            }
        }
    }
});
