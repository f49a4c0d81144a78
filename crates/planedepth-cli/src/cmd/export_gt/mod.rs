//! `planedepth export-gt`: ground-truth depth for every line of a KITTI split (see
//! [`crate::gt`]), written as `NNNNNN.npy` files in a directory or as keys of an `.npz`.

use anyhow::Result;

use crate::cli::export_gt::ExportGtArgs;

use crate::gt::{self, ExportOptions};

/// Runs the command.
pub fn run(args: ExportGtArgs) -> Result<()> {
    gt::export(&ExportOptions {
        kitti_root: args.kitti_root,
        split: args.split,
        out: args.out,
        source: args.source,
        improved_root: args.improved_root,
        png_scale: args.png_scale,
        overwrite: args.overwrite,
        keep_going: args.keep_going,
    })
}
