//! Little-endian `f32` byte views: an `.npy` `'<f4'` body read in place by the evaluation
//! ([`LeF32`], [`LeF32Rows`]: core's [`Pixels`] over bytes, so only the mask pixels are
//! ever decoded), and a velodyne depth map projected straight into the bytes of its `.npy`
//! file ([`velodyne_depth_le_with`], [`velodyne_clear_le`]), so `export-gt` never passes
//! over the whole map.

use planedepth_core::kitti::{velodyne_hits, VeloProjection, VeloScratch};
use planedepth_core::metrics::{push_set_bits, Pixels, ValidBits};

use crate::{Error, Result};

#[inline]
fn le_f32(c: &[u8]) -> f32 {
    f32::from_le_bytes([c[0], c[1], c[2], c[3]])
}

#[inline]
fn le_u32(c: &[u8]) -> u32 {
    u32::from_le_bytes([c[0], c[1], c[2], c[3]])
}

/// Little-endian `f32` values read in place from bytes (an `.npy` `'<f4'` body), which
/// saves decoding the whole array when only the mask pixels are needed.
#[derive(Debug, Clone, Copy)]
pub struct LeF32<'a>(pub &'a [u8]);

impl Pixels for LeF32<'_> {
    #[inline]
    fn count(&self) -> usize {
        self.0.len() / 4
    }
    #[inline]
    fn at(&self, i: usize) -> f32 {
        le_f32(&self.0[4 * i..4 * i + 4])
    }
    fn select(
        &self,
        start: usize,
        end: usize,
        keep: impl Fn(f32) -> bool,
        out: &mut [usize],
    ) -> usize {
        let mut k = 0;
        for (i, c) in (start..).zip(self.0[4 * start..4 * end].chunks_exact(4)) {
            out[k] = i;
            k += usize::from(keep(le_f32(c)));
        }
        k
    }
    fn select_valid(
        &self,
        start: usize,
        end: usize,
        valid: &ValidBits,
        out: &mut [usize],
    ) -> usize {
        select_le(&self.0[4 * start..4 * end], start, valid, out)
    }
}

/// A window of rows of a row-major image stored as little-endian `f32` bytes: `bytes`
/// holds the values with indices `first..first + bytes.len()/4` of an image of `count`
/// values (an `.npy` file read only at the rows an evaluation needs). Accessing a value
/// outside the window is a bug of the caller and panics.
#[derive(Debug, Clone, Copy)]
pub struct LeF32Rows<'a> {
    /// The bytes of the window.
    pub bytes: &'a [u8],
    /// Index of the first value in the window.
    pub first: usize,
    /// Number of values of the whole image.
    pub count: usize,
}

impl Pixels for LeF32Rows<'_> {
    #[inline]
    fn count(&self) -> usize {
        self.count
    }
    #[inline]
    fn at(&self, i: usize) -> f32 {
        let j = 4 * (i - self.first);
        le_f32(&self.bytes[j..j + 4])
    }
    fn select_valid(
        &self,
        start: usize,
        end: usize,
        valid: &ValidBits,
        out: &mut [usize],
    ) -> usize {
        let (a, b) = (4 * (start - self.first), 4 * (end - self.first));
        select_le(&self.bytes[a..b], start, valid, out)
    }
}

/// [`Pixels::select_valid`] over little-endian `f32` bytes, 64 bytes (16 values) at a time.
#[inline]
fn select_le(bytes: &[u8], base: usize, valid: &ValidBits, out: &mut [usize]) -> usize {
    if valid.is_empty() {
        return 0;
    }
    let (mut k, mut i) = (0usize, base);
    let mut chunks = bytes.chunks_exact(64);
    for c in &mut chunks {
        push_set_bits(valid.mask(c.chunks_exact(4).map(le_u32)), i, out, &mut k);
        i += 16;
    }
    for v in chunks.remainder().chunks_exact(4) {
        out[k] = i;
        k += usize::from(valid.contains_bits(le_u32(v)));
        i += 1;
    }
    k
}

/// Per-thread scratch of [`velodyne_depth_le_with`]: core's projection scratch and a bit
/// per pixel (all zero between frames), reused across frames.
#[derive(Debug, Default)]
pub struct LeDepthScratch {
    velo: VeloScratch,
    seen: Vec<u64>,
}

impl LeDepthScratch {
    /// The pixel indices (row-major, possibly repeated) that the last
    /// [`velodyne_depth_le_with`] call wrote; every other pixel of its map is 0.
    pub fn touched(&self) -> impl Iterator<Item = usize> + '_ {
        self.velo.touched()
    }
}

/// Core's `velodyne_depth_map_with` written as little-endian `f32` bytes into `body` (the
/// data of an `.npy` file: `4·width·height` bytes), which must be **all zero on entry**;
/// only the pixels that points land on are written (same bytes as encoding the map, bit for
/// bit), so no pass over the whole map is needed. Call [`velodyne_clear_le`] with the same
/// scratch to make `body` all zero again for the next frame. A `body` of the wrong size is
/// a shape error (nothing written).
pub fn velodyne_depth_le_with(
    proj: &VeloProjection,
    points: impl IntoIterator<Item = [f32; 4]>,
    scratch: &mut LeDepthScratch,
    body: &mut [u8],
) -> Result<()> {
    let n = proj.width * proj.height;
    if body.len() != 4 * n {
        return Err(Error::BufferSize {
            len: body.len(),
            unit: "bytes",
            width: proj.width,
            height: proj.height,
            kind: "float32 depth map",
        });
    }
    let hits = velodyne_hits(proj, points, &mut scratch.velo);
    // `seen` (one bit per pixel, all zero between calls) marks the pixels written so far,
    // so the minimum is kept in `body` itself. Every hit has x ≥ 0 or x = −0 (the
    // projection drops x < 0), so the map's final step only turns +inf into 0: hits with
    // x = +inf are skipped (a pixel hit only by those stays 0) and the others are written
    // as they are.
    let seen = &mut scratch.seen;
    if seen.len() != n.div_ceil(64) {
        seen.clear();
        seen.resize(n.div_ceil(64), 0);
    }
    for &(idx, x) in hits {
        let i = idx as usize;
        let (Some(b), Some(word)) = (body.get_mut(4 * i..4 * i + 4), seen.get_mut(i / 64)) else {
            continue;
        };
        if x == f32::INFINITY {
            continue;
        }
        let bit = 1u64 << (i % 64);
        if *word & bit == 0 || x < le_f32(b) {
            b.copy_from_slice(&x.to_le_bytes());
        }
        *word |= bit;
    }
    Ok(())
}

/// Zeroes the pixels of `body` that the last [`velodyne_depth_le_with`] call with `scratch`
/// wrote, so `body` is all zero again (and forgets them).
pub fn velodyne_clear_le(scratch: &mut LeDepthScratch, body: &mut [u8]) {
    for &(idx, _) in scratch.velo.hits() {
        let i = idx as usize;
        if let Some(b) = body.get_mut(4 * i..4 * i + 4) {
            b.fill(0);
        }
        if let Some(word) = scratch.seen.get_mut(i / 64) {
            *word = 0;
        }
    }
    scratch.velo.forget_hits();
}
