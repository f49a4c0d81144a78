//! The library's one error type.

use thiserror::Error as ThisError;

/// Result alias used across planedepth-core.
pub type Result<T> = std::result::Result<T, Error>;

/// Everything that can go wrong in planedepth-core. Messages name what was being read
/// (`what`: a file name or a description the caller passes in) and the problem.
#[derive(Debug, ThisError)]
pub enum Error {
    /// Text or bytes that do not follow the expected format.
    #[error("{what}: {msg}")]
    Parse {
        /// What was being parsed (file name or description).
        what: String,
        /// The problem.
        msg: String,
    },
    /// A required key is missing (for instance `P_rect_02` in a calibration file).
    #[error("{what}: missing key `{key}`")]
    MissingKey {
        /// What was being read.
        what: String,
        /// The missing key.
        key: String,
    },
    /// Buffer sizes or array shapes that do not agree.
    #[error("shape mismatch: {0}")]
    Shape(String),
    /// An argument outside its valid range.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// A numeric value that is not allowed (NaN, inf, non-positive where positive is required).
    #[error("{what}: {msg}")]
    InvalidValue {
        /// Where the value was found.
        what: String,
        /// The problem.
        msg: String,
    },
}
