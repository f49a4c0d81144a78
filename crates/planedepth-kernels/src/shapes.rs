//! What the likelihood (`mll.rs`, Eq. 7) and the composition (`compose.rs`, Eq. 4) kernels
//! share: tensor sizes, the plane arrays, the float types with their exponential, the lane
//! sum both reductions use, and the per-row gradient blocks.

use num_traits::Float;

/// Tensor sizes: batch B, planes N, height H, width W.
#[derive(Clone, Copy, Debug)]
pub struct Dims {
    pub batch: usize,
    pub planes: usize,
    pub height: usize,
    pub width: usize,
}

impl Dims {
    /// Elements of a per-pixel plane tensor `[B,N,H,W]`.
    pub fn plane_maps(self) -> usize {
        self.batch * self.planes * self.height * self.width
    }

    /// Elements of a per-row plane tensor `[B,N,H]`.
    pub fn plane_rows(self) -> usize {
        self.batch * self.planes * self.height
    }

    /// Elements of an RGB image `[B,3,H,W]`.
    pub fn images(self) -> usize {
        self.batch * 3 * self.height * self.width
    }

    /// Elements of a per-pixel map `[B,H,W]` (a likelihood or a composed disparity).
    pub fn pixels(self) -> usize {
        self.batch * self.height * self.width
    }
}

/// The first of `arrays` (name, got, expected) whose length is not the expected one.
pub fn bad_length(arrays: &[(&'static str, usize, usize)]) -> Option<(&'static str, usize, usize)> {
    arrays.iter().copied().find(|&(_, got, want)| got != want)
}

/// The inputs of one composition.
pub struct Planes<'a, F> {
    pub dims: Dims,
    pub logits: &'a [F],
    pub sigma: &'a [F],
    pub disp: &'a [F],
    pub mask: &'a [F],
}

impl<F> Planes<'_, F> {
    /// The first array whose length does not match `dims`, as (name, got, expected).
    pub fn bad_length(&self) -> Option<(&'static str, usize, usize)> {
        let (maps, rows) = (self.dims.plane_maps(), self.dims.plane_rows());
        bad_length(&[
            ("logits", self.logits.len(), maps),
            ("sigma", self.sigma.len(), maps),
            ("disp", self.disp.len(), rows),
            ("mask", self.mask.len(), rows),
        ])
    }
}

/// The float types of the kernel, with the exponential it uses.
pub trait Real: Float + Send + Sync {
    /// e^x: f64 uses the libm function; f32 a branch-free polynomial (relative error below
    /// 2e-7, 0 below e^-87) that the compiler vectorises.
    fn exp_k(self) -> Self;
}

impl Real for f64 {
    #[inline(always)]
    fn exp_k(self) -> f64 {
        self.exp()
    }
}

impl Real for f32 {
    #[inline(always)]
    fn exp_k(self) -> f32 {
        const LOG2E: f32 = std::f32::consts::LOG2_E;
        const LN2_HI: f32 = 0.693_359_4;
        const LN2_LO: f32 = -2.121_944_4e-4;
        const ROUND: f32 = 12_582_912.0; // 1.5 * 2^23: adding it rounds to an integer
        let x = self.clamp(-87.0, 88.0);
        let shifted = x * LOG2E + ROUND;
        let n = shifted - ROUND;
        let r = x - n * LN2_HI - n * LN2_LO;
        let p = (((((1.987_569_2e-4 * r + 1.398_2e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2)
            * r
            + 0.166_666_65)
            * r
            + 0.5)
            * r
            * r
            + r
            + 1.0;
        // n as an integer, read from the mantissa of `shifted` (|n| <= 127 shares its exponent
        // with ROUND): integer operations that vectorise, where `n as i32` would not.
        let ni = shifted.to_bits() as i32 - ROUND.to_bits() as i32;
        let scale = f32::from_bits(((ni + 127) << 23) as u32);
        if self < -87.0 {
            0.0
        } else {
            p * scale
        }
    }
}

/// Sum of `v` in a fixed order: eight interleaved partial sums, then those in order (so that
/// the compiler can vectorise the reduction and every ISA copy adds in the same order).
#[inline(always)]
pub(crate) fn lane_sum<F: Float>(v: &[F]) -> F {
    let mut acc = [F::zero(); 8];
    let chunks = v.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, &x) in acc.iter_mut().zip(c) {
            *a = *a + x;
        }
    }
    for (a, &x) in acc.iter_mut().zip(rest) {
        *a = *a + x;
    }
    acc.iter().fold(F::zero(), |a, &x| a + x)
}

/// One row's gradient blocks: logits and sigma [N, W], disp [N].
pub struct RowGrads<'a, F> {
    pub logits: &'a mut [F],
    pub sigma: &'a mut [F],
    pub disp: &'a mut [F],
}
