//! `planedepth._planedepth`: the `planedepth` library as a Python extension (the package
//! `planedepth` re-exports it, see `python/planedepth/__init__.py`). Frames are numpy arrays
//! read in place (C-contiguous H×W×3 uint8); the GIL is released while predicting.

use std::path::PathBuf;

use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray2, PyArray3, PyArrayDescrMethods, PyArrayMethods, PyReadonlyArray3,
    PyUntypedArray, PyUntypedArrayMethods,
};
use planedepth::{
    Camera, Device, Error, Fit, FrameView, InputPrediction, Maps, PostProcess, PredictOptions,
    RuntimeOptions,
};
use pyo3::create_exception;
use pyo3::exceptions::{
    PyException, PyFileNotFoundError, PyRuntimeError, PyTypeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

create_exception!(
    planedepth,
    ModelError,
    PyException,
    "The model file cannot be used: not an ONNX model, not a PlaneDepth export, or its metadata is missing or wrong."
);

/// The Python exception of a library error.
fn py_err(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::ModelFile { .. }
        | Error::Session { .. }
        | Error::NotPlaneDepth { .. }
        | Error::Metadata { .. }
        | Error::PlaneSet(_) => ModelError::new_err(msg),
        Error::Frame { .. } | Error::EmptyBatch | Error::Camera { .. } => {
            PyValueError::new_err(msg)
        }
        _ => PyRuntimeError::new_err(msg),
    }
}

/// `cpu`, `cuda[:N]`, `tensorrt[:N]` or `auto`.
fn device_of(device: &str) -> PyResult<Device> {
    device
        .parse()
        .map_err(|e: String| PyValueError::new_err(format!("device: {e}")))
}

fn post_process_of(name: Option<&str>) -> PyResult<PostProcess> {
    match name.unwrap_or("none") {
        "none" => Ok(PostProcess::None),
        "plain" => Ok(PostProcess::Plain),
        "edge" => Ok(PostProcess::Edge),
        other => Err(PyValueError::new_err(format!(
            "post_process must be None, \"none\", \"plain\" or \"edge\", got {other:?}"
        ))),
    }
}

/// `fit="squash"` or `fit="crop"` with `crop_y` in [0, 1] (0.5 when not given).
fn fit_of(fit: &str, crop_y: Option<f32>) -> PyResult<Fit> {
    match (fit, crop_y) {
        ("squash", None) => Ok(Fit::Squash),
        ("squash", Some(_)) => Err(PyValueError::new_err(
            "crop_y places the band of fit=\"crop\": pass fit=\"crop\" too",
        )),
        ("crop", y) => Fit::crop(y.unwrap_or(0.5))
            .map_err(|_| PyValueError::new_err(format!("crop_y must be in [0, 1], got {y:?}"))),
        (other, _) => Err(PyValueError::new_err(format!(
            "fit must be \"squash\" or \"crop\", got {other:?}"
        ))),
    }
}

fn camera_of(intrinsics: Option<(f64, f64, f64, f64)>) -> PyResult<Camera> {
    match intrinsics {
        None => Ok(Camera::Kitti),
        Some((fx, fy, cx, cy)) => planedepth::camera::checked_intrinsics([fx, fy, cx, cy])
            .map(Camera::Intrinsics)
            .map_err(|e| PyValueError::new_err(format!("intrinsics: {e}"))),
    }
}

/// Checks one image argument and borrows it: a numpy array, dtype uint8, H×W×3, not empty,
/// C-contiguous. `which` names it in messages (`image`, `image[2]`).
fn borrow_image<'py>(obj: &Bound<'py, PyAny>, which: &str) -> PyResult<PyReadonlyArray3<'py, u8>> {
    let py = obj.py();
    let arr = obj.cast::<PyUntypedArray>().map_err(|_| {
        let ty = obj
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "?".into());
        PyTypeError::new_err(format!(
            "{which} must be a numpy.ndarray of shape (H, W, 3) and dtype uint8 (RGB), got {ty}"
        ))
    })?;
    if !arr.dtype().is_equiv_to(&numpy::dtype::<u8>(py)) {
        return Err(PyTypeError::new_err(format!(
            "{which} must have dtype uint8 (RGB, 0-255), got {}",
            arr.dtype()
        )));
    }
    let shape = arr.shape().to_vec();
    if shape.len() != 3 || shape[2] != 3 {
        return Err(PyValueError::new_err(format!(
            "{which} must have shape (H, W, 3) (RGB), got {shape:?}"
        )));
    }
    if shape[0] == 0 || shape[1] == 0 {
        return Err(PyValueError::new_err(format!(
            "{which} is empty (shape {shape:?})"
        )));
    }
    if !arr.is_c_contiguous() {
        return Err(PyValueError::new_err(format!(
            "{which} is not C-contiguous (strides {:?}): pass numpy.ascontiguousarray({which})",
            arr.strides()
        )));
    }
    let typed = obj.cast::<PyArray3<u8>>()?;
    Ok(typed.readonly())
}

/// One frame's prediction at its input's size (numpy arrays).
#[pyclass(module = "planedepth", name = "Prediction", frozen)]
struct Prediction {
    full: InputPrediction,
}

fn map2<'py>(
    py: Python<'py>,
    v: &[f32],
    w: usize,
    h: usize,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let a = Array2::from_shape_vec((h, w), v.to_vec())
        .map_err(|e| PyRuntimeError::new_err(format!("internal: map shape: {e}")))?;
    Ok(a.into_pyarray(py))
}

#[pymethods]
impl Prediction {
    /// Metric depth in metres, (H, W) float32, 0 where invalid, NaN outside the band of
    /// `fit="crop"`.
    #[getter]
    fn depth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        map2(py, &self.full.depth_m, self.full.width, self.full.height)
    }

    /// Disparity in pixels of the input width, (H, W) float32.
    #[getter]
    fn disparity<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        map2(py, &self.full.disparity, self.full.width, self.full.height)
    }

    /// Ground probability (sum of the ground planes' weights), (H, W) float32 in [0, 1].
    #[getter]
    fn ground<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        map2(
            py,
            &self.full.ground_prob,
            self.full.width,
            self.full.height,
        )
    }

    /// Confidence (share of the likeliest plane), (H, W) float32 in [0, 1].
    #[getter]
    fn confidence<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        map2(py, &self.full.confidence, self.full.width, self.full.height)
    }

    /// The camera used for metres and points: (fx, fy, cx, cy) in input pixels.
    #[getter]
    fn intrinsics(&self) -> (f32, f32, f32, f32) {
        let [fx, fy, cx, cy] = self.full.intrinsics;
        (fx, fy, cx, cy)
    }

    /// (H, W) bool: ground probability above `threshold`.
    #[pyo3(signature = (threshold = 0.5))]
    fn ground_mask<'py>(
        &self,
        py: Python<'py>,
        threshold: f32,
    ) -> PyResult<Bound<'py, PyArray2<bool>>> {
        let v: Vec<bool> = self
            .full
            .ground_prob
            .iter()
            .map(|&g| g > threshold)
            .collect();
        let a = Array2::from_shape_vec((self.full.height, self.full.width), v)
            .map_err(|e| PyRuntimeError::new_err(format!("internal: map shape: {e}")))?;
        Ok(a.into_pyarray(py))
    }

    /// (N, 3) float32: every valid pixel back-projected, camera frame (x right, y down,
    /// z forward), metres.
    fn points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let pts = self.full.points();
        let flat: Vec<f32> = pts.iter().flat_map(|(p, _)| *p).collect();
        let a = Array2::from_shape_vec((pts.len(), 3), flat)
            .map_err(|e| PyRuntimeError::new_err(format!("internal: points shape: {e}")))?;
        Ok(a.into_pyarray(py))
    }

    fn __repr__(&self) -> String {
        format!(
            "Prediction({}x{}, depth {:.2}..{:.2} m)",
            self.full.width,
            self.full.height,
            self.full
                .depth_m
                .iter()
                .copied()
                .filter(|z| *z > 0.0)
                .fold(f32::INFINITY, f32::min),
            self.full.depth_m.iter().copied().fold(0.0, f32::max)
        )
    }
}

/// An opened PlaneDepth model (an ONNX export with `planedepth.*` metadata).
#[pyclass(module = "planedepth", name = "Predictor", frozen, subclass)]
struct Predictor {
    inner: planedepth::Predictor,
}

#[pymethods]
impl Predictor {
    #[new]
    #[pyo3(signature = (model = None, device = "cpu", threads = 0, ort_lib = None))]
    fn new(
        py: Python<'_>,
        model: Option<PathBuf>,
        device: &str,
        threads: usize,
        ort_lib: Option<PathBuf>,
    ) -> PyResult<Self> {
        let device = device_of(device)?;
        let model = match model {
            Some(m) => m,
            None => planedepth::default_model().ok_or_else(|| {
                PyFileNotFoundError::new_err(
                    "no model given and the bundled models/planedepth-tiny-synth.onnx was not found (set PLANEDEPTH_MODEL or pass model=)",
                )
            })?,
        };
        if !model.exists() {
            return Err(PyFileNotFoundError::new_err(format!(
                "model {} does not exist",
                model.display()
            )));
        }
        let opts = RuntimeOptions {
            ort_lib,
            device,
            ..RuntimeOptions::with_threads(threads)
        };
        let inner = py
            .detach(|| planedepth::Predictor::open(&model, &opts))
            .map_err(py_err)?;
        Ok(Predictor { inner })
    }

    /// The model's metadata: every `planedepth.*` key (prefix stripped), the sizes and the
    /// plane set as numbers, the rest as text.
    #[getter]
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let i = self.inner.info();
        let d = PyDict::new(py);
        for (k, v) in &i.all {
            d.set_item(k, v)?;
        }
        d.set_item("width", i.width)?;
        d.set_item("height", i.height)?;
        d.set_item("n_vertical", i.n_vertical)?;
        d.set_item("n_ground", i.n_ground)?;
        d.set_item("n_planes", i.n_planes())?;
        d.set_item("d_min", i.d_min)?;
        d.set_item("d_max", i.d_max)?;
        d.set_item("h_min", i.h_min)?;
        d.set_item("h_max", i.h_max)?;
        d.set_item("baseline_m", i.baseline_m)?;
        d.set_item("fx_norm", i.fx_norm)?;
        d.set_item("variant", i.variant.as_str())?;
        d.set_item("model", self.inner.model_path().display().to_string())?;
        let choice = self.inner.device().map_err(py_err)?;
        d.set_item("device", choice.device.to_string())?;
        d.set_item("providers", planedepth::device::providers_offered())?;
        Ok(d)
    }

    /// Predicts one frame (a numpy array) or a batch (a list of arrays, sizes may differ).
    #[pyo3(signature = (image, intrinsics = None, post_process = None, fit = "squash", crop_y = None))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        image: &Bound<'py, PyAny>,
        intrinsics: Option<(f64, f64, f64, f64)>,
        post_process: Option<&str>,
        fit: &str,
        crop_y: Option<f32>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let camera = camera_of(intrinsics)?;
        let opts = PredictOptions {
            post_process: post_process_of(post_process)?,
            fit: fit_of(fit, crop_y)?,
        };
        let single = !image.is_instance_of::<PyList>();
        let arrays: Vec<PyReadonlyArray3<'py, u8>> = if single {
            vec![borrow_image(image, "image")?]
        } else {
            let list = image.cast::<PyList>()?;
            if list.is_empty() {
                return Err(PyValueError::new_err("the list of images is empty"));
            }
            list.iter()
                .enumerate()
                .map(|(i, o)| borrow_image(&o, &format!("image[{i}]")))
                .collect::<PyResult<_>>()?
        };
        let mut views = Vec::with_capacity(arrays.len());
        for a in &arrays {
            let s = a.shape();
            let (h, w) = (s[0], s[1]);
            let px = a
                .as_slice()
                .map_err(|e| PyValueError::new_err(format!("image: {e}")))?;
            views.push(FrameView::packed(px, w, h));
        }
        let inner = &self.inner;
        let full: Vec<InputPrediction> = py
            .detach(|| {
                inner
                    .predict(&views, &camera, &opts)?
                    .iter()
                    .map(|p| p.at_input_size(Maps::ALL))
                    .collect::<planedepth::Result<Vec<_>>>()
            })
            .map_err(py_err)?;
        let mut out: Vec<Bound<'py, Prediction>> = Vec::with_capacity(full.len());
        for f in full {
            out.push(Bound::new(py, Prediction { full: f })?);
        }
        if single {
            Ok(out.swap_remove(0).into_any())
        } else {
            Ok(PyList::new(py, out)?.into_any())
        }
    }

    fn __repr__(&self) -> String {
        let (w, h) = self.inner.network_size();
        format!(
            "Predictor({}, {w}x{h}, {} planes)",
            self.inner.model_path().display(),
            self.inner.info().n_planes()
        )
    }
}

#[pymodule]
fn _planedepth(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Predictor>()?;
    m.add_class::<Prediction>()?;
    m.add("ModelError", m.py().get_type::<ModelError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
