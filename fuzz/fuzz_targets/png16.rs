//! 16-bit PNG decoding plus the improved-GT conversion, as `export-gt --source improved`
//! reads it (must never panic).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(png) = planedepth_io::image::decode_png16(data, "fuzz") {
        let d = planedepth_core::kitti::improved_depth(&png.data, png.width, png.height, 256.0)
            .expect("sizes agree");
        assert_eq!(d.data.len(), png.width * png.height);
    }
});
