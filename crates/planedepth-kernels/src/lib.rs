//! `planedepth_kernels`: compiled training kernels of `planedepth_train`, a Python extension.
//!
//! `mll_forward_*` / `mll_backward_*` evaluate the fused stereo mixture likelihood of
//! PlaneDepth (paper Eq. 7) and its exact gradient, row-parallel on a rayon pool of the given
//! size (`planedepth_train.rowwarp` calls them on CPU tensors; the formulas and layouts are in
//! `mll.rs`). Arrays are flat, C-contiguous numpy views of torch tensors (f32 or f64); a wrong
//! length raises ValueError naming the array.

mod mll;

use std::sync::{Arc, Mutex};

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
    g_logits: &mut [F],
    g_sigma: &mut [F],
    g_disp: &mut [F],
    threads: usize,
) -> PyResult<()> {
    let d = p.dims;
    let (nw, rows) = (d.planes * d.width, d.batch * d.height);
    check(
        p,
        &[
            ("grad", grad.len(), rows * d.width),
            ("g_logits", g_logits.len(), rows * nw),
            ("g_sigma", g_sigma.len(), rows * nw),
            ("g_disp", g_disp.len(), rows * d.planes),
        ],
    )?;
    let (nw, np) = (nw.max(1), d.planes.max(1));
    pool(threads)?.install(|| {
        g_logits
            .par_chunks_mut(nw)
            .zip(g_sigma.par_chunks_mut(nw))
            .zip(g_disp.par_chunks_mut(np))
            .enumerate()
            .for_each_init(
                || Scratch::new(d),
                |sc, (r, ((gl, gs), gd))| {
                    let g = &grad[r * d.width..(r + 1) * d.width];
                    let out = RowGrads {
                        logits: gl,
                        sigma: gs,
                        disp: gd,
                    };
                    backward_row(p, (r / d.height, r % d.height), g, sc, out)
                },
            );
    });
    Ok(())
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

        /// Gradients of sum(grad * likelihood): logits and sigma as [B,H,N,W], disp as [B,H,N].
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
            py.detach(|| backward(&p, grad, gl, gs, gd, threads))
        }
    };
}

kernels!(mll_forward_f32, mll_backward_f32, f32);
kernels!(mll_forward_f64, mll_backward_f64, f64);

#[pymodule]
fn planedepth_kernels(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(mll_forward_f32, m)?)?;
    m.add_function(wrap_pyfunction!(mll_backward_f32, m)?)?;
    m.add_function(wrap_pyfunction!(mll_forward_f64, m)?)?;
    m.add_function(wrap_pyfunction!(mll_backward_f64, m)?)?;
    Ok(())
}
