//! The error type of planedepth-io: one variant per way a file can be wrong, each carrying
//! what names the file (`what`: a path, or `archive[key]` for an `.npz` entry) and the
//! facts of the problem.

use std::path::PathBuf;

use thiserror::Error as ThisError;

/// Result alias used across planedepth-io.
pub type Result<T> = std::result::Result<T, Error>;

/// Everything that can go wrong reading or writing planedepth's files.
#[derive(Debug, ThisError)]
pub enum Error {
    /// A file-system operation failed.
    #[error("cannot {action} {}", path.display())]
    Io {
        /// What was being done: `read`, `open`, `list`, `write`.
        action: &'static str,
        /// The file or directory.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A path that is not a regular file once symlinks are followed (a FIFO, a device, a
    /// directory): reading it could block forever or never end.
    #[error("{}: is {kind}, not a regular file", path.display())]
    NotRegular {
        /// The path.
        path: PathBuf,
        /// What it is, in words.
        kind: &'static str,
    },
    /// A file larger than the limit for its kind (docs/limits.md).
    #[error("{}: {size} bytes is over the limit of {limit} bytes for this kind of file", path.display())]
    FileTooLarge {
        /// The path.
        path: PathBuf,
        /// Its size in bytes.
        size: u64,
        /// The limit in bytes.
        limit: u64,
    },
    /// An array file whose name is not UTF-8: arrays are matched by name across stores.
    #[error("{}: the file name is not UTF-8; rename it to match it by name", path.display())]
    NonUtf8Name {
        /// The path.
        path: PathBuf,
    },
    /// A text file that is not UTF-8.
    #[error("{}: is not UTF-8 text", path.display())]
    NotUtf8 {
        /// The path.
        path: PathBuf,
    },
    /// The bytes do not start with the `.npy` magic string.
    #[error("{what}: not a .npy file (bad magic)")]
    NpyMagic {
        /// The file.
        what: String,
    },
    /// An `.npy` format version other than 1.0, 2.0 or 3.0.
    #[error("{what}: unsupported .npy version {major}.{minor}")]
    NpyVersion {
        /// The file.
        what: String,
        /// Major version byte.
        major: u8,
        /// Minor version byte.
        minor: u8,
    },
    /// The file ends inside the `.npy` header.
    #[error("{what}: truncated .npy header")]
    NpyTruncated {
        /// The file.
        what: String,
    },
    /// The header dict is not the Python literal numpy writes.
    #[error("{what}: malformed .npy header: {problem}")]
    NpyHeader {
        /// The file.
        what: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A Fortran-order array (only C order is read).
    #[error("{what}: Fortran-order arrays are not supported")]
    FortranOrder {
        /// The file.
        what: String,
    },
    /// A dtype this reader does not decode.
    #[error("{what}: unsupported {role}dtype '{descr}' (expected {expected})")]
    Dtype {
        /// The file.
        what: String,
        /// `""` for data arrays, `"mask "` for masks.
        role: &'static str,
        /// The dtype string found.
        descr: String,
        /// The accepted dtypes, in words.
        expected: &'static str,
    },
    /// The shape's element count overflows `usize`.
    #[error("{what}: shape {shape:?} is too large")]
    ShapeTooLarge {
        /// The file.
        what: String,
        /// The shape in the header.
        shape: Vec<usize>,
    },
    /// The data after the header is not the size the shape needs.
    #[error("{what}: shape {shape:?} needs {needed} data bytes but the file has {found}")]
    DataLength {
        /// The file.
        what: String,
        /// The shape in the header.
        shape: Vec<usize>,
        /// Bytes the shape needs.
        needed: usize,
        /// Bytes present.
        found: usize,
    },
    /// Values to encode that do not fill the shape.
    #[error("shape mismatch: shape {shape:?} holds {} values but {given} were given",
        needed.map_or_else(|| "too many".to_string(), |n| n.to_string()))]
    EncodeLength {
        /// The shape asked for.
        shape: Vec<usize>,
        /// Values the shape holds (`None` when the count overflows `usize`).
        needed: Option<usize>,
        /// Values given.
        given: usize,
    },
    /// A shape whose `.npy` header would not fit in 64 KiB.
    #[error("shape mismatch: shape {shape:?} needs a header over 64 KiB")]
    HeaderTooLong {
        /// The shape asked for.
        shape: Vec<usize>,
    },
    /// An array that is not 2-D once leading singleton dimensions are dropped.
    #[error("{what}: shape mismatch: expected a 2-D (H, W) array, found shape {shape:?}")]
    Not2d {
        /// The file.
        what: String,
        /// Its shape.
        shape: Vec<usize>,
    },
    /// A path that is neither an `.npz` archive nor a directory.
    #[error("{}: not a directory of .npy files or an .npz archive", path.display())]
    NotAStore {
        /// The path.
        path: PathBuf,
    },
    /// A path that does not exist.
    #[error("{}: no such file or directory", path.display())]
    NoSuchPath {
        /// The path.
        path: PathBuf,
    },
    /// A store that holds no `.npy` arrays.
    #[error("{}: contains no .npy arrays", path.display())]
    EmptyStore {
        /// The path.
        path: PathBuf,
    },
    /// Bytes that are not a zip archive.
    #[error("{what}: not a valid .npz (zip) archive")]
    NotZip {
        /// The archive.
        what: String,
        /// The zip reader's error.
        #[source]
        source: zip::result::ZipError,
    },
    /// An `.npz` without the entry asked for.
    #[error("{what}: no such entry")]
    NoEntry {
        /// `archive[key]`.
        what: String,
        /// The zip reader's error.
        #[source]
        source: zip::result::ZipError,
    },
    /// An `.npz` entry that cannot be decompressed.
    #[error("{what}: cannot decompress")]
    Decompress {
        /// `archive[key]`.
        what: String,
        /// The decompressor's error.
        #[source]
        source: std::io::Error,
    },
    /// An `.npz` entry larger than the reader accepts (a guard against zip bombs).
    #[error("{what}: entry larger than the limit of {limit} bytes (or more than memory holds)")]
    EntryTooLarge {
        /// `archive[key]`.
        what: String,
        /// The limit in bytes.
        limit: u64,
    },
    /// Writing an `.npz` archive failed.
    #[error("cannot write the .npz archive")]
    ZipWrite(#[from] zip::result::ZipError),
    /// Bytes that are not a decodable PNG.
    #[error("{what}: cannot decode PNG")]
    Png {
        /// The file.
        what: String,
        /// The decoder's error.
        #[source]
        source: image::ImageError,
    },
    /// A PNG of another pixel format than the one expected.
    #[error("{what}: expected {expected}, found {found}")]
    PixelFormat {
        /// The file.
        what: String,
        /// The expected format, in words.
        expected: &'static str,
        /// The colour type found (`image`'s name for it).
        found: String,
    },
    /// Encoding a PNG failed.
    #[error("cannot encode PNG")]
    PngEncode(#[source] image::ImageError),
    /// A buffer whose size does not match the image it should hold.
    #[error("shape mismatch: {len} {unit} for a {width}x{height} {kind}")]
    BufferSize {
        /// Its length.
        len: usize,
        /// What the length counts (`values`, `bytes`).
        unit: &'static str,
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// What the image is.
        kind: &'static str,
    },
}

impl Error {
    /// The problem in words without the path, for a caller that names the file itself.
    pub fn problem(&self) -> String {
        match self {
            Error::Io { action, source, .. } => format!("cannot {action} the file: {source}"),
            Error::NotRegular { kind, .. } => format!("is {kind}, not a regular file"),
            Error::FileTooLarge { size, limit, .. } => {
                format!("{size} bytes is over the limit of {limit} bytes for this kind of file")
            }
            Error::NotUtf8 { .. } => "is not UTF-8 text".to_string(),
            other => other.to_string(),
        }
    }
}
