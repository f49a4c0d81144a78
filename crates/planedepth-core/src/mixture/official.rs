//! The official composition rule (official `DepthDecoder.forward`, reference §3), as a
//! row kernel: parallel over rows (rayon), plane by plane over contiguous columns.

use rayon::prelude::*;

use super::{alloc, check_inputs, exp_neg, Composition, SIGMA_MAX, SIGMA_MIN};
use crate::planes::{PlaneMaps, PlaneRows};
use crate::{Error, Result};

/// A plane's row of disparities or masks: a slice, or one value for the whole row.
#[derive(Clone, Copy)]
enum Vals<'a> {
    Row(&'a [f32]),
    Const(f32),
}

/// Indexing that the compiler can vectorise for both kinds of row.
trait At: Copy {
    fn cut(self, w: usize) -> Self;
    fn at(&self, c: usize) -> f32;
}

impl At for &[f32] {
    #[inline(always)]
    fn cut(self, w: usize) -> Self {
        &self[..w]
    }
    #[inline(always)]
    fn at(&self, c: usize) -> f32 {
        self[c]
    }
}

#[derive(Clone, Copy)]
struct Splat(f32);

impl At for Splat {
    #[inline(always)]
    fn cut(self, _w: usize) -> Self {
        self
    }
    #[inline(always)]
    fn at(&self, _c: usize) -> f32 {
        self.0
    }
}

/// Per-row scratch.
struct RowScratch {
    max: Vec<f32>,
    sum_w: Vec<f32>,
    sum_wd: Vec<f32>,
    sum_g: Vec<f32>,
    best: Vec<f32>,
}

#[inline(always)]
fn row_max<M: At>(mx: &mut [f32], l: &[f32], m: M) {
    let w = mx.len();
    let (l, m) = (&l[..w], m.cut(w));
    for c in 0..w {
        mx[c] = mx[c].max(l[c] * m.at(c));
    }
}

/// Adds one plane's weights `e^{l·m − max}·m/σ` to a row's accumulators (slices re-cut to the
/// row width: no bounds checks; `GROUND` is a const so the loop has no branch and vectorises).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn accumulate<D: At, M: At, const GROUND: bool>(
    s: &mut RowScratch,
    arg: &mut [u32],
    l: &[f32],
    sg: &[f32],
    d: D,
    m: M,
    idx: u32,
) {
    let w = arg.len();
    let (l, sg, d, m) = (&l[..w], &sg[..w], d.cut(w), m.cut(w));
    let (mx, sum_w, sum_wd) = (&s.max[..w], &mut s.sum_w[..w], &mut s.sum_wd[..w]);
    let (sum_g, best) = (&mut s.sum_g[..w], &mut s.best[..w]);
    for c in 0..w {
        let mc = m.at(c);
        let e = exp_neg(l[c] * mc - mx[c]);
        let wt = e * mc / sg[c].clamp(SIGMA_MIN, SIGMA_MAX);
        sum_w[c] += wt;
        sum_wd[c] += wt * d.at(c);
        if GROUND {
            sum_g[c] += wt;
        }
        let better = wt > best[c];
        best[c] = if better { wt } else { best[c] };
        // a bit-mask select: an `if` on the u32 lane keeps LLVM from vectorising
        let sel = (better as u32).wrapping_neg();
        arg[c] = (idx & sel) | (arg[c] & !sel);
    }
}

/// The shared kernel; `planes(i, r)` gives plane `i`'s disparity and mask on row `r`.
fn kernel<'a, F>(
    logits: &[f32],
    sigma: &[f32],
    shape: (usize, usize, usize),
    n_vertical: usize,
    out: &mut Composition,
    planes: F,
) where
    F: Fn(usize, usize) -> (Vals<'a>, Vals<'a>) + Sync,
{
    let (n, h, w) = shape;
    if w == 0 || h == 0 {
        return;
    }
    let new_scratch = || RowScratch {
        max: vec![0.0; w],
        sum_w: vec![0.0; w],
        sum_wd: vec![0.0; w],
        sum_g: vec![0.0; w],
        best: vec![0.0; w],
    };
    out.disp
        .par_chunks_mut(w)
        .zip(out.ground_prob.par_chunks_mut(w))
        .zip(out.confidence.par_chunks_mut(w))
        .zip(out.argmax.par_chunks_mut(w))
        .enumerate()
        .for_each_init(new_scratch, |s, (r, (((disp, ground), conf), arg))| {
            let range = |i: usize| (i * h + r) * w..(i * h + r + 1) * w;
            s.max.fill(f32::NEG_INFINITY);
            for i in 0..n {
                let l = &logits[range(i)];
                match planes(i, r).1 {
                    Vals::Row(m) => row_max(&mut s.max, l, m),
                    Vals::Const(m) => row_max(&mut s.max, l, Splat(m)),
                }
            }
            s.sum_w.fill(0.0);
            s.sum_wd.fill(0.0);
            s.sum_g.fill(0.0);
            s.best.fill(-1.0);
            arg.fill(0);
            for i in 0..n {
                let (l, sg) = (&logits[range(i)], &sigma[range(i)]);
                let (idx, gr) = (i as u32, i >= n_vertical);
                macro_rules! acc {
                    ($d:expr, $m:expr) => {
                        if gr {
                            accumulate::<_, _, true>(s, arg, l, sg, $d, $m, idx)
                        } else {
                            accumulate::<_, _, false>(s, arg, l, sg, $d, $m, idx)
                        }
                    };
                }
                match planes(i, r) {
                    (Vals::Row(d), Vals::Row(m)) => acc!(d, m),
                    (Vals::Const(d), Vals::Const(m)) => acc!(Splat(d), Splat(m)),
                    (Vals::Row(d), Vals::Const(m)) => acc!(d, Splat(m)),
                    (Vals::Const(d), Vals::Row(m)) => acc!(Splat(d), m),
                }
            }
            for c in 0..w {
                let sw = s.sum_w[c];
                if sw > 0.0 {
                    disp[c] = s.sum_wd[c] / sw;
                    ground[c] = s.sum_g[c] / sw;
                    conf[c] = s.best[c] / sw;
                } else {
                    disp[c] = 0.0;
                    ground[c] = 0.0;
                    conf[c] = 0.0;
                    arg[c] = 0;
                }
            }
        });
}

/// The official composition (official `DepthDecoder.forward`, reference §3):
/// `l' = l·mask` (masked planes get logit 0), `π = softmax(l')`, `w_i = mask_i·π_i/σ_i`
/// normalised to sum 1, `disp = Σ_i w_i·d_i`. Numerically stable for any finite logits
/// (the per-pixel maximum is subtracted before `exp`); σ is clamped to `[0.01, 1]`.
/// `ground_prob = Σ_{i ≥ n_vertical} w_i`, `confidence = max_i w_i`, `argmax = argmax_i w_i`
/// (first index on ties). A pixel whose planes are all masked gets 0 everywhere.
/// `logits` and `sigma` are `[N][H][W]` like `maps`.
pub fn compose_official(
    logits: &[f32],
    sigma: &[f32],
    maps: &PlaneMaps,
    n_vertical: usize,
) -> Result<Composition> {
    check_inputs(logits, sigma, maps, n_vertical)?;
    let mut out = alloc(maps);
    let shape = (maps.n_planes, maps.height, maps.width);
    kernel(logits, sigma, shape, n_vertical, &mut out, |i, r| {
        let rr = maps.row_range(i, r);
        (Vals::Row(&maps.disp[rr.clone()]), Vals::Row(&maps.mask[rr]))
    });
    Ok(out)
}

/// [`compose_official`] for row-constant planes ([`PlaneRows`], what
/// [`crate::planes::plane_rows`] gives for any crop grid): identical results without the
/// two `[N][H][W]` plane buffers, and half the memory traffic.
pub fn compose_official_rows(
    logits: &[f32],
    sigma: &[f32],
    rows: &PlaneRows,
    n_vertical: usize,
) -> Result<Composition> {
    let (n, h, w) = (rows.n_planes, rows.height, rows.width);
    if rows.disp.len() != n * h || rows.mask.len() != n * h {
        return Err(Error::Shape(format!(
            "plane rows hold {}/{} values, expected {n}x{h}",
            rows.disp.len(),
            rows.mask.len()
        )));
    }
    for (name, buf) in [("logits", logits), ("sigma", sigma)] {
        if buf.len() != n * h * w {
            return Err(Error::Shape(format!(
                "{name} has {} values, expected {n}x{h}x{w} = {}",
                buf.len(),
                n * h * w
            )));
        }
    }
    if n_vertical > n {
        return Err(Error::InvalidArgument(format!(
            "n_vertical = {n_vertical} exceeds the {n} planes"
        )));
    }
    let hw = h * w;
    let mut out = Composition {
        height: h,
        width: w,
        disp: vec![0.0; hw],
        ground_prob: vec![0.0; hw],
        confidence: vec![0.0; hw],
        argmax: vec![0; hw],
    };
    kernel(logits, sigma, (n, h, w), n_vertical, &mut out, |i, r| {
        (
            Vals::Const(rows.disp[i * h + r]),
            Vals::Const(rows.mask[i * h + r]),
        )
    });
    Ok(out)
}
