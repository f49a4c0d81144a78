//! `.npy` ground masks of every accepted dtype, and the error for the others.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use super::npy_bytes;
use planedepth_io::npy;

#[test]
fn npy_masks_of_each_dtype() {
    let want = vec![false, true, true, false];
    let (s, m) = npy::decode_mask(&npy_bytes("|b1", "(2, 2)", &[0, 1, 1, 0]), "m").unwrap();
    assert_eq!((s, m), (vec![2, 2], want.clone()));
    let (_, m) = npy::decode_mask(&npy_bytes("|u1", "(2, 2)", &[0, 255, 1, 0]), "m").unwrap();
    assert_eq!(m, want);
    let f4: Vec<u8> = [0.5f32, 0.51, 1.0, f32::NAN]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let (_, m) = npy::decode_mask(&npy_bytes("<f4", "(2, 2)", &f4), "m").unwrap();
    assert_eq!(m, want);
    let f8: Vec<u8> = [-1.0f64, 0.75, 2.0, 0.5]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let (_, m) = npy::decode_mask(&npy_bytes("<f8", "(2, 2)", &f8), "m").unwrap();
    assert_eq!(m, want);
    let e = npy::decode_mask(&npy_bytes("<i4", "(1,)", &[0; 4]), "masks/x.npy").unwrap_err();
    assert!(e.to_string().contains("masks/x.npy"), "{e}");
    assert!(
        e.to_string().contains("unsupported mask dtype '<i4'"),
        "{e}"
    );
    assert!(npy::decode_mask(&npy_bytes("|u1", "(2, 2)", &[0, 1, 1]), "m").is_err());
}
