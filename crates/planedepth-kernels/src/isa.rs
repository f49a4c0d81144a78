//! Run-time choice of the instruction set: the row kernels are compiled twice, for the
//! baseline x86-64 (SSE2) and with AVX2 + FMA enabled, and the AVX2 copy runs where the CPU
//! has it. Both copies do the same float operations in the same order (no fused multiply-add
//! contraction, no reordered sums), so they give bit-identical results.

/// True when the row kernels may use AVX2 + FMA on this CPU (checked once). The environment
/// variable `PLANEDEPTH_KERNELS_ISA=baseline` forces the baseline copy (tests compare the two).
#[cfg(target_arch = "x86_64")]
pub fn avx2() -> bool {
    use std::sync::OnceLock;
    static AVX2: OnceLock<bool> = OnceLock::new();
    *AVX2.get_or_init(|| {
        std::env::var("PLANEDEPTH_KERNELS_ISA").map_or(true, |v| v != "baseline")
            && is_x86_feature_detected!("avx2")
            && is_x86_feature_detected!("fma")
    })
}

/// The instruction set the kernels use here, for reports.
pub fn name() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    if avx2() {
        return "avx2+fma";
    }
    "baseline"
}

/// Define `$name` calling `$imp` through a copy compiled with AVX2 + FMA when the CPU has them.
macro_rules! dispatch {
    ($(#[$doc:meta])* $name:ident, $avx:ident, $imp:ident, ($($arg:ident : $ty:ty),*)) => {
        $(#[$doc])*
        pub fn $name<F: Real>($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            if crate::isa::avx2() {
                // SAFETY: the CPU supports AVX2 and FMA (detected at run time just above).
                unsafe { $avx($($arg),*) };
                return;
            }
            $imp($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,fma")]
        fn $avx<F: Real>($($arg: $ty),*) {
            $imp($($arg),*)
        }
    };
}
pub(crate) use dispatch;

/// Ask the CPU to bring `a[start..start + len]` into its caches ahead of use (a hint: no
/// value changes, nothing happens off x86-64). The row kernels read one row of every plane,
/// rows W values long and H*W apart, which the hardware prefetcher does not follow.
#[inline(always)]
pub fn prefetch<F>(a: &[F], start: usize, len: usize) {
    #[cfg(target_arch = "x86_64")]
    if let Some(s) = a.get(start..start + len) {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let bytes = std::mem::size_of_val(s);
        let p = s.as_ptr().cast::<i8>();
        for off in (0..bytes).step_by(64) {
            // SAFETY: p + off lies inside `s` (off < its size in bytes); a prefetch only hints.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.add(off)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (a, start, len);
}

/// Prefetch row y + 1 (when there is one) of every plane of image b in the [B,N,H,W] `maps`.
#[inline(always)]
pub fn prefetch_next_row<F>(maps: &[F], d: crate::mll::Dims, b: usize, y: usize) {
    if y + 1 < d.height {
        for i in 0..d.planes {
            prefetch(
                maps,
                ((b * d.planes + i) * d.height + y + 1) * d.width,
                d.width,
            );
        }
    }
}
