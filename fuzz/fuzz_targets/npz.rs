//! `.npz` (zip of `.npy`) decoding as `eval` reads it (must never panic).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(entries) = planedepth_io::store::decode_npz(data, "fuzz") {
        for (_, a) in entries {
            let _ = planedepth_io::image::as_2d(a, "fuzz");
        }
    }
});
