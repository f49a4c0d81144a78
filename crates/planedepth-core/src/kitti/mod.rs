//! KITTI raw-data readers and ground-truth generation, as pure functions over bytes and text
//! (the CLI walks the files). They follow monodepth2's `kitti_utils.py` and
//! `export_gt_depth.py`, which PlaneDepth's `splits/eigen_raw/export_gt_depth.py` reuses
//! unchanged.
//!
//! - [`calib`]: `calib_cam_to_cam.txt` / `calib_velo_to_cam.txt` (`read_calib_file`).
//! - [`velodyne`]: `velodyne_points/data/*.bin` (`load_velodyne_points`).
//! - [`split`]: split lists `date/drive frame side`.
//! - [`gt`]: velodyne → depth map (`generate_depth_map(cam, vel_depth=True)`) and the
//!   improved 16-bit PNG ground truth.

pub mod calib;
pub mod gt;
pub mod split;
pub mod velodyne;

pub use calib::{Calib, CalibValue};
pub use gt::{
    improved_depth, rect_size, velodyne_depth_map, velodyne_depth_map_into,
    velodyne_depth_map_with, velodyne_hits, DepthMap, VeloProjection, VeloScratch,
};
pub use split::{parse_split, Side, SplitEntry};
pub use velodyne::{decode_points, iter_points};
