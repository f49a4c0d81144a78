//! The library's one error type: every way opening a model or predicting can fail, each
//! variant with the fields a caller can act on. The messages are the ones `planedepth`
//! prints after `error:`.

use std::path::PathBuf;

/// What went wrong frame-wise (see [`Error::Frame`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameProblem {
    /// The frame has no pixels.
    #[error("has zero size ({width}x{height})")]
    ZeroSize {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
    },
    /// A row is shorter than three bytes per pixel.
    #[error("stride {stride} is below 3 x width = {min} bytes")]
    Stride {
        /// Bytes per row given.
        stride: usize,
        /// Bytes per row needed.
        min: usize,
    },
    /// The buffer holds fewer bytes than width, height and stride say.
    #[error(
        "holds {got} bytes, but {width}x{height} RGB8 rows with stride {stride} need {needed}"
    )]
    Buffer {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
        /// Bytes per row.
        stride: usize,
        /// Bytes needed.
        needed: usize,
        /// Bytes given.
        got: usize,
    },
    /// The frame is larger than [`crate::MAX_FRAME_PIXELS`].
    #[error("is too large ({width}x{height} pixels; the limit is {limit})")]
    TooLarge {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
        /// The limit, pixels.
        limit: u64,
    },
    /// One side is more than [`crate::MAX_ASPECT_RATIO`] times the other.
    #[error(
        "is too elongated ({width}x{height} pixels; a side may be at most {limit} times the \
         other, the aspect-ratio limit)"
    )]
    TooElongated {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
        /// The limit, as a ratio of the long side to the short one.
        limit: u64,
    },
}

/// Every error of this crate.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The ONNX Runtime library named by a rule is not a file.
    #[error("ONNX Runtime library {} (from {rule}) does not exist or is not a file", path.display())]
    RuntimeNotFile {
        /// The path given.
        path: PathBuf,
        /// The rule that gave it (`--ort-lib`, `ORT_DYLIB_PATH`).
        rule: &'static str,
    },
    /// No rule found an ONNX Runtime library.
    #[error(
        "cannot find the ONNX Runtime library: pass --ort-lib PATH or set ORT_DYLIB_PATH to \
         libonnxruntime.so (1.22 or newer), or install it with `pip install onnxruntime` \
         (bash scripts/setup.sh puts it in .venv/)"
    )]
    RuntimeMissing,
    /// The library was found but could not be loaded.
    #[error("cannot load ONNX Runtime from {} (found via {rule}): {message}", path.display())]
    RuntimeLoad {
        /// The library file.
        path: PathBuf,
        /// The rule that found it.
        rule: &'static str,
        /// ONNX Runtime's message.
        message: String,
    },
    /// The ONNX Runtime environment could not be created.
    #[error("cannot create the ONNX Runtime environment: {message}")]
    RuntimeEnvironment {
        /// ONNX Runtime's message.
        message: String,
    },
    /// The model file cannot be opened (missing, not a regular file, too large).
    #[error("cannot open model: {problem}")]
    ModelFile {
        /// The model path.
        path: PathBuf,
        /// What is wrong with the file (names it).
        problem: String,
    },
    /// ONNX Runtime refused the model.
    #[error("cannot open model {}: {message}", path.display())]
    Session {
        /// The model path.
        path: PathBuf,
        /// ONNX Runtime's message.
        message: String,
    },
    /// The graph lacks the inputs or outputs of a PlaneDepth export.
    #[error("model {}: is not a PlaneDepth export: {problem}", path.display())]
    NotPlaneDepth {
        /// The model path.
        path: PathBuf,
        /// The missing tensor and what the graph has.
        problem: String,
    },
    /// The `planedepth.*` metadata is missing, malformed or disagrees with the graph.
    #[error("{message}")]
    Metadata {
        /// The model, as named in the message.
        model: String,
        /// The message (it starts with the model's name).
        message: String,
    },
    /// The metadata's plane set is unusable.
    #[error("the model's plane set: {0}")]
    PlaneSet(planedepth_core::Error),
    /// A frame of a batch cannot be used.
    #[error("frame {index} {problem}")]
    Frame {
        /// Its index in the batch.
        index: usize,
        /// What is wrong with it.
        problem: FrameProblem,
    },
    /// The requested device cannot be used (the check that failed, and what to install).
    #[error("device {device}: {reason}")]
    Device {
        /// The device asked for (`cuda:0`, `tensorrt:0`).
        device: String,
        /// Why it cannot be used.
        reason: String,
    },
    /// `predict` was given no frame.
    #[error("predict needs at least one frame (the batch is empty)")]
    EmptyBatch,
    /// The camera description is unusable.
    #[error("{message}")]
    Camera {
        /// What is wrong (names the file or field).
        message: String,
    },
    /// ONNX Runtime failed while running, or the network's outputs disagree with the batch.
    #[error("{message}")]
    Network {
        /// The message.
        message: String,
    },
    /// A geometry step of planedepth-core failed (plane maps, composition, resize).
    #[error("{0}")]
    Geometry(planedepth_core::Error),
    /// A thread of the streaming pipeline panicked.
    #[error("a worker thread panicked")]
    Panicked,
}

impl From<planedepth_core::Error> for Error {
    fn from(e: planedepth_core::Error) -> Self {
        Error::Geometry(e)
    }
}

/// `e` and its sources, `outer: inner: innermost` (the text `{:#}` of anyhow gives).
pub(crate) fn with_sources(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut next = e.source();
    while let Some(s) = next {
        text.push_str(": ");
        text.push_str(&s.to_string());
        next = s.source();
    }
    text
}

/// `Result` with this crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
