//! planedepth-io's integration tests, one test binary with a module per format.

mod export_gt_le;
mod masks;
mod metrics_select;
mod npy;
