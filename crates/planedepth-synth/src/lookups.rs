//! Python bindings of the texture lookups (for tests and tools; the shader calls them
//! directly): filtered noise, multi-layer noise, stripe and band coverage over 1-D arrays.

use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;

use crate::arrays::{slice, value_error};
use crate::texture::{self, Lines, Texel};
use crate::PyNoiseTables;

/// noise(tables, s, t, footprint, texel) -> unit-std noise at surface coordinates (s, t) (m),
/// trilinearly filtered to the footprint (m); 1-D float32 arrays of one length.
#[pyfunction]
pub fn noise<'py>(
    py: Python<'py>,
    tables: PyRef<'_, PyNoiseTables>,
    s: PyReadonlyArray1<'_, f32>,
    t: PyReadonlyArray1<'_, f32>,
    footprint: PyReadonlyArray1<'_, f32>,
    texel: f64,
) -> PyResult<Bound<'py, PyArray1<f32>>> {
    let (inv, tab) = (Texel::new(texel).inv, &tables.inner);
    map3(py, &s, &t, &footprint, |a, b, f| tab.noise(a, b, f, inv))
}

/// multi_noise(tables, s, t, footprint, texel): fine filtered noise plus the coarse layer.
#[pyfunction]
pub fn multi_noise<'py>(
    py: Python<'py>,
    tables: PyRef<'_, PyNoiseTables>,
    s: PyReadonlyArray1<'_, f32>,
    t: PyReadonlyArray1<'_, f32>,
    footprint: PyReadonlyArray1<'_, f32>,
    texel: f64,
) -> PyResult<Bound<'py, PyArray1<f32>>> {
    let (tx, tab) = (Texel::new(texel), &tables.inner);
    map3(py, &s, &t, &footprint, |a, b, f| tab.multi(a, b, f, tx))
}

/// stripes(coord, period, width, footprint): box-filtered coverage of lines of `width` every
/// `period` (m) through the pixel footprint (m).
#[pyfunction]
pub fn stripes<'py>(
    py: Python<'py>,
    coord: PyReadonlyArray1<'_, f32>,
    period: f64,
    width: f64,
    footprint: PyReadonlyArray1<'_, f32>,
) -> PyResult<Bound<'py, PyArray1<f32>>> {
    let lines = Lines::new(period, width);
    map3(py, &coord, &footprint, &footprint, |c, f, _| {
        lines.coverage(c, f)
    })
}

/// pulse(coord, width, footprint): box-filtered coverage of the band |coord| < width / 2.
#[pyfunction]
pub fn pulse<'py>(
    py: Python<'py>,
    coord: PyReadonlyArray1<'_, f32>,
    width: f64,
    footprint: PyReadonlyArray1<'_, f32>,
) -> PyResult<Bound<'py, PyArray1<f32>>> {
    let half = (0.5 * width) as f32;
    map3(py, &coord, &footprint, &footprint, |c, f, _| {
        texture::pulse(c, half, f)
    })
}

/// f applied elementwise to three 1-D float32 arrays of one length.
fn map3<'py>(
    py: Python<'py>,
    a: &PyReadonlyArray1<'_, f32>,
    b: &PyReadonlyArray1<'_, f32>,
    c: &PyReadonlyArray1<'_, f32>,
    f: impl Fn(f32, f32, f32) -> f32,
) -> PyResult<Bound<'py, PyArray1<f32>>> {
    let (a, b, c) = (
        slice(a, "first array")?,
        slice(b, "second array")?,
        slice(c, "footprint")?,
    );
    if a.len() != b.len() || a.len() != c.len() {
        return Err(value_error(format!(
            "arrays of lengths {}, {}, {}: must be equal",
            a.len(),
            b.len(),
            c.len()
        )));
    }
    let out: Vec<f32> = a
        .iter()
        .zip(b)
        .zip(c)
        .map(|((&x, &y), &z)| f(x, y, z))
        .collect();
    Ok(PyArray1::from_vec(py, out))
}
