//! `planedepth_kernels`: compiled training kernels of `planedepth_train`, a Python extension.
//!
//! `mll_forward_*` / `mll_backward_*` evaluate the fused stereo mixture likelihood of
//! PlaneDepth (paper Eq. 7) and its exact gradient, `compose_forward_*` / `compose_backward_*`
//! the official composition of the plane disparities (Eq. 4) and its gradient, row-parallel on
//! a rayon pool of the given size (`planedepth_train.rowwarp` calls them on CPU tensors; the
//! formulas and layouts are in `mll.rs` and `compose.rs`). Arrays are flat, C-contiguous numpy views of torch tensors (f32 or f64); a wrong
//! length raises ValueError naming the array.

// Unsafe code: the call of the AVX2 copies of the row kernels after run-time detection of the
// CPU features (isa.rs), and the row tasks' writes into disjoint rows of one output
// (`scatter_rows`).
#![allow(unsafe_code)]

mod compose;
mod isa;
mod mll;
mod shapes;

use std::sync::{Arc, Mutex};

use compose::{ComposeSaved, ComposeScratch};
use mll::{backward_row, forward_row, Problem, RowSaved, Scratch};
use numpy::{Element, PyReadonlyArray1, PyReadwriteArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rayon::prelude::*;
use shapes::{Dims, Planes, Real, RowGrads};

type Pool = Arc<rayon::ThreadPool>;

static POOL: Mutex<Option<(usize, Pool)>> = Mutex::new(None);

/// A rayon pool of `threads` workers (kept and reused while the count does not change).
fn pool(threads: usize) -> PyResult<Pool> {
    let threads = threads.clamp(1, 256);
    let mut slot = POOL
        .lock()
        .map_err(|_| PyValueError::new_err("kernel thread pool poisoned"))?;
    if let Some((n, p)) = slot.as_ref() {
        if *n == threads {
            return Ok(p.clone());
        }
    }
    let p = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| PyValueError::new_err(format!("cannot start {threads} threads: {e}")))?,
    );
    *slot = Some((threads, p.clone()));
    Ok(p)
}

fn slice<'a, T: Element>(a: &'a PyReadonlyArray1<'_, T>, name: &str) -> PyResult<&'a [T]> {
    a.as_slice()
        .map_err(|_| PyValueError::new_err(format!("{name} must be C-contiguous")))
}

fn slice_mut<'a, T: Element>(
    a: &'a mut PyReadwriteArray1<'_, T>,
    name: &str,
) -> PyResult<&'a mut [T]> {
    a.as_slice_mut()
        .map_err(|_| PyValueError::new_err(format!("{name} must be C-contiguous")))
}

/// A ValueError naming the first array, of `inputs` (already checked) and then `outputs`,
/// whose length does not match `d`.
fn check_lengths(
    d: Dims,
    inputs: Option<(&str, usize, usize)>,
    outputs: &[(&'static str, usize, usize)],
) -> PyResult<()> {
    match inputs.or_else(|| shapes::bad_length(outputs)) {
        Some((name, got, want)) => Err(PyValueError::new_err(format!(
            "{name} has {got} elements, expected {want} for {d:?}"
        ))),
        None => Ok(()),
    }
}

/// Gradients of one call: logits and sigma [B,N,H,W], disp [B,H,N].
struct Grads<'a, F> {
    logits: &'a mut [F],
    sigma: &'a mut [F],
    disp: &'a mut [F],
}

fn check_grads<F>(d: Dims, grad: &[F], g: &Grads<'_, F>) -> Vec<(&'static str, usize, usize)> {
    vec![
        ("grad", grad.len(), d.pixels()),
        ("g_logits", g.logits.len(), d.plane_maps()),
        ("g_sigma", g.sigma.len(), d.plane_maps()),
        ("g_disp", g.disp.len(), d.plane_rows()),
    ]
}

/// A [B,N,H,W] output written by the row tasks, each into its own (b, i, y) rows.
#[derive(Clone, Copy)]
struct Out<F>(*mut F, usize);

// SAFETY: the pointer is only used by `scatter_rows`, whose tasks write disjoint regions.
unsafe impl<F: Send> Send for Out<F> {}
// SAFETY: as above: no two tasks touch the same element, and nothing reads it meanwhile.
unsafe impl<F: Send> Sync for Out<F> {}

/// Copy row (b, y)'s [N, W] block into the [B,N,H,W] output (add it to what is there when
/// `accumulate`).
fn scatter_rows<F: Real>(
    dst: Out<F>,
    d: Dims,
    (b, y): (usize, usize),
    src: &[F],
    accumulate: bool,
) {
    for (i, block) in src.chunks_exact(d.width).enumerate() {
        let off = ((b * d.planes + i) * d.height + y) * d.width;
        assert!(off + d.width <= dst.1, "row block outside the output");
        // SAFETY: off..off+W lies inside the output (asserted), which the caller holds mutably
        // for the whole parallel loop, and only the task of row (b, y) writes the W values of
        // (b, i, y), so no two tasks write the same element.
        let out = unsafe { std::slice::from_raw_parts_mut(dst.0.add(off), d.width) };
        store(out, block, accumulate);
    }
}

/// out = src, or out += src when `accumulate`.
fn store<F: Real>(out: &mut [F], src: &[F], accumulate: bool) {
    if accumulate {
        for (o, &v) in out.iter_mut().zip(src) {
            *o = *o + v;
        }
    } else {
        out.copy_from_slice(src);
    }
}

/// Row `r` of `a`, which holds `rows` equal rows (a [B,H,W] map or a [B,H,N,W] saved block).
fn row_of<F>(a: &[F], r: usize, rows: usize) -> &[F] {
    let len = a.len() / rows.max(1);
    &a[r * len..(r + 1) * len]
}

/// Run `f(scratch, (b, y), grad row, saved rows, row blocks)` over all B*H rows in parallel;
/// the logits and sigma gradients are written in their tensors' own [B,N,H,W] layout, all three
/// gradients added to the arrays' contents when `accumulate` (the sum of two terms' gradients,
/// bit for bit what autograd's sum of two separate outputs gives).
#[allow(clippy::too_many_arguments)]
fn par_backward<F: Real, S>(
    d: Dims,
    grad: &[F],
    saved: [&[F]; 3],
    g: Grads<'_, F>,
    (threads, accumulate): (usize, bool),
    init: impl Fn() -> S + Sync + Send,
    f: impl Fn(&mut S, (usize, usize), &[F], [&[F]; 3], RowGrads<'_, F>) + Sync + Send,
) -> PyResult<()> {
    let (nw, np, w) = ((d.planes * d.width).max(1), d.planes.max(1), d.width.max(1));
    let rows = d.batch * d.height;
    let gl = Out(g.logits.as_mut_ptr(), g.logits.len());
    let gs = Out(g.sigma.as_mut_ptr(), g.sigma.len());
    let disp = g.disp;
    pool(threads)?.install(|| {
        disp.par_chunks_mut(np).enumerate().for_each_init(
            || {
                (
                    init(),
                    vec![F::zero(); nw],
                    vec![F::zero(); nw],
                    vec![F::zero(); np],
                )
            },
            |(sc, bl, bs, bd), (r, gd)| {
                let by = (r / d.height, r % d.height);
                let out = RowGrads {
                    logits: bl,
                    sigma: bs,
                    disp: bd,
                };
                let kept = saved.map(|a| row_of(a, r, rows));
                f(sc, by, &grad[r * w..(r + 1) * w], kept, out);
                scatter_rows(gl, d, by, bl, accumulate);
                scatter_rows(gs, d, by, bs, accumulate);
                store(gd, bd, accumulate);
            },
        );
    });
    Ok(())
}

/// Run `f(scratch, (b, y), output row, saved rows)` over all B*H rows of the [B,H,W] `out`
/// in parallel; `saved` are the row-major blocks the forward keeps for the backward.
fn par_forward<F: Real, S>(
    d: Dims,
    out: &mut [F],
    [s0, s1]: [&mut [F]; 2],
    threads: usize,
    init: impl Fn() -> S + Sync + Send,
    f: impl Fn(&mut S, (usize, usize), &mut [F], [&mut [F]; 2]) + Sync + Send,
) -> PyResult<()> {
    let rows = (d.batch * d.height).max(1);
    let (c0, c1) = ((s0.len() / rows).max(1), (s1.len() / rows).max(1));
    pool(threads)?.install(|| {
        out.par_chunks_mut(d.width.max(1))
            .zip(s0.par_chunks_mut(c0))
            .zip(s1.par_chunks_mut(c1))
            .enumerate()
            .for_each_init(init, |sc, (r, ((o, a), b))| {
                f(sc, (r / d.height, r % d.height), o, [a, b])
            });
    });
    Ok(())
}

/// The likelihood of `mll_forward_*`: inputs image, target, logits, sigma, disp, mask;
/// outputs the likelihood [B,H,W] and the saved pi, t [B,H,N,W].
fn mll_forward<F: Real>(
    d: Dims,
    [image, target, logits, sigma, disp, mask]: [&[F]; 6],
    [out, pi, t]: [&mut [F]; 3],
    threads: usize,
) -> PyResult<()> {
    let p = Problem {
        dims: d,
        image,
        target,
        logits,
        sigma,
        disp,
        mask,
    };
    let lens = [
        ("out", out.len(), d.pixels()),
        ("pi", pi.len(), d.plane_maps()),
        ("t", t.len(), d.plane_maps()),
    ];
    check_lengths(d, p.bad_length(), &lens)?;
    let row = |sc: &mut Scratch<F>, by, o: &mut [F], kept: [&mut [F]; 2]| {
        forward_row(&p, by, sc, o, kept)
    };
    par_forward(d, out, [pi, t], threads, || Scratch::new(d), row)
}

/// The gradients of `mll_backward_*`: inputs grad, those of [`mll_forward`] and its outputs
/// (likelihood, pi, t).
fn mll_backward<F: Real>(
    d: Dims,
    [grad, image, target, logits, sigma, disp, mask, lik, pi, t]: [&[F]; 10],
    [g_logits, g_sigma, g_disp]: [&mut [F]; 3],
    accumulate: bool,
    threads: usize,
) -> PyResult<()> {
    let p = Problem {
        dims: d,
        image,
        target,
        logits,
        sigma,
        disp,
        mask,
    };
    let g = Grads {
        logits: g_logits,
        sigma: g_sigma,
        disp: g_disp,
    };
    let mut lens = check_grads(d, grad, &g);
    lens.extend([
        ("lik", lik.len(), d.pixels()),
        ("pi", pi.len(), d.plane_maps()),
        ("t", t.len(), d.plane_maps()),
    ]);
    check_lengths(d, p.bad_length(), &lens)?;
    let row = |sc: &mut Scratch<F>, by, gr: &[F], [lik, pi, t]: [&[F]; 3], out: RowGrads<'_, F>| {
        backward_row(&p, by, gr, sc, RowSaved { lik, pi, t }, out)
    };
    let run = (threads, accumulate);
    par_backward(d, grad, [lik, pi, t], g, run, || Scratch::new(d), row)
}

/// The composition of `compose_forward_*`: inputs logits, sigma, disp, mask; outputs the
/// composed disparity [B,H,W] and the saved u [B,H,N,W] and U [B,H,W].
fn compose_forward<F: Real>(
    dims: Dims,
    [logits, sigma, disp, mask]: [&[F]; 4],
    [out, u, total]: [&mut [F]; 3],
    threads: usize,
) -> PyResult<()> {
    let p = Planes {
        dims,
        logits,
        sigma,
        disp,
        mask,
    };
    let lens = [
        ("out", out.len(), dims.pixels()),
        ("u", u.len(), dims.plane_maps()),
        ("total", total.len(), dims.pixels()),
    ];
    check_lengths(dims, p.bad_length(), &lens)?;
    let row = |sc: &mut ComposeScratch<F>, by, o: &mut [F], kept: [&mut [F]; 2]| {
        compose::forward_row(&p, by, sc, o, kept)
    };
    par_forward(
        dims,
        out,
        [u, total],
        threads,
        || ComposeScratch::new(dims),
        row,
    )
}

/// The gradients of `compose_backward_*`: inputs grad, those of [`compose_forward`] and its
/// outputs (disparity, u, U).
fn compose_backward<F: Real>(
    dims: Dims,
    [grad, logits, sigma, disp, mask, out, u, total]: [&[F]; 8],
    [g_logits, g_sigma, g_disp]: [&mut [F]; 3],
    accumulate: bool,
    threads: usize,
) -> PyResult<()> {
    let p = Planes {
        dims,
        logits,
        sigma,
        disp,
        mask,
    };
    let g = Grads {
        logits: g_logits,
        sigma: g_sigma,
        disp: g_disp,
    };
    let mut lens = check_grads(dims, grad, &g);
    lens.extend([
        ("out", out.len(), dims.pixels()),
        ("u", u.len(), dims.plane_maps()),
        ("total", total.len(), dims.pixels()),
    ]);
    check_lengths(dims, p.bad_length(), &lens)?;
    let row = |sc: &mut ComposeScratch<F>,
               by,
               gr: &[F],
               [out, u, total]: [&[F]; 3],
               g: RowGrads<'_, F>| {
        compose::backward_row(&p, by, gr, sc, ComposeSaved { out, u, total }, g)
    };
    par_backward(
        dims,
        grad,
        [out, u, total],
        g,
        (threads, accumulate),
        || ComposeScratch::new(dims),
        row,
    )
}

/// One Python entry point: the named input arrays, then `dims` (B, N, H, W), then the named
/// output arrays, then the thread count; it takes the arrays as slices (C-contiguous, else
/// ValueError) and runs `$run` on them with the GIL released.
macro_rules! kernel {
    ($(#[$doc:meta])* $name:ident<$t:ty>($($input:ident),+; $($output:ident),+ $(; $flag:ident)?)
        => $run:ident) => {
        $(#[$doc])*
        #[pyfunction]
        #[allow(clippy::too_many_arguments)]
        fn $name(
            py: Python<'_>,
            $($input: PyReadonlyArray1<'_, $t>,)+
            dims: (usize, usize, usize, usize),
            $(mut $output: PyReadwriteArray1<'_, $t>,)+
            $($flag: bool,)?
            threads: usize,
        ) -> PyResult<()> {
            let (batch, planes, height, width) = dims;
            let dims = Dims { batch, planes, height, width };
            let inputs = [$(slice(&$input, stringify!($input))?),+];
            let outputs = [$(slice_mut(&mut $output, stringify!($output))?),+];
            py.detach(|| $run(dims, inputs, outputs, $($flag,)? threads))
        }
    };
}

/// The four entry points of one element type.
macro_rules! kernels {
    ($t:ty: $mll_fwd:ident, $mll_bwd:ident, $compose_fwd:ident, $compose_bwd:ident) => {
        kernel! {
            /// Likelihood [B,H,W] into `out` (see the module doc of `mll.rs` for the layouts).
            $mll_fwd<$t>(image, target, logits, sigma, disp, mask; out, pi, t) => mll_forward
        }
        kernel! {
            /// Gradients of sum(grad * likelihood): logits and sigma as [B,N,H,W], disp as [B,H,N]
            /// (added to the arrays' contents when `accumulate`).
            $mll_bwd<$t>(grad, image, target, logits, sigma, disp, mask, lik, pi, t;
                g_logits, g_sigma, g_disp; accumulate)
                => mll_backward
        }
        kernel! {
            /// Composed disparity [B,H,W] into `out` (see `compose.rs` for the layouts).
            $compose_fwd<$t>(logits, sigma, disp, mask; out, u, total) => compose_forward
        }
        kernel! {
            /// Gradients of sum(grad * disp): logits and sigma as [B,N,H,W], disp as [B,H,N]
            /// (added to the arrays' contents when `accumulate`).
            $compose_bwd<$t>(grad, logits, sigma, disp, mask, out, u, total; g_logits, g_sigma, g_disp;
                accumulate)
                => compose_backward
        }
    };
}

kernels!(f32: mll_forward_f32, mll_backward_f32, compose_forward_f32, compose_backward_f32);
kernels!(f64: mll_forward_f64, mll_backward_f64, compose_forward_f64, compose_backward_f64);

#[pymodule]
fn planedepth_kernels(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("ISA", isa::name())?;
    m.add_function(wrap_pyfunction!(mll_forward_f32, m)?)?;
    m.add_function(wrap_pyfunction!(mll_backward_f32, m)?)?;
    m.add_function(wrap_pyfunction!(mll_forward_f64, m)?)?;
    m.add_function(wrap_pyfunction!(mll_backward_f64, m)?)?;
    m.add_function(wrap_pyfunction!(compose_forward_f32, m)?)?;
    m.add_function(wrap_pyfunction!(compose_backward_f32, m)?)?;
    m.add_function(wrap_pyfunction!(compose_forward_f64, m)?)?;
    m.add_function(wrap_pyfunction!(compose_backward_f64, m)?)?;
    Ok(())
}
