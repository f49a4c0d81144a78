//! KITTI velodyne scans (`velodyne_points/data/NNNNNNNNNN.bin`): little-endian float32 × 4
//! per point, (x forward, y left, z up, reflectance), as monodepth2's `load_velodyne_points`.

use crate::{Error, Result};

/// Decodes a velodyne scan into `[x, y, z, reflectance]` points. A byte count that is not a
/// multiple of 16 (a truncated file) is an error naming `what`.
pub fn decode_points(bytes: &[u8], what: &str) -> Result<Vec<[f32; 4]>> {
    Ok(iter_points(bytes, what)?.collect())
}

/// Like [`decode_points`] but yields the points without collecting them (same size check).
pub fn iter_points<'a>(
    bytes: &'a [u8],
    what: &str,
) -> Result<impl ExactSizeIterator<Item = [f32; 4]> + 'a> {
    if bytes.len() % 16 != 0 {
        return Err(Error::Parse {
            what: what.to_string(),
            msg: format!(
                "velodyne file size {} bytes is not a multiple of 16 (4 float32 per point); truncated?",
                bytes.len()
            ),
        });
    }
    Ok(bytes.chunks_exact(16).map(|c| {
        let f = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
        [f(0), f(4), f(8), f(12)]
    }))
}
