//! A photo's focal length from its EXIF block (the TIFF structure the `image` crate hands
//! out: `II*\0` or `MM\0*`, then IFD0 and its Exif sub-IFD), as a 35 mm-equivalent focal
//! length for [`planedepth::Camera::Focal35mm`].
//!
//! Two sources, in this order: `FocalLengthIn35mmFilm` (0xA405); else `FocalLength`
//! (0x920A, mm) with the sensor's size from `FocalPlaneXResolution`/`YResolution`
//! (0xA20E/0xA20F, pixels per unit), `FocalPlaneResolutionUnit` (0xA210: 2 inch, 3 cm,
//! 4 mm, 5 µm; 2 when absent) and the pixel dimensions (`PixelXDimension`/`YDimension`,
//! 0xA002/0xA003, else the image's own): `f35 = f · 43.27 / sensor diagonal (mm)`. Every
//! read is bounds-checked: a truncated block, an offset past its end, a zero or
//! non-finite value give `None` (no focal length), never a panic.

use planedepth::camera::{FULL_FRAME_DIAGONAL_MM, MAX_FOCAL_35MM};

/// Where a focal length came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Source {
    /// `FocalLengthIn35mmFilm`.
    Film35,
    /// `FocalLength` with the focal-plane resolution (the sensor's size).
    FocalPlane,
}

impl Source {
    /// The EXIF tags, in words.
    pub fn tags(self) -> &'static str {
        match self {
            Source::Film35 => "EXIF FocalLengthIn35mmFilm",
            Source::FocalPlane => "EXIF FocalLength and FocalPlaneXResolution",
        }
    }
}

/// A 35 mm-equivalent focal length (millimetres) and its source.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Focal {
    /// 35 mm-equivalent focal length, millimetres.
    pub f35_mm: f64,
    /// Which tags gave it.
    pub source: Source,
}

const EXIF_IFD: u16 = 0x8769;
const FOCAL_35MM: u16 = 0xA405;
const FOCAL_LENGTH: u16 = 0x920A;
const PLANE_X_RES: u16 = 0xA20E;
const PLANE_Y_RES: u16 = 0xA20F;
const PLANE_UNIT: u16 = 0xA210;
const PIXEL_X: u16 = 0xA002;
const PIXEL_Y: u16 = 0xA003;

/// One IFD entry: type, count and the 4 value-or-offset bytes.
#[derive(Debug, Clone, Copy)]
struct Entry {
    kind: u16,
    count: u32,
    value: [u8; 4],
}

struct Tiff<'a> {
    data: &'a [u8],
    little: bool,
}

impl Tiff<'_> {
    fn u16_at(&self, at: usize) -> Option<u16> {
        let b: [u8; 2] = self.data.get(at..at.checked_add(2)?)?.try_into().ok()?;
        Some(if self.little {
            u16::from_le_bytes(b)
        } else {
            u16::from_be_bytes(b)
        })
    }

    fn u32_of(&self, b: [u8; 4]) -> u32 {
        if self.little {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        }
    }

    fn u32_at(&self, at: usize) -> Option<u32> {
        let b: [u8; 4] = self.data.get(at..at.checked_add(4)?)?.try_into().ok()?;
        Some(self.u32_of(b))
    }

    /// The entries of the IFD at `offset` (at most as many as fit in the block).
    fn ifd(&self, offset: usize) -> Option<Vec<(u16, Entry)>> {
        let n = self.u16_at(offset)? as usize;
        let mut out = Vec::with_capacity(n.min(self.data.len() / 12));
        for i in 0..n {
            let at = offset + 2 + 12 * i;
            let (Some(tag), Some(kind), Some(count)) =
                (self.u16_at(at), self.u16_at(at + 2), self.u32_at(at + 4))
            else {
                break; // a truncated IFD: keep the entries read so far
            };
            let Some(value) = self.data.get(at + 8..at + 12) else {
                break;
            };
            let value: [u8; 4] = value.try_into().ok()?;
            out.push((tag, Entry { kind, count, value }));
        }
        Some(out)
    }

    /// A SHORT (3) or LONG (4) value.
    fn integer(&self, e: &Entry) -> Option<u32> {
        if e.count < 1 {
            return None;
        }
        match e.kind {
            3 => Some(self.u16_at_bytes(e.value) as u32),
            4 => Some(self.u32_of(e.value)),
            _ => None,
        }
    }

    fn u16_at_bytes(&self, b: [u8; 4]) -> u16 {
        if self.little {
            u16::from_le_bytes([b[0], b[1]])
        } else {
            u16::from_be_bytes([b[0], b[1]])
        }
    }

    /// A RATIONAL (5) value, finite and above 0.
    fn rational(&self, e: &Entry) -> Option<f64> {
        if e.kind != 5 || e.count < 1 {
            return None;
        }
        let at = self.u32_of(e.value) as usize;
        let (num, den) = (self.u32_at(at)?, self.u32_at(at.checked_add(4)?)?);
        let v = num as f64 / den as f64;
        (den != 0 && v.is_finite() && v > 0.0).then_some(v)
    }
}

fn find(entries: &[(u16, Entry)], tag: u16) -> Option<&Entry> {
    entries.iter().find(|(t, _)| *t == tag).map(|(_, e)| e)
}

/// Millimetres per `FocalPlaneResolutionUnit`.
fn unit_mm(unit: u32) -> Option<f64> {
    match unit {
        2 => Some(25.4),
        3 => Some(10.0),
        4 => Some(1.0),
        5 => Some(1e-3),
        _ => None,
    }
}

/// The 35 mm-equivalent focal length of an EXIF block (`tiff`) of a `width × height`
/// image, or `None` when the block has none that makes sense.
pub fn focal(tiff: &[u8], width: usize, height: usize) -> Option<Focal> {
    let little = match tiff.get(..4)? {
        [0x49, 0x49, 42, 0] => true,
        [0x4D, 0x4D, 0, 42] => false,
        _ => return None,
    };
    let t = Tiff { data: tiff, little };
    let ifd0 = t.ifd(t.u32_at(4)? as usize)?;
    let exif_at = t.integer(find(&ifd0, EXIF_IFD)?)? as usize;
    let exif = t.ifd(exif_at)?;
    let ok = |f35: f64| (f35.is_finite() && f35 > 0.0 && f35 <= MAX_FOCAL_35MM).then_some(f35);
    if let Some(f35) = find(&exif, FOCAL_35MM).and_then(|e| t.integer(e)) {
        if let Some(f35_mm) = ok(f35 as f64) {
            return Some(Focal {
                f35_mm,
                source: Source::Film35,
            });
        }
    }
    let f_mm = t.rational(find(&exif, FOCAL_LENGTH)?)?;
    let x_res = t.rational(find(&exif, PLANE_X_RES)?)?;
    let y_res = find(&exif, PLANE_Y_RES)
        .and_then(|e| t.rational(e))
        .unwrap_or(x_res);
    let unit = match find(&exif, PLANE_UNIT) {
        Some(e) => unit_mm(t.integer(e)?)?,
        None => 25.4,
    };
    let dim = |tag: u16, own: usize| {
        find(&exif, tag)
            .and_then(|e| t.integer(e))
            .filter(|&v| v > 0)
            .map_or(own as f64, f64::from)
    };
    let (px, py) = (dim(PIXEL_X, width), dim(PIXEL_Y, height));
    let diagonal_mm = ((px / x_res * unit).powi(2) + (py / y_res * unit).powi(2)).sqrt();
    let f35_mm = ok(f_mm * FULL_FRAME_DIAGONAL_MM / diagonal_mm)?;
    Some(Focal {
        f35_mm,
        source: Source::FocalPlane,
    })
}

/// EXIF blocks built for tests (little-endian: IFD0 with the Exif pointer, then the Exif
/// IFD and the rationals' numbers).
#[doc(hidden)]
pub mod testing {
    /// A little-endian EXIF block whose Exif IFD holds `shorts` (tag, SHORT value) and
    /// `rationals` (tag, numerator, denominator).
    pub fn block(shorts: &[(u16, u16)], rationals: &[(u16, u32, u32)]) -> Vec<u8> {
        let mut t = b"II*\0".to_vec();
        t.extend(8u32.to_le_bytes());
        // IFD0 at 8: one entry, the Exif IFD pointer; the Exif IFD follows at 26.
        t.extend(1u16.to_le_bytes());
        t.extend(0x8769u16.to_le_bytes());
        t.extend(4u16.to_le_bytes());
        t.extend(1u32.to_le_bytes());
        t.extend(26u32.to_le_bytes());
        t.extend(0u32.to_le_bytes());
        let n = shorts.len() + rationals.len();
        let data_at = 26 + 2 + 12 * n + 4;
        t.extend((n as u16).to_le_bytes());
        for &(tag, v) in shorts {
            t.extend(tag.to_le_bytes());
            t.extend(3u16.to_le_bytes());
            t.extend(1u32.to_le_bytes());
            t.extend(v.to_le_bytes());
            t.extend(0u16.to_le_bytes());
        }
        for (i, &(tag, _, _)) in rationals.iter().enumerate() {
            t.extend(tag.to_le_bytes());
            t.extend(5u16.to_le_bytes());
            t.extend(1u32.to_le_bytes());
            t.extend(((data_at + 8 * i) as u32).to_le_bytes());
        }
        t.extend(0u32.to_le_bytes());
        for &(_, num, den) in rationals {
            t.extend(num.to_le_bytes());
            t.extend(den.to_le_bytes());
        }
        t
    }

    /// `block` as a JPEG APP1 segment (`FF E1`, length, `Exif\0\0`, the block).
    pub fn app1(block: &[u8]) -> Vec<u8> {
        let mut payload = b"Exif\0\0".to_vec();
        payload.extend_from_slice(block);
        let mut seg = vec![0xFF, 0xE1];
        seg.extend(((payload.len() + 2) as u16).to_be_bytes());
        seg.extend(payload);
        seg
    }
}

#[cfg(test)]
mod tests {
    use super::testing::block;
    use super::*;

    #[test]
    fn film_35mm_first_then_the_focal_plane() {
        let b = block(&[(FOCAL_35MM, 26)], &[(FOCAL_LENGTH, 50, 10)]);
        assert_eq!(
            focal(&b, 4000, 3000),
            Some(Focal {
                f35_mm: 26.0,
                source: Source::Film35
            })
        );
        // 5 mm on a 4000×3000 sensor of 1000 px/mm (4 × 3 mm, 5 mm diagonal): 43.27 mm.
        let b = block(
            &[(PLANE_UNIT, 4), (FOCAL_35MM, 0)],
            &[(FOCAL_LENGTH, 5, 1), (PLANE_X_RES, 1000, 1)],
        );
        let f = focal(&b, 4000, 3000).unwrap();
        assert_eq!(f.source, Source::FocalPlane);
        assert!((f.f35_mm - 43.27).abs() < 1e-9, "{f:?}");
        // The pixel dimensions of the block win over the image's (a resized copy).
        let b = block(
            &[(PLANE_UNIT, 4), (PIXEL_X, 4000), (PIXEL_Y, 3000)],
            &[(FOCAL_LENGTH, 5, 1), (PLANE_X_RES, 1000, 1)],
        );
        assert!((focal(&b, 400, 300).unwrap().f35_mm - 43.27).abs() < 1e-9);
    }

    #[test]
    fn hostile_blocks_give_none_and_never_panic() {
        let good = block(&[(FOCAL_35MM, 26)], &[(FOCAL_LENGTH, 50, 10)]);
        // Every truncation.
        for n in 0..good.len() {
            let _ = focal(&good[..n], 4000, 3000);
        }
        assert_eq!(focal(&good[..30], 4000, 3000), None);
        // Zero focal lengths, a zero denominator, a focal plane without resolution.
        assert_eq!(focal(&block(&[(FOCAL_35MM, 0)], &[]), 10, 10), None);
        let zero_den = block(&[], &[(FOCAL_LENGTH, 5, 0), (PLANE_X_RES, 1, 1)]);
        assert_eq!(focal(&zero_den, 10, 10), None);
        assert_eq!(focal(&block(&[], &[(FOCAL_LENGTH, 5, 1)]), 10, 10), None);
        let bad_unit = block(
            &[(PLANE_UNIT, 9)],
            &[(FOCAL_LENGTH, 5, 1), (PLANE_X_RES, 1, 1)],
        );
        assert_eq!(focal(&bad_unit, 10, 10), None);
        // Offsets past the end, anywhere.
        let mut wrong = good.clone();
        wrong[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
        assert_eq!(focal(&wrong, 10, 10), None);
        let mut wrong = good.clone();
        wrong[18..22].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
        assert_eq!(focal(&wrong, 10, 10), None);
        // An IFD that claims 65535 entries, a block that is not TIFF, a huge focal length.
        let mut many = good.clone();
        many[26..28].copy_from_slice(&u16::MAX.to_le_bytes());
        let _ = focal(&many, 10, 10);
        assert_eq!(focal(b"JFIF....", 10, 10), None);
        assert_eq!(focal(&block(&[(FOCAL_35MM, 60000)], &[]), 10, 10), None);
        // Random bytes after a valid header.
        let mut x: u32 = 12345;
        for _ in 0..2000 {
            let mut b = b"MM\0*".to_vec();
            for _ in 0..64 {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                b.push((x >> 16) as u8 % 40);
            }
            let _ = focal(&b, 10, 10);
        }
    }
}
