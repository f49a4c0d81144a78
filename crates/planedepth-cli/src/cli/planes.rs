//! The flags of `planedepth planes`.

use std::path::PathBuf;

/// Arguments of `planedepth planes`.
#[derive(Debug, clap::Args)]
pub struct PlanesArgs {
    /// Network input width W in pixels (disparities are pixels at this width).
    #[arg(long, value_parser = crate::cli::parse::at_least_one)]
    pub width: usize,
    /// Network input height H in pixels.
    #[arg(long, value_parser = crate::cli::parse::at_least_one)]
    pub height: usize,
    /// Fraction FS of the original image width the crop covers (1 = the whole image).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true,
          value_parser = crate::cli::parse::crop_scale)]
    pub crop_scale: f64,
    /// Crop centre, x, in normalised original coordinates [-1, 1].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true,
          value_parser = crate::cli::parse::crop_centre)]
    pub crop_x: f64,
    /// Crop centre, y, in normalised original coordinates [-1, 1].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true,
          value_parser = crate::cli::parse::crop_centre)]
    pub crop_y: f64,
    /// JSON file with the network's per-image plane residuals: an array of N numbers in
    /// [-0.5, 0.5], or an object with a "residual" array.
    #[arg(long)]
    pub residual: Option<PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}
