//! [`Predictor`]: an opened model and the per-frame way from pixels to depth — resize to
//! the network input, the network, then the plane maps (Eqs. 2–3), the official
//! Laplace-mixture composition (Eq. 4, official rule), optional flip post-processing and
//! the metric conversion ([`crate::camera`]).

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use planedepth_core::mixture;
use planedepth_core::planes::{plane_rows, PlaneSet};
use planedepth_core::postprocess::{self, PostProcess};
use planedepth_core::rectify::CropGrid;
use rayon::prelude::*;

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::fit::{fitted_input, Band, Fit};
use crate::frame::FrameView;
pub use crate::input_size::{InputPrediction, Maps};
use crate::model_info::ModelInfo;
use crate::network::{Heads, Network};
use crate::runtime::RuntimeOptions;

/// What a prediction computes beyond the network.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PredictOptions {
    /// Flip post-processing (official `--post_process`): the mirrored frame runs through
    /// the network too, so a batch costs twice the network time.
    pub post_process: PostProcess,
    /// How each frame is fitted to the network input (squashed whole, or a band cropped).
    pub fit: Fit,
}

/// Seconds one frame spent in each step of [`Predictor::predict`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Timings {
    /// Planar copy and bicubic resize to the network input.
    pub resize_s: f64,
    /// This frame's share of the batch's network call (wall time / batch size).
    pub network_s: f64,
    /// Plane maps, composition and post-processing.
    pub compose_s: f64,
}

/// One frame's prediction at the network's size.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// Network width (the maps' width).
    pub width: usize,
    /// Network height.
    pub height: usize,
    /// The input frame's width.
    pub input_width: usize,
    /// The input frame's height.
    pub input_height: usize,
    /// The part of the input the network saw ([`Fit`]): the whole frame unless cropped.
    pub band: Band,
    /// Disparity in pixels of the network width (Eq. pred_depth, official rule), after
    /// post-processing.
    pub disparity: Vec<f32>,
    /// Metric depth (metres, 0 where invalid) of each network pixel, with the camera at
    /// the input's size.
    pub depth_m: Vec<f32>,
    /// Ground probability: the summed weights of the ground planes.
    pub ground_prob: Vec<f32>,
    /// Confidence in `[0, 1]`.
    pub confidence: Vec<f32>,
    /// The camera at the input's size: `[fx, fy, cx, cy]`, pixels.
    pub intrinsics: [f32; 4],
    /// The camera the frame was seen by (the stream's, or the frame's own, e.g. from EXIF).
    pub camera: Camera,
    /// Stereo baseline of the model's metric convention, metres.
    pub baseline_m: f32,
    /// Where the time went.
    pub timings: Timings,
}

/// What a model implies for every frame: plane set, input size, grids, metric convention.
#[derive(Debug, Clone)]
pub(crate) struct Geometry {
    pub width: usize,
    pub height: usize,
    pub set: PlaneSet,
    pub crop: CropGrid,
    pub grid: Vec<f32>,
    pub grid_flipped: Vec<f32>,
    pub baseline_m: f32,
    pub fx_norm: f32,
}

impl Geometry {
    fn new(info: &ModelInfo) -> Result<Self> {
        let set = info.plane_set()?;
        let crop = CropGrid::full(info.width, info.height);
        Ok(Geometry {
            width: info.width,
            height: info.height,
            set,
            grid: crop.grid(),
            grid_flipped: crop.flipped().grid(),
            crop,
            baseline_m: info.baseline_m,
            fx_norm: info.fx_norm,
        })
    }

    /// The official composition of image `i` of `heads` on the crop grid `crop`.
    fn compose(&self, heads: &Heads, i: usize, crop: &CropGrid) -> Result<mixture::Composition> {
        let n = heads.n_planes;
        if n != self.set.n_planes() {
            return Err(Error::Network {
                message: format!(
                    "the network gives {n} planes but its metadata describes {}",
                    self.set.n_planes()
                ),
            });
        }
        let len = n * self.width * self.height;
        let (logits, sigma) = (heads.logits(), heads.sigma());
        if logits.len() < (i + 1) * len || sigma.len() < (i + 1) * len {
            return Err(Error::Network {
                message: format!("the network's heads hold fewer than {} images", i + 1),
            });
        }
        let logits = &logits[i * len..(i + 1) * len];
        let sigma = &sigma[i * len..(i + 1) * len];
        let residual = &heads.residual[i * n..(i + 1) * n];
        // Plane disparities are constant along rows: the row form avoids two [N][H][W]
        // buffers per frame and gives bit-identical results.
        let rows = plane_rows(&self.set, residual, crop)?;
        Ok(mixture::compose_official_rows(
            logits,
            sigma,
            &rows,
            self.set.n_vertical,
        )?)
    }

    /// The network's image and grid inputs for a batch: the frames, then (with `flip`)
    /// their mirrors.
    pub fn network_inputs<'a>(
        &self,
        inputs: impl Iterator<Item = &'a [f32]> + Clone,
        flip: bool,
    ) -> (usize, Vec<f32>, Vec<f32>) {
        let (w, h) = (self.width, self.height);
        let n = inputs.clone().count();
        let copies = if flip { 2 } else { 1 };
        let mut image = Vec::with_capacity(copies * n * 3 * w * h);
        for p in inputs.clone() {
            image.extend_from_slice(p);
        }
        if flip {
            for p in inputs {
                let mut m = p.to_vec();
                postprocess::flip_rows(&mut m, w);
                image.extend(m);
            }
        }
        let mut grid = Vec::with_capacity(copies * n * 2 * w * h);
        for c in 0..copies * n {
            grid.extend_from_slice(if c < n {
                &self.grid
            } else {
                &self.grid_flipped
            });
        }
        (copies * n, image, grid)
    }

    /// Composes image `i` of `heads` (and, with post-processing, its mirror at `n + i`)
    /// for an input of `input` size, of which the network saw `band`, seen by `camera`.
    pub fn predict_one(
        &self,
        heads: &Heads,
        at: (usize, Option<usize>),
        input: (usize, usize),
        band: Band,
        camera: &Camera,
        post: PostProcess,
    ) -> Result<Prediction> {
        let t0 = Instant::now();
        let (w, h) = (self.width, self.height);
        let comp = self.compose(heads, at.0, &self.crop)?;
        let disparity = match at.1 {
            Some(j) if post.flips() => {
                let comp_f = self.compose(heads, j, &self.crop.flipped())?;
                postprocess::post_process(post, &comp.disp, &comp_f.disp, h, w)?
            }
            _ => comp.disp,
        };
        // The camera of the full frame: a band keeps the frame's pixel coordinates.
        let intrinsics = camera.at(input.0, input.1, self.fx_norm)?;
        // depth = B·fx_in / (d_net · W_band / W_net), the rule of `at_input_size`.
        let to_input = band.width as f32 / w as f32;
        let bf = self.baseline_m * intrinsics[0];
        let depth_m = disparity
            .iter()
            .map(|&d| {
                let d_in = d * to_input;
                let z = bf / d_in;
                if d_in > 0.0 && z.is_finite() {
                    z
                } else {
                    0.0
                }
            })
            .collect();
        Ok(Prediction {
            width: w,
            height: h,
            input_width: input.0,
            input_height: input.1,
            band,
            disparity,
            depth_m,
            ground_prob: comp.ground_prob,
            confidence: comp.confidence,
            intrinsics,
            camera: camera.clone(),
            baseline_m: self.baseline_m,
            timings: Timings {
                compose_s: t0.elapsed().as_secs_f64(),
                ..Timings::default()
            },
        })
    }
}

/// An opened PlaneDepth model: the ONNX session, its metadata and its geometry.
pub struct Predictor {
    net: Mutex<Network>,
    info: ModelInfo,
    model: PathBuf,
    pub(crate) geometry: Geometry,
}

impl std::fmt::Debug for Predictor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Predictor")
            .field("model", &self.model)
            .field("info", &self.info)
            .finish_non_exhaustive()
    }
}

impl Predictor {
    /// Opens the exported model `model` (`planedepth_train.export`): loads ONNX Runtime as
    /// `opts` says, checks the graph's inputs and outputs and reads the `planedepth.*`
    /// metadata, checked against the graph.
    pub fn open(model: &Path, opts: &RuntimeOptions) -> Result<Predictor> {
        let net = Network::open(model, opts)?;
        let info = net.info(&model.display().to_string())?;
        let geometry = Geometry::new(&info)?;
        Ok(Predictor {
            net: Mutex::new(net),
            info,
            model: model.to_path_buf(),
            geometry,
        })
    }

    /// The model's typed metadata.
    pub fn info(&self) -> &ModelInfo {
        &self.info
    }

    /// The model file.
    pub fn model_path(&self) -> &Path {
        &self.model
    }

    /// The device the network runs on (for `auto`, what was chosen and why).
    pub fn device(&self) -> Result<crate::device::DeviceChoice> {
        Ok(self.net.lock().map_err(|_| Error::Panicked)?.device.clone())
    }

    /// The network input size, `(width, height)`.
    pub fn network_size(&self) -> (usize, usize) {
        (self.geometry.width, self.geometry.height)
    }

    /// Runs the network on `n` images (`image` `[n][3][H][W]`, `grid` `[n][2][H][W]`).
    pub(crate) fn run_network(&self, n: usize, image: Vec<f32>, grid: Vec<f32>) -> Result<Heads> {
        let (w, h) = self.network_size();
        let mut net = self.net.lock().map_err(|_| Error::Panicked)?;
        net.run(n, h, w, image, grid)
    }

    /// Predicts a batch of frames (any sizes; each is resized to the network input) seen by
    /// `camera`, in one network call (two with flip post-processing). Errors name the frame
    /// by its index in `frames`; an empty batch is an error.
    pub fn predict(
        &self,
        frames: &[FrameView<'_>],
        camera: &Camera,
        opts: &PredictOptions,
    ) -> Result<Vec<Prediction>> {
        if frames.is_empty() {
            return Err(Error::EmptyBatch);
        }
        let (w, h) = self.network_size();
        let prepared: Vec<(Vec<f32>, Band, f64)> = frames
            .par_iter()
            .enumerate()
            .map(|(i, f)| {
                let t0 = Instant::now();
                let (input, band) = fitted_input(f, opts.fit, (w, h), i)?;
                Ok((input, band, t0.elapsed().as_secs_f64()))
            })
            .collect::<Result<_>>()?;
        let flip = opts.post_process.flips();
        let (n, image, grid) = self
            .geometry
            .network_inputs(prepared.iter().map(|(p, _, _)| p.as_slice()), flip);
        let t0 = Instant::now();
        let heads = self.run_network(n, image, grid)?;
        let network_s = t0.elapsed().as_secs_f64() / frames.len() as f64;
        let count = frames.len();
        frames
            .par_iter()
            .zip(&prepared)
            .enumerate()
            .map(|(i, (f, (_, band, resize_s)))| {
                let at = (i, flip.then_some(count + i));
                let size = (f.width(), f.height());
                let mut p = self.geometry.predict_one(
                    &heads,
                    at,
                    size,
                    *band,
                    camera,
                    opts.post_process,
                )?;
                p.timings.resize_s = *resize_s;
                p.timings.network_s = network_s;
                Ok(p)
            })
            .collect()
    }
}
