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
