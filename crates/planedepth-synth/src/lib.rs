//! `planedepth_synth`: the compiled per-pixel core of the synthetic KITTI-layout world
//! (`planedepth_train.synth`), a Python extension module.
//!
//! Python builds the scenes, the box rectangles (culling), the noise tables, tone mapping
//! and files; this module casts the rays (exact ground planes and box slabs, nearest box
//! first) and shades camera views (materials, windows, bricks, wheels, lane markings, sky,
//! Lambert light, footprint-filtered noise), single-threaded per call. The lidar uses the
//! same caster as the cameras. It also encodes the generator's PNGs (`encode_png`). Bad
//! arrays raise ValueError (shapes) or TypeError (dtypes).

mod arrays;
mod encode;
mod lookups;
mod raycast;
mod scene;
mod shading;
mod texture;

use std::sync::Arc;

use numpy::{
    PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3,
    PyReadwriteArray2, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use arrays::{boxes, cull, grid, rows, slice, value_error, Rects};
use raycast::{Ground, Hits};
use scene::{BoxAttrs, FrameBoxes, Markings, SceneData};
use shading::Shader;
use texture::NoiseTables;

/// The noise mip pyramid (`texture.noise_tables()`), copied once per process.
#[pyclass(name = "NoiseTables", frozen)]
pub(crate) struct PyNoiseTables {
    pub(crate) inner: Arc<NoiseTables>,
}

#[pymethods]
impl PyNoiseTables {
    /// NoiseTables(cells (n, 8) float32, offsets (11,) int64, lv3 (128 * 128, 4) float32).
    #[new]
    fn new(
        cells: PyReadonlyArray2<'_, f32>,
        offsets: PyReadonlyArray1<'_, i64>,
        lv3: PyReadonlyArray2<'_, f32>,
    ) -> PyResult<Self> {
        let cells = rows::<8>(&cells, "cells")?;
        let lv3 = rows::<4>(&lv3, "lv3")?;
        let inner =
            NoiseTables::new(cells, slice(&offsets, "offsets")?, lv3).map_err(value_error)?;
        Ok(Self {
            inner: Arc::new(inner),
        })
    }
}

/// One drive's scene as the caster and the shader see it (`scene.Scene`).
#[pyclass(name = "Scene", frozen)]
struct PyScene {
    data: SceneData,
    tex: Arc<NoiseTables>,
}

#[pymethods]
impl PyScene {
    /// Scene(tables, road, cls, style, color, tex_off, windows, light): `road` a scene.Road,
    /// per-box arrays cls (N,) uint8, style (N,) uint8, color (N, 3) float32, tex_off (N, 2)
    /// float32, windows (N, 5) float32, and the light dict (sun, ambient, sky_off).
    #[new]
    #[allow(clippy::too_many_arguments)] // one argument per field of scene.Scene it mirrors
    fn new(
        tables: PyRef<'_, PyNoiseTables>,
        road: &Bound<'_, PyAny>,
        cls: PyReadonlyArray1<'_, u8>,
        style: PyReadonlyArray1<'_, u8>,
        color: PyReadonlyArray2<'_, f32>,
        tex_off: PyReadonlyArray2<'_, f32>,
        windows: PyReadonlyArray2<'_, f32>,
        light: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let f = |name: &str| -> PyResult<f64> { road.getattr(name)?.extract() };
        let b = |name: &str| -> PyResult<bool> { road.getattr(name)?.extract() };
        let ground = Ground {
            half_width: f("half_width")? as f32,
            kerb_height: f("kerb_height")? as f32,
            sidewalk_width: f("sidewalk_width")? as f32,
        };
        let marks = Markings {
            lane_width: f("lane_width")?,
            centre_line: b("centre_line")?,
            edge_lines: b("edge_lines")?,
            dash: f("dash")?,
            gap: f("gap")?,
        };
        let boxes = BoxAttrs {
            cls: slice(&cls, "cls")?.to_vec(),
            style: slice(&style, "style")?.to_vec(),
            color: rows::<3>(&color, "color")?,
            tex_off: rows::<2>(&tex_off, "tex_off")?,
            windows: rows::<5>(&windows, "windows")?,
        };
        let n = boxes.cls.len();
        for (name, len) in [
            ("style", boxes.style.len()),
            ("color", boxes.color.len()),
            ("tex_off", boxes.tex_off.len()),
            ("windows", boxes.windows.len()),
        ] {
            if len != n {
                return Err(value_error(format!(
                    "Scene: {name} has {len} rows, cls has {n}"
                )));
            }
        }
        let sun: [f32; 3] = light
            .get_item("sun")?
            .extract::<Vec<f32>>()?
            .try_into()
            .map_err(|_| value_error("Scene: light['sun'] must have 3 values"))?;
        let sky_off: [f32; 2] = light
            .get_item("sky_off")?
            .extract::<Vec<f32>>()?
            .try_into()
            .map_err(|_| value_error("Scene: light['sky_off'] must have 2 values"))?;
        let ambient: f64 = light.get_item("ambient")?.extract()?;
        let data = SceneData {
            ground,
            marks,
            boxes,
            lut: scene::light_lut(sun, ambient),
            sky_off,
        };
        Ok(Self {
            data,
            tex: Arc::clone(&tables.inner),
        })
    }
}

/// Everything a cast needs from the arguments, validated.
struct CastInput<'a> {
    rays: &'a [f32],
    rows: usize,
    cols: usize,
    lo: Vec<[f32; 3]>,
    hi: Vec<[f32; 3]>,
    rects: Rects,
    origin: [f32; 3],
    /// the boxes in world coordinates (shading's per-frame tables)
    world: (Vec<[f64; 3]>, Vec<[f64; 3]>),
}

#[allow(clippy::too_many_arguments)] // the arrays of one cast, as the Python callers hold them
fn cast_input<'a>(
    sc: &PyScene,
    rays: &'a PyReadonlyArray3<'_, f32>,
    origin: [f64; 3],
    lo: &PyReadonlyArray2<'_, f64>,
    hi: &PyReadonlyArray2<'_, f64>,
    rects: &PyReadonlyArray2<'_, i64>,
    ids: &PyReadonlyArray1<'_, i64>,
    bound: Option<&PyReadonlyArray1<'_, f32>>,
) -> PyResult<CastInput<'a>> {
    let (rays_s, nr, nc) = grid(rays)?;
    let (wlo, whi) = boxes(lo, hi)?;
    if wlo.len() != sc.data.boxes.cls.len() {
        return Err(value_error(format!(
            "lo/hi have {} boxes, the scene {}",
            wlo.len(),
            sc.data.boxes.cls.len()
        )));
    }
    let rel = |v: &[[f64; 3]]| {
        v.iter()
            .map(|b| std::array::from_fn(|a| (b[a] - origin[a]) as f32))
            .collect()
    };
    let input = CastInput {
        rays: rays_s,
        rows: nr,
        cols: nc,
        lo: rel(&wlo),
        hi: rel(&whi),
        rects: cull(rects, ids, bound, nr, nc, wlo.len())?,
        world: (wlo, whi),
        origin: origin.map(|v| v as f32),
    };
    Ok(input)
}

fn run_cast(sc: &PyScene, c: &CastInput) -> (Hits, Vec<u8>) {
    let cl = c.rects.view();
    raycast::cast(
        c.rays,
        c.cols,
        c.origin,
        &sc.data.ground,
        (&c.lo, &c.hi, &sc.data.boxes.cls),
        &cl,
    )
}

/// render_view(scene, rays, origin, lo, hi, rects, ids, bound, pixel_angle) ->
/// (rgb (H, W, 3) float32 linear, t (H, W) float32 depth (inf = none), cls (H, W) uint8).
///
/// rays (H, W, 4) float32: world-axis camera ray (camera z = 1) and its length per pixel;
/// origin the camera centre; lo/hi (N, 3) float64 the world boxes at this time; rects (K, 4)
/// int64 pixel rectangles (r0, r1, c0, c1) of the boxes ids (K,) to test, bound (K,) float32
/// lower bounds of their depth (or None); pixel_angle = 1 / f.
#[pyfunction]
#[pyo3(signature = (scene, rays, origin, lo, hi, rects, ids, bound, pixel_angle))]
#[allow(clippy::too_many_arguments)] // the arrays of one view, as camera.render_view holds them
fn render_view<'py>(
    py: Python<'py>,
    scene: PyRef<'_, PyScene>,
    rays: PyReadonlyArray3<'_, f32>,
    origin: [f64; 3],
    lo: PyReadonlyArray2<'_, f64>,
    hi: PyReadonlyArray2<'_, f64>,
    rects: PyReadonlyArray2<'_, i64>,
    ids: PyReadonlyArray1<'_, i64>,
    bound: Option<PyReadonlyArray1<'_, f32>>,
    pixel_angle: f64,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let c = cast_input(
        &scene,
        &rays,
        origin,
        &lo,
        &hi,
        &rects,
        &ids,
        bound.as_ref(),
    )?;
    let (hits, cls) = run_cast(&scene, &c);
    let frame = FrameBoxes::new(&scene.data.boxes, &c.world.0, &c.world.1);
    let shader = Shader {
        scene: &scene.data,
        tex: &scene.tex,
        frame: &frame,
        origin: c.origin,
        pixel_angle: pixel_angle as f32,
    };
    let (rgb, cls) = shader.shade(c.rays, &hits, &cls);
    let (h, w) = (c.rows, c.cols);
    Ok((
        PyArray1::from_vec(py, rgb).reshape([h, w, 3])?.into_any(),
        PyArray1::from_vec(py, hits.t).reshape([h, w])?.into_any(),
        PyArray1::from_vec(py, cls).reshape([h, w])?.into_any(),
    ))
}

/// cast(scene, rays, origin, lo, hi, rects, ids, bound) -> (t, cls, obj, code), each (R, C):
/// the nearest hit of every ray of the grid (rays (R, C, 4) float32 world directions, 4th
/// value unused here) from `origin`: ray parameter (inf = none), class id, box index (-1 =
/// ground or nothing) and the entry face code (0..5 box faces lo x, hi x, lo y, hi y, lo z,
/// hi z; 6 elsewhere). Arguments as for render_view.
#[pyfunction]
#[pyo3(signature = (scene, rays, origin, lo, hi, rects, ids, bound))]
#[allow(clippy::too_many_arguments)] // the arrays of one cast, as lidar.scan holds them
#[allow(clippy::type_complexity)]
fn cast<'py>(
    py: Python<'py>,
    scene: PyRef<'_, PyScene>,
    rays: PyReadonlyArray3<'_, f32>,
    origin: [f64; 3],
    lo: PyReadonlyArray2<'_, f64>,
    hi: PyReadonlyArray2<'_, f64>,
    rects: PyReadonlyArray2<'_, i64>,
    ids: PyReadonlyArray1<'_, i64>,
    bound: Option<PyReadonlyArray1<'_, f32>>,
) -> PyResult<(
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
)> {
    let c = cast_input(
        &scene,
        &rays,
        origin,
        &lo,
        &hi,
        &rects,
        &ids,
        bound.as_ref(),
    )?;
    let (hits, cls) = run_cast(&scene, &c);
    let (h, w) = (c.rows, c.cols);
    Ok((
        PyArray1::from_vec(py, hits.t).reshape([h, w])?.into_any(),
        PyArray1::from_vec(py, cls).reshape([h, w])?.into_any(),
        PyArray1::from_vec(py, hits.obj).reshape([h, w])?.into_any(),
        PyArray1::from_vec(py, hits.code)
            .reshape([h, w])?
            .into_any(),
    ))
}

/// cast_boxes(rays, lo, hi, rects, ids, bound, t, obj, code): the slab test of the boxes
/// ids (lo/hi (N, 3) float64 relative to the ray origin) on their rectangles, nearest bound
/// first, updating t (R, C) float32, obj (R, C) int32 and code (R, C) uint8 in place where a
/// box is strictly nearer than what they hold (the box part of `cast`).
#[pyfunction]
#[pyo3(signature = (rays, lo, hi, rects, ids, bound, t, obj, code))]
#[allow(clippy::too_many_arguments)] // the in/out arrays of the cast
fn cast_boxes(
    rays: PyReadonlyArray3<'_, f32>,
    lo: PyReadonlyArray2<'_, f64>,
    hi: PyReadonlyArray2<'_, f64>,
    rects: PyReadonlyArray2<'_, i64>,
    ids: PyReadonlyArray1<'_, i64>,
    bound: Option<PyReadonlyArray1<'_, f32>>,
    mut t: PyReadwriteArray2<'_, f32>,
    mut obj: PyReadwriteArray2<'_, i32>,
    mut code: PyReadwriteArray2<'_, u8>,
) -> PyResult<()> {
    let (rays_s, nr, nc) = grid(&rays)?;
    let (wlo, whi) = boxes(&lo, &hi)?;
    let rects = cull(&rects, &ids, bound.as_ref(), nr, nc, wlo.len())?;
    for (name, shape) in [
        ("t", t.shape().to_vec()),
        ("obj", obj.shape().to_vec()),
        ("code", code.shape().to_vec()),
    ] {
        if shape != [nr, nc] {
            return Err(value_error(format!(
                "cast_boxes: {name} has shape {shape:?}, rays {nr}x{nc}"
            )));
        }
    }
    let f32s = |v: &[[f64; 3]]| v.iter().map(|b| b.map(|x| x as f32)).collect::<Vec<_>>();
    let mut hits = Hits {
        t: slice_rw(&mut t)?.to_vec(),
        obj: slice_rw(&mut obj)?.to_vec(),
        code: slice_rw(&mut code)?.to_vec(),
    };
    raycast::cast_boxes(
        &raycast::inverses(rays_s),
        nc,
        &f32s(&wlo),
        &f32s(&whi),
        &rects.view(),
        &mut hits,
    );
    slice_rw(&mut t)?.copy_from_slice(&hits.t);
    slice_rw(&mut obj)?.copy_from_slice(&hits.obj);
    slice_rw(&mut code)?.copy_from_slice(&hits.code);
    Ok(())
}

fn slice_rw<'a, T: numpy::Element>(a: &'a mut PyReadwriteArray2<'_, T>) -> PyResult<&'a mut [T]> {
    a.as_slice_mut()
        .map_err(|_| value_error("in/out array must be C-contiguous"))
}

/// The extension module.
#[pymodule]
fn planedepth_synth(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyNoiseTables>()?;
    m.add_class::<PyScene>()?;
    m.add_function(wrap_pyfunction!(render_view, m)?)?;
    m.add_function(wrap_pyfunction!(cast, m)?)?;
    m.add_function(wrap_pyfunction!(cast_boxes, m)?)?;
    m.add_function(wrap_pyfunction!(lookups::noise, m)?)?;
    m.add_function(wrap_pyfunction!(lookups::multi_noise, m)?)?;
    m.add_function(wrap_pyfunction!(lookups::stripes, m)?)?;
    m.add_function(wrap_pyfunction!(lookups::pulse, m)?)?;
    m.add_function(wrap_pyfunction!(encode::encode_png, m)?)?;
    // the class and style ids compiled in, so Python can check them against scene.py
    let ids = [
        ("SKY", raycast::SKY),
        ("ROAD", raycast::ROAD),
        ("LANE", raycast::LANE),
        ("SIDEWALK", raycast::SIDEWALK),
        ("KERB", raycast::KERB),
        ("TERRAIN", raycast::TERRAIN),
        ("PLASTER", scene::PLASTER),
        ("BRICK", scene::BRICK),
        ("CONCRETE", scene::CONCRETE),
        ("LEAVES", scene::LEAVES),
        ("BARK", scene::BARK),
        ("METAL", scene::METAL),
        ("PAINT", scene::PAINT),
        ("GLASS", scene::GLASS),
    ];
    for (name, value) in ids {
        m.add(name, value)?;
    }
    Ok(())
}
