//! Paired bootstrap confidence intervals for the difference of two runs scored on the same
//! images (`planedepth compare --per-image`): is a change of a per-image metric outside the
//! noise of which images happen to be in the test set?
//!
//! For per-image values `a_i` (run A) and `b_i` (run B) of the same `n` images, the statistic
//! is the mean paired difference `mean(b_i − a_i)` (the difference of the two runs' reported
//! means). Each resample draws `n` image indices uniformly with replacement and takes the
//! mean difference over them; the interval is the percentile interval of the resampled means
//! (numpy's default linear interpolation between order statistics). The generator is a
//! seeded xoshiro256** (seeded through SplitMix64), so results are reproducible across
//! machines.

use crate::error::{Error, Result};

fn bad(what: &str, msg: String) -> Error {
    Error::InvalidValue {
        what: what.to_string(),
        msg,
    }
}

/// A bootstrap interval of the mean paired difference `b − a`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairedInterval {
    /// The observed mean difference `mean(b_i − a_i)`.
    pub mean_diff: f64,
    /// Lower end of the interval.
    pub lo: f64,
    /// Upper end of the interval.
    pub hi: f64,
    /// Number of paired images.
    pub n: usize,
    /// Number of bootstrap resamples.
    pub resamples: usize,
    /// Coverage of the interval (e.g. 0.95).
    pub level: f64,
}

impl PairedInterval {
    /// True if the interval contains 0 (the change is within the resampling noise).
    pub fn contains_zero(&self) -> bool {
        self.lo <= 0.0 && 0.0 <= self.hi
    }
}

/// xoshiro256** (Blackman & Vigna), seeded with SplitMix64.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
}

impl Rng {
    /// A generator whose whole stream is fixed by `seed`.
    pub fn new(seed: u64) -> Self {
        let mut x = seed;
        let mut next = || {
            x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = x;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        Rng {
            s: [next(), next(), next(), next()],
        }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// A uniform integer in `[0, n)` (`n > 0`), without modulo bias (Lemire's method).
    pub fn below(&mut self, n: u64) -> u64 {
        let threshold = n.wrapping_neg() % n;
        loop {
            let m = (self.next_u64() as u128) * (n as u128);
            if (m as u64) >= threshold {
                return (m >> 64) as u64;
            }
        }
    }
}

/// numpy's `percentile(sorted, 100·q)` with linear interpolation, on sorted values.
fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    let frac = pos - lo as f64;
    sorted[lo] + (sorted[hi] - sorted[lo]) * frac
}

/// The paired bootstrap interval of `mean(b − a)` at coverage `level` from `resamples`
/// resamples drawn with the generator seeded by `seed`. `what` names the metric in errors:
/// empty or unequal inputs, a non-finite value, no resamples or a level outside (0, 1).
pub fn paired_mean_diff(
    a: &[f64],
    b: &[f64],
    resamples: usize,
    level: f64,
    seed: u64,
    what: &str,
) -> Result<PairedInterval> {
    paired_mean_diff_with(a, b, resamples, level, seed, what, &mut |_| {})
}

/// [`paired_mean_diff`], calling `done(k)` after the `k`-th resample (progress for long
/// runs: a resample costs one pass over the images). The resamples' buffer is reserved with
/// `try_reserve`, so a count beyond memory is an error, not an abort.
pub fn paired_mean_diff_with(
    a: &[f64],
    b: &[f64],
    resamples: usize,
    level: f64,
    seed: u64,
    what: &str,
    done: &mut dyn FnMut(usize),
) -> Result<PairedInterval> {
    if a.len() != b.len() {
        let msg = format!("the runs have {} and {} per-image values", a.len(), b.len());
        return Err(bad(what, msg));
    }
    if a.is_empty() {
        return Err(bad(what, "no per-image values".into()));
    }
    if resamples == 0 {
        return Err(bad(what, "need at least one resample".into()));
    }
    if !(level > 0.0 && level < 1.0) {
        return Err(bad(
            what,
            format!("the level must be in (0, 1), got {level}"),
        ));
    }
    let diff: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
    if let Some(i) = diff.iter().position(|d| !d.is_finite()) {
        let msg = format!(
            "image {} has a non-finite value ({} vs {})",
            i + 1,
            a[i],
            b[i]
        );
        return Err(bad(what, msg));
    }
    let n = diff.len();
    let mean_diff = diff.iter().sum::<f64>() / n as f64;
    let mut rng = Rng::new(seed);
    let mut means: Vec<f64> = Vec::new();
    if means.try_reserve_exact(resamples).is_err() {
        let msg = format!("{resamples} resamples need more memory than is available");
        return Err(bad(what, msg));
    }
    for k in 0..resamples {
        let s: f64 = (0..n).map(|_| diff[rng.below(n as u64) as usize]).sum();
        means.push(s / n as f64);
        done(k + 1);
    }
    means.sort_by(f64::total_cmp);
    let tail = (1.0 - level) / 2.0;
    Ok(PairedInterval {
        mean_diff,
        lo: quantile_sorted(&means, tail),
        hi: quantile_sorted(&means, 1.0 - tail),
        n,
        resamples,
        level,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn generator_is_deterministic_and_uniform_enough() {
        let (mut r1, mut r2) = (Rng::new(7), Rng::new(7));
        let a: Vec<u64> = (0..5).map(|_| r1.next_u64()).collect();
        let b: Vec<u64> = (0..5).map(|_| r2.next_u64()).collect();
        assert_eq!(a, b);
        assert_ne!(Rng::new(8).next_u64(), a[0]);
        let mut counts = [0usize; 7];
        let mut r = Rng::new(1);
        for _ in 0..70_000 {
            counts[r.below(7) as usize] += 1;
        }
        for c in counts {
            assert!((9_500..10_500).contains(&c), "{counts:?}");
        }
    }

    #[test]
    fn identical_runs_give_a_zero_interval() {
        let a: Vec<f64> = (0..50).map(|i| 0.1 + 0.01 * i as f64).collect();
        let r = paired_mean_diff(&a, &a, 1000, 0.95, 0, "abs_rel").unwrap();
        assert_eq!((r.mean_diff, r.lo, r.hi), (0.0, 0.0, 0.0));
        assert!(r.contains_zero());
    }

    #[test]
    fn a_consistent_shift_is_outside_noise_and_noise_is_not() {
        let a: Vec<f64> = (0..40).map(|i| 0.2 + 0.003 * (i % 7) as f64).collect();
        let b: Vec<f64> = a.iter().map(|v| v + 0.01).collect();
        let r = paired_mean_diff(&a, &b, 2000, 0.95, 3, "abs_rel").unwrap();
        assert!((r.mean_diff - 0.01).abs() < 1e-12);
        assert!(r.lo > 0.0 && !r.contains_zero(), "{r:?}");
        // Alternating +-0.01: mean 0, interval around it.
        let c: Vec<f64> = a
            .iter()
            .enumerate()
            .map(|(i, v)| if i % 2 == 0 { v + 0.01 } else { v - 0.01 })
            .collect();
        let r = paired_mean_diff(&a, &c, 2000, 0.95, 3, "abs_rel").unwrap();
        assert!(r.contains_zero(), "{r:?}");
        assert!(r.lo < -0.001 && r.hi > 0.001, "{r:?}");
        // Same seed, same interval.
        assert_eq!(r, paired_mean_diff(&a, &c, 2000, 0.95, 3, "x").unwrap());
    }

    #[test]
    fn quantiles_match_numpy() {
        // np.percentile([1, 2, 3, 4], [2.5, 97.5]) == [1.075, 3.925]
        let s = [1.0, 2.0, 3.0, 4.0];
        assert!((quantile_sorted(&s, 0.025) - 1.075).abs() < 1e-12);
        assert!((quantile_sorted(&s, 0.975) - 3.925).abs() < 1e-12);
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(paired_mean_diff(&[1.0], &[1.0, 2.0], 10, 0.95, 0, "m").is_err());
        assert!(paired_mean_diff(&[], &[], 10, 0.95, 0, "m").is_err());
        assert!(paired_mean_diff(&[1.0], &[f64::NAN], 10, 0.95, 0, "m").is_err());
        assert!(paired_mean_diff(&[1.0], &[1.0], 0, 0.95, 0, "m").is_err());
        assert!(paired_mean_diff(&[1.0], &[1.0], 10, 1.0, 0, "m").is_err());
    }
}
