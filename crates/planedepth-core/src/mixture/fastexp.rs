//! A branch-free `exp` for non-positive arguments that the compiler vectorises (the
//! composition's softmax over planes is the product's hot path; `f32::exp` is a libm call
//! per element).

/// Arguments below this are flushed: the result is exactly 0 (`e^-87.3` is the smallest
/// normal `f32`).
pub const EXP_FLUSH: f32 = -87.0;

const LOG2E: f32 = std::f32::consts::LOG2_E;
// Cody–Waite split of ln 2: LN2_HI has few mantissa bits so n·LN2_HI is exact for |n| < 2^10.
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;
// 1.5·2^23: adding and subtracting it rounds to the nearest integer in SSE2.
const ROUND_MAGIC: f32 = 12_582_912.0;

/// `e^x` for `x ≤ 0` with a relative error below 3e-7 (tested against `f64::exp`);
/// `x < -87` gives exactly 0, `x > 0` is treated as 0 (gives 1). NaN gives NaN.
#[inline(always)]
pub fn exp_neg(x: f32) -> f32 {
    let nan = x.is_nan();
    let xc = x.clamp(EXP_FLUSH, 0.0);
    // n = round(x·log2 e), r = x − n·ln 2 ∈ [−ln2/2, ln2/2]
    let kf = xc * LOG2E + ROUND_MAGIC;
    let n = kf - ROUND_MAGIC;
    // n as an integer straight from the mantissa of kf (no float→int conversion, which
    // would keep the loop scalar): bits(kf) = bits(1.5·2^23) + n
    let ni = (kf.to_bits() as i32).wrapping_sub(ROUND_MAGIC.to_bits() as i32);
    let r = (xc - n * LN2_HI) - n * LN2_LO;
    // Taylor series of e^r to degree 7 (truncation error < 6e-9 on |r| ≤ 0.347).
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0
                        + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    let bits = (ni.wrapping_add(127) as u32) << 23;
    let v = p * f32::from_bits(bits);
    let v = if x < EXP_FLUSH { 0.0 } else { v };
    if nan {
        f32::NAN
    } else {
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_f64_exp() {
        let mut worst = 0f64;
        let mut x = 0f32;
        while x > EXP_FLUSH {
            let e = (x as f64).exp();
            let rel = ((exp_neg(x) as f64) - e).abs() / e;
            worst = worst.max(rel);
            x -= 0.000_731;
        }
        assert!(worst < 3e-7, "worst relative error {worst}");
        assert_eq!(exp_neg(0.0), 1.0);
        assert_eq!(exp_neg(-88.0), 0.0);
        assert_eq!(exp_neg(f32::NEG_INFINITY), 0.0);
        assert!(exp_neg(f32::NAN).is_nan());
    }
}
