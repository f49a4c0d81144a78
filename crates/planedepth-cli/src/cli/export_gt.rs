//! The flags of `planedepth export-gt`.

use std::path::PathBuf;

use crate::gt::Source;

/// Arguments of `planedepth export-gt`.
#[derive(Debug, clap::Args)]
pub struct ExportGtArgs {
    /// KITTI raw root (holds `2011_09_26/calib_cam_to_cam.txt`, `.../velodyne_points/data`).
    #[arg(long)]
    pub kitti_root: PathBuf,
    /// Split list (`date/drive frame side` per line), e.g. `splits/eigen/test_files.txt`.
    #[arg(long)]
    pub split: PathBuf,
    /// Output: a directory (one `NNNNNN.npy` per split line) or a path ending in `.npz`.
    #[arg(long)]
    pub out: PathBuf,
    /// Ground-truth source.
    #[arg(long, value_enum, default_value = "velodyne")]
    pub source: Source,
    /// Root of the improved ground truth (default: the KITTI root). Searched as
    /// `DIR/{date/drive, drive, train/drive, val/drive}/proj_depth/groundtruth/image_0c/`.
    #[arg(long)]
    pub improved_root: Option<PathBuf>,
    /// PNG value per metre: 256 (KITTI devkit); 255 reproduces PlaneDepth's variant.
    #[arg(long, default_value_t = 256.0, value_parser = crate::cli::parse::positive_f32)]
    pub png_scale: f32,
    /// Replace an existing output (a directory must hold only `.npy` files).
    #[arg(long)]
    pub overwrite: bool,
    /// Process every frame and write the ones that succeed; exit non-zero with a summary.
    #[arg(long)]
    pub keep_going: bool,
}
