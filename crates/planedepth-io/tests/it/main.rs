//! planedepth-io's integration tests, one test binary with a module per format.

mod export_gt_le;
mod masks;
mod metrics_select;
mod npy;

/// An `.npy` file (version 1.0, as `np.save` writes it) with the given dtype, shape and raw
/// data bytes: the header padded so that the data starts at a multiple of 64 bytes.
fn npy_bytes(descr: &str, shape: &str, body: &[u8]) -> Vec<u8> {
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    out.extend(body);
    out
}
