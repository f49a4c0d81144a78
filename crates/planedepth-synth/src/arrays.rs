//! Validation of the numpy arguments: shapes, contiguity and index ranges, each failure a
//! ValueError naming the argument and the problem.

use numpy::{Element, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::PyErr;

use crate::raycast::Cull;

/// A ValueError with this message.
pub fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// The elements of a C-contiguous 1-D array.
pub fn slice<'a, T: Element>(a: &'a PyReadonlyArray1<'_, T>, name: &str) -> Result<&'a [T], PyErr> {
    a.as_slice()
        .map_err(|_| value_error(format!("{name} must be C-contiguous")))
}

/// The rows of an (n, N) C-contiguous float32 array as fixed-size records.
pub fn rows<const N: usize>(
    a: &PyReadonlyArray2<'_, f32>,
    name: &str,
) -> Result<Vec<[f32; N]>, PyErr> {
    let shape = a.shape();
    if shape[1] != N {
        return Err(value_error(format!(
            "{name} has shape {shape:?}, expected (n, {N})"
        )));
    }
    let s = a
        .as_slice()
        .map_err(|_| value_error(format!("{name} must be C-contiguous")))?;
    Ok(s.chunks_exact(N)
        .map(|c| std::array::from_fn(|i| c[i]))
        .collect())
}

/// A ray grid (R, C, 4) float32: its records, rows and columns.
pub fn grid<'a>(rays: &'a PyReadonlyArray3<'_, f32>) -> Result<(&'a [f32], usize, usize), PyErr> {
    let shape = rays.shape();
    if shape[2] != 4 {
        return Err(value_error(format!(
            "rays has shape {shape:?}, expected (rows, cols, 4)"
        )));
    }
    let (r, c) = (shape[0], shape[1]);
    let s = rays
        .as_slice()
        .map_err(|_| value_error("rays must be C-contiguous"))?;
    Ok((s, r, c))
}

/// Box extents lo/hi, (N, 3) float64 each.
#[allow(clippy::type_complexity)]
pub fn boxes(
    lo: &PyReadonlyArray2<'_, f64>,
    hi: &PyReadonlyArray2<'_, f64>,
) -> Result<(Vec<[f64; 3]>, Vec<[f64; 3]>), PyErr> {
    let mut out = Vec::with_capacity(2);
    for (name, a) in [("lo", lo), ("hi", hi)] {
        let shape = a.shape();
        if shape[1] != 3 {
            return Err(value_error(format!(
                "{name} has shape {shape:?}, expected (n, 3)"
            )));
        }
        let s = a
            .as_slice()
            .map_err(|_| value_error(format!("{name} must be C-contiguous")))?;
        out.push(
            s.chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect::<Vec<_>>(),
        );
    }
    let hi_v = out.pop().unwrap_or_default();
    let lo_v = out.pop().unwrap_or_default();
    if lo_v.len() != hi_v.len() {
        return Err(value_error(format!(
            "lo has {} boxes, hi {}",
            lo_v.len(),
            hi_v.len()
        )));
    }
    Ok((lo_v, hi_v))
}

/// Validated culling arguments (owned), see `raycast::Cull`.
pub struct Rects {
    rects: Vec<[usize; 4]>,
    ids: Vec<usize>,
    bound: Option<Vec<f32>>,
}

impl Rects {
    /// The borrowed form the caster takes.
    pub fn view(&self) -> Cull<'_> {
        Cull {
            rects: &self.rects,
            ids: &self.ids,
            bound: self.bound.as_deref(),
        }
    }
}

/// rects (K, 4) int64 (r0, r1, c0, c1) within a rows x cols grid, ids (K,) int64 box indices
/// below n_boxes, bound (K,) float32 or None.
pub fn cull(
    rects: &PyReadonlyArray2<'_, i64>,
    ids: &PyReadonlyArray1<'_, i64>,
    bound: Option<&PyReadonlyArray1<'_, f32>>,
    rows: usize,
    cols: usize,
    n_boxes: usize,
) -> Result<Rects, PyErr> {
    let shape = rects.shape();
    if shape[1] != 4 {
        return Err(value_error(format!(
            "rects has shape {shape:?}, expected (k, 4)"
        )));
    }
    let rs = rects
        .as_slice()
        .map_err(|_| value_error("rects must be C-contiguous"))?;
    let id_s = slice(ids, "ids")?;
    let k = shape[0];
    if id_s.len() != k {
        return Err(value_error(format!(
            "ids has {} entries, rects {k}",
            id_s.len()
        )));
    }
    let bound = match bound {
        Some(b) => {
            let b = slice(b, "bound")?;
            if b.len() != k {
                return Err(value_error(format!(
                    "bound has {} entries, rects {k}",
                    b.len()
                )));
            }
            Some(b.to_vec())
        }
        None => None,
    };
    let mut out = Vec::with_capacity(k);
    for (i, r) in rs.chunks_exact(4).enumerate() {
        let ok = r[0] >= 0
            && r[0] <= r[1]
            && r[1] as u64 <= rows as u64
            && r[2] >= 0
            && r[2] <= r[3]
            && r[3] as u64 <= cols as u64;
        if !ok {
            return Err(value_error(format!(
                "rects[{i}] = {r:?} is not a rectangle within the {rows}x{cols} grid"
            )));
        }
        out.push([r[0] as usize, r[1] as usize, r[2] as usize, r[3] as usize]);
    }
    let mut idv = Vec::with_capacity(k);
    for (i, &id) in id_s.iter().enumerate() {
        if id < 0 || id as u64 >= n_boxes as u64 {
            return Err(value_error(format!(
                "ids[{i}] = {id} is not one of the {n_boxes} boxes"
            )));
        }
        idv.push(id as usize);
    }
    Ok(Rects {
        rects: out,
        ids: idv,
        bound,
    })
}
