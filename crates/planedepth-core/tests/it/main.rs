//! planedepth-core's integration tests, one test binary with a module per area.

mod bicubic_golden;
mod golden;
mod ground_metrics;
mod homography;
mod kitti;
mod metrics;
mod mixture;
mod planes;
mod postprocess;
mod props;
mod rectify;
mod resize;
