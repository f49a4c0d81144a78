//! `planedepth info MODEL.onnx`: an exported model's metadata and its plane set.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Result;

use crate::cmd::infer::frame::FrameModel;
use crate::model_meta::ModelMeta;
use crate::ort_runtime::Network;

/// Arguments of `planedepth info`.
#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// The exported model (.onnx) (default: the bundled model).
    pub model: Option<PathBuf>,
    /// ONNX Runtime library (default: ORT_DYLIB_PATH, the repository's .venv, python3).
    #[arg(long)]
    pub ort_lib: Option<PathBuf>,
}

/// The report printed by `planedepth info` (metadata, then one line per plane at residual 0,
/// with depths in metres for an uncropped frame under the KITTI stereo convention).
pub fn report(meta: &ModelMeta, model: &str) -> Result<String> {
    let fm = FrameModel::new(meta)?;
    let mut s = String::new();
    writeln!(s, "model: {model}")?;
    for (k, v) in &meta.all {
        if k != "config_json" {
            writeln!(s, "  {k}: {v}")?;
        }
    }
    let set = &fm.set;
    writeln!(
        s,
        "plane set: {} planes = {} vertical (disparity {}..{} px at width {}) + {} ground (camera height {}..{} m)",
        set.n_planes(),
        set.n_vertical,
        set.d_min,
        set.d_max,
        meta.width,
        set.n_ground,
        set.h_min,
        set.h_max
    )?;
    writeln!(
        s,
        "  index  kind      value        metric depth (full frame, residual 0)"
    )?;
    let bf = meta.baseline_m as f64 * meta.fx_norm as f64 * meta.width as f64;
    for k in 0..set.n_vertical {
        let d = set.vertical_disparity(k, 0.0);
        writeln!(s, "  {k:5}  vertical  {d:8.3} px  {:8.3} m", bf / d)?;
    }
    for j in 0..set.n_ground {
        let hm = set.ground_height_m(j, 0.0);
        writeln!(
            s,
            "  {:5}  ground    {hm:8.3} m   (camera height; depth varies per row)",
            set.n_vertical + j
        )?;
    }
    Ok(s)
}

/// Runs the command.
pub fn run(args: InfoArgs) -> Result<()> {
    let path = match args.model {
        Some(p) => p,
        None => crate::cmd::infer::default_model()?,
    };
    let net = Network::open(&path, 1, args.ort_lib.as_deref())?;
    let name = path.display().to_string();
    let meta = net.meta(&name)?;
    print!("{}", report(&meta, &name)?);
    Ok(())
}
