//! Storage-independent pixel access for [`super::evaluate_pixels_with`]: the [`Pixels`]
//! trait (implemented here for decoded `f32` slices; planedepth-io implements it for the
//! little-endian bytes of an `.npy` body read in place), and the branch-free selection of
//! the ground-truth pixels inside `min < gt < max` ([`ValidBits`], [`ValidBits::mask`],
//! [`push_set_bits`]).

/// Read access to the values of a row-major image, so the evaluation can run on decoded
/// `f32` slices or straight on the bytes of a file (planedepth-io's `LeF32`).
pub trait Pixels {
    /// Number of values.
    fn count(&self) -> usize;
    /// Value `i` (`i < count()`).
    fn at(&self, i: usize) -> f32;
    /// Writes to the front of `out` the indices `i` in `start..end` for which
    /// `keep(value i)` holds and returns how many; `out` needs `end − start + 1` slots.
    fn select(
        &self,
        start: usize,
        end: usize,
        keep: impl Fn(f32) -> bool,
        out: &mut [usize],
    ) -> usize {
        let mut k = 0;
        for i in start..end {
            out[k] = i;
            k += usize::from(keep(self.at(i)));
        }
        k
    }
    /// Like [`Pixels::select`] with `keep = |v| valid.contains(v)` (same indices), but
    /// faster: 16 values at a time as integer compares of their bits. `out` needs
    /// `end − start + 2` slots.
    fn select_valid(
        &self,
        start: usize,
        end: usize,
        valid: &ValidBits,
        out: &mut [usize],
    ) -> usize {
        self.select(start, end, |v| valid.contains(v), out)
    }
}

impl Pixels for [f32] {
    #[inline]
    fn count(&self) -> usize {
        self.len()
    }
    #[inline]
    fn at(&self, i: usize) -> f32 {
        self[i]
    }
    fn select(
        &self,
        start: usize,
        end: usize,
        keep: impl Fn(f32) -> bool,
        out: &mut [usize],
    ) -> usize {
        let mut k = 0;
        for (i, &v) in (start..).zip(&self[start..end]) {
            out[k] = i;
            k += usize::from(keep(v));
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
        select_bits(
            self[start..end].iter().map(|v| v.to_bits()),
            start,
            valid,
            out,
        )
    }
}

/// The `f32` values `v` with `min < (v as f64) < max`, as a range of bit patterns: for
/// `0 ≤ min`, these are exactly the `v` whose bits `b` (as `u32`) satisfy
/// `lo ≤ b ≤ lo + span` (non-negative floats are ordered like their bits; negative values,
/// NaN and infinities fall outside), so the test is one integer compare that vectorises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ValidBits {
    lo: u32,
    span: u32,
    empty: bool,
}

/// [`ValidBits`] for `min < v < max` (compared in `f64`, as the protocol's mask); `None` when
/// `min` is negative or either bound is not finite (then there is no single bit range).
pub fn valid_bits(min: f64, max: f64) -> Option<ValidBits> {
    if !(min.is_finite() && max.is_finite() && min >= 0.0) {
        return None;
    }
    // Smallest f32 above `min`: the nearest one, or the next one up if it is not above.
    // (For non-negative floats, +1 on the bits is the next float up.)
    let lo_f = min as f32;
    let lo = lo_f.to_bits() + u32::from((lo_f as f64) <= min);
    // Largest f32 below `max` (`max as f32` may round up to it or to +inf).
    let hi_f = max as f32;
    let hi_bits = hi_f.to_bits();
    let hi = if (hi_f as f64) >= max {
        hi_bits.checked_sub(1)
    } else {
        Some(hi_bits)
    };
    Some(match hi {
        Some(hi) if hi >= lo && lo < f32::INFINITY.to_bits() => ValidBits {
            lo,
            span: hi - lo,
            empty: false,
        },
        _ => ValidBits {
            lo: 0,
            span: 0,
            empty: true,
        },
    })
}

impl ValidBits {
    /// Whether a value with bits `b` is inside the range.
    #[inline]
    pub fn contains_bits(&self, b: u32) -> bool {
        !self.empty & (b.wrapping_sub(self.lo) <= self.span)
    }

    /// Whether `v` is inside the range (`min < v as f64 < max`).
    #[inline]
    pub fn contains(&self, v: f32) -> bool {
        self.contains_bits(v.to_bits())
    }

    /// True when no value is inside the range.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.empty
    }

    /// The bit mask of up to 32 values given by their bits: bit `j` is set when value `j`
    /// is inside the range (ignoring [`ValidBits::is_empty`], which the caller checks once).
    #[inline]
    pub fn mask(&self, bits: impl IntoIterator<Item = u32>) -> u32 {
        let mut m = 0u32;
        for (j, b) in bits.into_iter().enumerate() {
            m |= u32::from(b.wrapping_sub(self.lo) <= self.span) << j;
        }
        m
    }
}

/// Appends `i + j` to `out[*k..]` for each set bit `j` of `m` (in order). The first two are
/// written without branching (a 16-value block of sparse ground truth rarely has more), so
/// `out` needs two slots past the last index kept.
#[inline]
pub fn push_set_bits(mut m: u32, i: usize, out: &mut [usize], k: &mut usize) {
    for _ in 0..2 {
        out[*k] = i + m.trailing_zeros() as usize;
        *k += usize::from(m != 0);
        m &= m.wrapping_sub(1);
    }
    while m != 0 {
        out[*k] = i + m.trailing_zeros() as usize;
        *k += 1;
        m &= m - 1;
    }
}

/// Writes to `out` the indices `base + j` of the values `j` (given by their bits) that
/// `valid` contains; 16 values are tested at once into a bit mask, whose set bits are then
/// listed (sparse ground truth has few).
#[inline]
fn select_bits(
    bits: impl ExactSizeIterator<Item = u32>,
    base: usize,
    valid: &ValidBits,
    out: &mut [usize],
) -> usize {
    if valid.empty {
        return 0;
    }
    let (mut k, mut i) = (0usize, base);
    let mut block = [0u32; 16];
    let mut fill = 0usize;
    let mut flush = |block: &[u32], i: usize, k: &mut usize| {
        push_set_bits(valid.mask(block.iter().copied()), i, out, k);
    };
    for b in bits {
        block[fill] = b;
        fill += 1;
        if fill == 16 {
            flush(&block, i, &mut k);
            i += 16;
            fill = 0;
        }
    }
    flush(&block[..fill], i, &mut k);
    k
}
