//! # planedepth-io
//!
//! The file formats of planedepth, kept apart from the geometry of `planedepth-core`:
//!
//! - [`npy`]: NumPy `.npy` arrays as bytes (`'<f4'`/`'<f8'` data, bool/uint8/float masks);
//! - [`store`]: a directory of `NAME.npy` files or an `.npz` archive, read and written by
//!   name;
//! - [`image`]: 16-bit KITTI depth PNGs, 8-bit ground-mask PNGs and the 2-D shape rules
//!   ([`Grid`]: every size is width, then height);
//! - [`regular`]: the one way every file is opened: regular files only (after following
//!   symlinks, so a FIFO or `/dev/zero` cannot hang or flood a reader), within a size limit;
//! - [`le`]: little-endian byte views that read or write depth maps in place inside an
//!   `.npy` body (the evaluation's and `export-gt`'s fast paths).
//!
//! Errors are one typed [`Error`] whose variants name the file and carry the facts.
#![warn(missing_docs)]

pub mod error;
pub mod image;
pub mod le;
pub mod npy;
pub mod regular;
pub mod store;

pub use error::{Error, Result};
pub use image::Grid;
