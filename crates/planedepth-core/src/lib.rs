//! # planedepth-core
//!
//! The geometry of *PlaneDepth: Self-supervised Depth Estimation via Orthogonal Planes*
//! (CVPR 2023) as pure functions over buffers and text: no file I/O, no terminal, no ML
//! runtime. Each module maps to one concept of the paper (equation numbers in the doc
//! comments refer to the paper and its supplement; "official" refers to the authors' code).
//!
//! Per-pixel plane tensors are contiguous `[plane][row][col]` `f32` buffers.
#![warn(missing_docs)]

pub mod bootstrap;
pub mod camera;
pub mod error;
pub mod homography;
pub mod kitti;
pub mod metrics;
pub mod mixture;
pub mod planes;
pub mod postprocess;
pub mod rectify;
pub mod resize;

pub use error::{Error, Result};
