//! Video: frame sequences in and out (docs/video.md). Output: [`encode`] (the FFmpeg
//! subprocess and the encoder choice), [`sequence_writer`] (per-sequence ordered writers on
//! a fixed depth scale), [`frames_dir`] (`--as-video` directories as sequences),
//! [`request`] (checks of a run's video outputs before any work).

pub mod encode;
pub mod frames_dir;
pub mod request;
pub mod sequence_writer;
