//! The flags of `planedepth info`.

use std::path::PathBuf;

/// Arguments of `planedepth info`.
#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// The exported model (.onnx) (default: the bundled model).
    pub model: Option<PathBuf>,
    /// ONNX Runtime library (default: ORT_DYLIB_PATH, the repository's .venv, python3).
    #[arg(long)]
    pub ort_lib: Option<PathBuf>,
    /// Print the metadata and the plane set as one JSON document on stdout.
    #[arg(long)]
    pub json: bool,
}
