//! PlaneDepth inference as a library: metric depth, a ground probability and a confidence
//! map from RGB frames, with the network of *PlaneDepth: Self-supervised Depth Estimation
//! via Orthogonal Planes* (CVPR 2023) exported to ONNX by `planedepth_train.export`.
//!
//! [`Predictor::open`] loads ONNX Runtime (the `libonnxruntime` of a Python `onnxruntime`
//! wheel, found as [`runtime`] says) and the model, and reads its `planedepth.*` metadata
//! ([`ModelInfo`]: input size, plane set, provenance). [`Predictor::predict`] takes a batch
//! of borrowed RGB8 frames ([`FrameView`]) of any size and returns one [`Prediction`] per
//! frame at the network's size; [`Prediction::at_input_size`] resizes it to the frame.
//! [`Predictor::stream`] runs many frames with decoding, the network and composition
//! overlapped ([`stream`]). The geometry (plane set, Eqs. 2–3; official composition, Eq. 4;
//! flip post-processing) is `planedepth-core`'s.
//!
//! ```no_run
//! use planedepth::{Camera, FrameView, Maps, PredictOptions, Predictor, RuntimeOptions};
//!
//! # fn main() -> Result<(), planedepth::Error> {
//! let model = planedepth::default_model().expect("the bundled model");
//! let predictor = Predictor::open(&model, &RuntimeOptions::default())?;
//! let (w, h) = (1242, 375);
//! let pixels = vec![128u8; w * h * 3]; // your RGB8 frame, row after row
//! let frame = FrameView::packed(&pixels, w, h);
//! let predictions = predictor.predict(&[frame], &Camera::Kitti, &PredictOptions::default())?;
//! let full = predictions[0].at_input_size(Maps::ALL)?;
//! println!("depth at the centre: {:.2} m", full.depth_m[(h / 2) * w + w / 2]);
//! # Ok(())
//! # }
//! ```

#![warn(missing_docs)]

pub mod camera;
pub mod device;
pub mod error;
pub mod fit;
pub mod frame;
pub mod input_size;
pub mod model_info;
pub mod network;
pub mod predictor;
pub mod runtime;
pub mod stream;
pub mod timings;

pub use camera::Camera;
pub use device::{Device, DeviceChoice};
pub use error::{Error, FrameProblem, Result};
pub use fit::{Band, Fit};
pub use frame::{check_size, FrameView, Image, MAX_ASPECT_RATIO, MAX_FRAME_PIXELS};
pub use model_info::{ModelInfo, Variant};
pub use planedepth_core::camera::Intrinsics;
pub use planedepth_core::postprocess::PostProcess;
pub use predictor::{InputPrediction, Maps, PredictOptions, Prediction, Predictor, Timings};
pub use runtime::{default_model, RuntimeOptions};
pub use stream::{Job, StreamOptions, StreamSummary};
pub use timings::{Stage, StageTimes};
