//! The flags of `planedepth info`.

use std::path::PathBuf;

use super::parse;

/// Arguments of `planedepth info`.
#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// The exported model (.onnx) (default: the bundled model).
    pub model: Option<PathBuf>,
    /// ONNX Runtime library (default: ORT_DYLIB_PATH, the repository's .venv, python3).
    #[arg(long)]
    pub ort_lib: Option<PathBuf>,
    /// Where the network runs: cpu, cuda[:N], tensorrt[:N], or auto (CUDA when it can be
    /// used, else the CPU, said on stderr). A GPU that cannot be used is an error, never a
    /// silent fall-back.
    #[arg(long, env = "PLANEDEPTH_DEVICE", default_value = "cpu", value_parser = parse::device)]
    pub device: planedepth::Device,
    /// Print the metadata and the plane set as one JSON document on stdout.
    #[arg(long)]
    pub json: bool,
}
