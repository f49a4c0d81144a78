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

use std::sync::{Arc, Mutex};

use compose::{ComposeScratch, Planes};
use mll::{backward_row, forward_row, Dims, Problem, Real, RowGrads, Scratch};
use numpy::{Element, PyReadonlyArray1, PyReadwriteArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rayon::prelude::*;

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

fn check<F>(p: &Problem<'_, F>, outputs: &[(&str, usize, usize)]) -> PyResult<()> {
    if let Some((name, got, want)) = p.bad_length() {
        return Err(PyValueError::new_err(format!(
            "{name} has {got} elements, expected {want} for {:?}",
            p.dims
        )));
    }
    for &(name, got, want) in outputs {
        if got != want {
            return Err(PyValueError::new_err(format!(
                "{name} has {got} elements, expected {want} for {:?}",
                p.dims
            )));
        }
    }
    Ok(())
}

/// Gradients of one call: logits and sigma [B,N,H,W], disp [B,H,N].
struct Grads<'a, F> {
    logits: &'a mut [F],
    sigma: &'a mut [F],
    disp: &'a mut [F],
}

fn check_grads<F>(d: Dims, grad: &[F], g: &Grads<'_, F>) -> Vec<(&'static str, usize, usize)> {
    let rows = d.batch * d.height;
    vec![
        ("grad", grad.len(), rows * d.width),
        ("g_logits", g.logits.len(), rows * d.planes * d.width),
        ("g_sigma", g.sigma.len(), rows * d.planes * d.width),
        ("g_disp", g.disp.len(), rows * d.planes),
    ]
}

/// A [B,N,H,W] output written by the row tasks, each into its own (b, i, y) rows.
#[derive(Clone, Copy)]
struct Out<F>(*mut F, usize);

// SAFETY: the pointer is only used by `scatter_rows`, whose tasks write disjoint regions.
unsafe impl<F: Send> Send for Out<F> {}
// SAFETY: as above: no two tasks touch the same element, and nothing reads it meanwhile.
unsafe impl<F: Send> Sync for Out<F> {}

/// Copy row (b, y)'s [N, W] block into the [B,N,H,W] output.
fn scatter_rows<F: Copy>(dst: Out<F>, d: Dims, (b, y): (usize, usize), src: &[F]) {
    for (i, block) in src.chunks_exact(d.width).enumerate() {
        let off = ((b * d.planes + i) * d.height + y) * d.width;
        assert!(off + d.width <= dst.1, "row block outside the output");
        // SAFETY: off..off+W lies inside the output (asserted), which the caller holds mutably
        // for the whole parallel loop, and only the task of row (b, y) writes the W values of
        // (b, i, y), so no two tasks write the same element.
        let out = unsafe { std::slice::from_raw_parts_mut(dst.0.add(off), d.width) };
        out.copy_from_slice(block);
    }
}

/// Run `f(scratch, row index, grad row, row blocks)` over all B*H rows in parallel; the
/// logits and sigma gradients are written in their tensors' own [B,N,H,W] layout.
fn par_backward<F: Real, S>(
    d: Dims,
    grad: &[F],
    g: Grads<'_, F>,
    threads: usize,
    init: impl Fn() -> S + Sync + Send,
    f: impl Fn(&mut S, (usize, usize), &[F], RowGrads<'_, F>) + Sync + Send,
) -> PyResult<()> {
    let (nw, np, w) = ((d.planes * d.width).max(1), d.planes.max(1), d.width.max(1));
    let gl = Out(g.logits.as_mut_ptr(), g.logits.len());
    let gs = Out(g.sigma.as_mut_ptr(), g.sigma.len());
    let disp = g.disp;
    pool(threads)?.install(|| {
        disp.par_chunks_mut(np).enumerate().for_each_init(
            || (init(), vec![F::zero(); nw], vec![F::zero(); nw]),
            |(sc, bl, bs), (r, gd)| {
                let by = (r / d.height, r % d.height);
                let out = RowGrads {
                    logits: bl,
                    sigma: bs,
                    disp: gd,
                };
                f(sc, by, &grad[r * w..(r + 1) * w], out);
                scatter_rows(gl, d, by, bl);
                scatter_rows(gs, d, by, bs);
            },
        );
    });
    Ok(())
}

fn compose_fwd<F: Real>(p: &Planes<'_, F>, out: &mut [F], threads: usize) -> PyResult<()> {
    let d = p.dims;
    if let Some((name, got, want)) = p.bad_length() {
        return Err(PyValueError::new_err(format!(
            "{name} has {got} elements, expected {want} for {d:?}"
        )));
    }
    check_lengths(d, &[("out", out.len(), d.batch * d.height * d.width)])?;
    pool(threads)?.install(|| {
        out.par_chunks_mut(d.width.max(1))
            .enumerate()
            .for_each_init(
                || ComposeScratch::new(d),
                |sc, (r, o)| compose::forward_row(p, r / d.height, r % d.height, sc, o),
            );
    });
    Ok(())
}

fn compose_bwd<F: Real>(
    p: &Planes<'_, F>,
    grad: &[F],
    g: Grads<'_, F>,
    threads: usize,
) -> PyResult<()> {
    let d = p.dims;
    if let Some((name, got, want)) = p.bad_length() {
        return Err(PyValueError::new_err(format!(
            "{name} has {got} elements, expected {want} for {d:?}"
        )));
    }
    check_lengths(d, &check_grads(d, grad, &g))?;
    par_backward(
        d,
        grad,
        g,
        threads,
        || ComposeScratch::new(d),
        |sc, by, gr, out| compose::backward_row(p, by, gr, sc, out),
    )
}

fn check_lengths(d: Dims, outputs: &[(&str, usize, usize)]) -> PyResult<()> {
    for &(name, got, want) in outputs {
        if got != want {
            return Err(PyValueError::new_err(format!(
                "{name} has {got} elements, expected {want} for {d:?}"
            )));
        }
    }
    Ok(())
}

fn forward<F: Real>(p: &Problem<'_, F>, out: &mut [F], threads: usize) -> PyResult<()> {
    let d = p.dims;
    check(p, &[("out", out.len(), d.batch * d.height * d.width)])?;
    pool(threads)?.install(|| {
        out.par_chunks_mut(d.width.max(1))
            .enumerate()
            .for_each_init(
                || Scratch::new(d),
                |sc, (r, o)| forward_row(p, r / d.height, r % d.height, sc, o),
            );
    });
    Ok(())
}

fn backward<F: Real>(
    p: &Problem<'_, F>,
    grad: &[F],
    g: Grads<'_, F>,
    threads: usize,
) -> PyResult<()> {
    let d = p.dims;
    check(p, &check_grads(d, grad, &g))?;
    par_backward(
        d,
        grad,
        g,
        threads,
        || Scratch::new(d),
        |sc, by, gr, out| backward_row(p, by, gr, sc, out),
    )
}

macro_rules! kernels {
    ($fwd:ident, $bwd:ident, $t:ty) => {
        /// Likelihood [B,H,W] into `out` (see the module doc of `mll.rs` for the layouts).
        #[pyfunction]
        #[allow(clippy::too_many_arguments)]
        fn $fwd(
            py: Python<'_>,
            image: PyReadonlyArray1<'_, $t>,
            target: PyReadonlyArray1<'_, $t>,
            logits: PyReadonlyArray1<'_, $t>,
            sigma: PyReadonlyArray1<'_, $t>,
            disp: PyReadonlyArray1<'_, $t>,
            mask: PyReadonlyArray1<'_, $t>,
            dims: (usize, usize, usize, usize),
            mut out: PyReadwriteArray1<'_, $t>,
            threads: usize,
        ) -> PyResult<()> {
            let p = Problem {
                dims: Dims {
                    batch: dims.0,
                    planes: dims.1,
                    height: dims.2,
                    width: dims.3,
                },
                image: slice(&image, "image")?,
                target: slice(&target, "target")?,
                logits: slice(&logits, "logits")?,
                sigma: slice(&sigma, "sigma")?,
                disp: slice(&disp, "disp")?,
                mask: slice(&mask, "mask")?,
            };
            let out = slice_mut(&mut out, "out")?;
            py.detach(|| forward(&p, out, threads))
        }

        /// Gradients of sum(grad * likelihood): logits and sigma as [B,N,H,W], disp as [B,H,N].
        #[pyfunction]
        #[allow(clippy::too_many_arguments)]
        fn $bwd(
            py: Python<'_>,
            grad: PyReadonlyArray1<'_, $t>,
            image: PyReadonlyArray1<'_, $t>,
            target: PyReadonlyArray1<'_, $t>,
            logits: PyReadonlyArray1<'_, $t>,
            sigma: PyReadonlyArray1<'_, $t>,
            disp: PyReadonlyArray1<'_, $t>,
            mask: PyReadonlyArray1<'_, $t>,
            dims: (usize, usize, usize, usize),
            mut g_logits: PyReadwriteArray1<'_, $t>,
            mut g_sigma: PyReadwriteArray1<'_, $t>,
            mut g_disp: PyReadwriteArray1<'_, $t>,
            threads: usize,
        ) -> PyResult<()> {
            let p = Problem {
                dims: Dims {
                    batch: dims.0,
                    planes: dims.1,
                    height: dims.2,
                    width: dims.3,
                },
                image: slice(&image, "image")?,
                target: slice(&target, "target")?,
                logits: slice(&logits, "logits")?,
                sigma: slice(&sigma, "sigma")?,
                disp: slice(&disp, "disp")?,
                mask: slice(&mask, "mask")?,
            };
            let grad = slice(&grad, "grad")?;
            let gl = slice_mut(&mut g_logits, "g_logits")?;
            let gs = slice_mut(&mut g_sigma, "g_sigma")?;
            let gd = slice_mut(&mut g_disp, "g_disp")?;
            let g = Grads {
                logits: gl,
                sigma: gs,
                disp: gd,
            };
            py.detach(|| backward(&p, grad, g, threads))
        }
    };
}

kernels!(mll_forward_f32, mll_backward_f32, f32);
kernels!(mll_forward_f64, mll_backward_f64, f64);

macro_rules! compose_kernels {
    ($fwd:ident, $bwd:ident, $t:ty) => {
        /// Composed disparity [B,H,W] into `out` (see `compose.rs` for the layouts).
        #[pyfunction]
        #[allow(clippy::too_many_arguments)]
        fn $fwd(
            py: Python<'_>,
            logits: PyReadonlyArray1<'_, $t>,
            sigma: PyReadonlyArray1<'_, $t>,
            disp: PyReadonlyArray1<'_, $t>,
            mask: PyReadonlyArray1<'_, $t>,
            dims: (usize, usize, usize, usize),
            mut out: PyReadwriteArray1<'_, $t>,
            threads: usize,
        ) -> PyResult<()> {
            let p = Planes {
                dims: Dims {
                    batch: dims.0,
                    planes: dims.1,
                    height: dims.2,
                    width: dims.3,
                },
                logits: slice(&logits, "logits")?,
                sigma: slice(&sigma, "sigma")?,
                disp: slice(&disp, "disp")?,
                mask: slice(&mask, "mask")?,
            };
            let out = slice_mut(&mut out, "out")?;
            py.detach(|| compose_fwd(&p, out, threads))
        }

        /// Gradients of sum(grad * disp): logits and sigma as [B,N,H,W], disp as [B,H,N].
        #[pyfunction]
        #[allow(clippy::too_many_arguments)]
        fn $bwd(
            py: Python<'_>,
            grad: PyReadonlyArray1<'_, $t>,
            logits: PyReadonlyArray1<'_, $t>,
            sigma: PyReadonlyArray1<'_, $t>,
            disp: PyReadonlyArray1<'_, $t>,
            mask: PyReadonlyArray1<'_, $t>,
            dims: (usize, usize, usize, usize),
            mut g_logits: PyReadwriteArray1<'_, $t>,
            mut g_sigma: PyReadwriteArray1<'_, $t>,
            mut g_disp: PyReadwriteArray1<'_, $t>,
            threads: usize,
        ) -> PyResult<()> {
            let p = Planes {
                dims: Dims {
                    batch: dims.0,
                    planes: dims.1,
                    height: dims.2,
                    width: dims.3,
                },
                logits: slice(&logits, "logits")?,
                sigma: slice(&sigma, "sigma")?,
                disp: slice(&disp, "disp")?,
                mask: slice(&mask, "mask")?,
            };
            let grad = slice(&grad, "grad")?;
            let g = Grads {
                logits: slice_mut(&mut g_logits, "g_logits")?,
                sigma: slice_mut(&mut g_sigma, "g_sigma")?,
                disp: slice_mut(&mut g_disp, "g_disp")?,
            };
            py.detach(|| compose_bwd(&p, grad, g, threads))
        }
    };
}

compose_kernels!(compose_forward_f32, compose_backward_f32, f32);
compose_kernels!(compose_forward_f64, compose_backward_f64, f64);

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
