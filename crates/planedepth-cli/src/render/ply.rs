//! Coloured point clouds as binary little-endian PLY (readable by Open3D, MeshLab,
//! CloudCompare): vertices `x y z` (float32, metres, camera frame: x right, y down,
//! z forward) and `red green blue` (uchar).

use std::io::Write;

/// One coloured 3-D point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// Position in metres, camera frame.
    pub xyz: [f32; 3],
    /// Colour.
    pub rgb: [u8; 3],
}

/// Writes `points` as a binary little-endian PLY file; `comment` goes into the header.
pub fn write_ply<W: Write>(w: &mut W, points: &[Point], comment: &str) -> std::io::Result<()> {
    let comment = comment.replace(['\n', '\r'], " ");
    write!(
        w,
        "ply\nformat binary_little_endian 1.0\ncomment {comment}\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
        points.len()
    )?;
    let mut buf = Vec::with_capacity(points.len() * 15);
    for p in points {
        for c in p.xyz {
            buf.extend_from_slice(&c.to_le_bytes());
        }
        buf.extend_from_slice(&p.rgb);
    }
    w.write_all(&buf)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_and_body_sizes() {
        let pts = [Point {
            xyz: [1.0, -2.0, 3.5],
            rgb: [1, 2, 3],
        }; 2];
        let mut v = Vec::new();
        write_ply(&mut v, &pts, "test\nx").unwrap();
        let text = String::from_utf8_lossy(&v);
        let end = text.find("end_header\n").unwrap() + "end_header\n".len();
        assert!(text.contains("element vertex 2\n"));
        assert!(text.contains("comment test x\n"));
        assert_eq!(v.len() - end, 30);
        assert_eq!(&v[end..end + 4], &1.0f32.to_le_bytes());
        assert_eq!(&v[end + 12..end + 15], &[1, 2, 3]);
    }
}
