//! `.npy` decoding (must never panic); whatever decodes re-encodes and decodes to itself.
#![no_main]

use libfuzzer_sys::fuzz_target;
use planedepth_io::npy::{decode_f32, encode_f32};

fuzz_target!(|data: &[u8]| {
    if let Ok(a) = decode_f32(data, "fuzz") {
        assert_eq!(a.shape.iter().product::<usize>(), a.data.len());
        if let Ok(bytes) = encode_f32(&a.shape, &a.data) {
            let b = decode_f32(&bytes, "re-encoded").expect("re-encoded array decodes");
            assert_eq!(a.shape, b.shape);
            assert!(a
                .data
                .iter()
                .zip(&b.data)
                .all(|(x, y)| x.to_bits() == y.to_bits()));
        }
    }
});
