use std::path::PathBuf;

/// Everything the library can refuse, with the value it expected and the one it found.
///
/// One type for the whole crate, so callers match on kinds rather than on strings;
/// every message is a single line that names the file, field or line at fault.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be opened, read or written.
    #[error("{path}: {source}", path = .path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The bytes are not a picture the decoder understands (corrupt, truncated, unknown format).
    #[error("{path}: cannot decode picture: {message}", path = .path.display())]
    Decode { path: PathBuf, message: String },
    /// The header announces more pixels than the library will allocate.
    #[error("{what}: {width}x{height} pixels is over the limit of {limit} pixels ({limit_mp} MP)", limit_mp = .limit / 1_000_000)]
    TooLarge {
        what: String,
        width: u64,
        height: u64,
        limit: u64,
    },
    /// The two pictures of a pair must have the same size.
    #[error(
        "the pictures differ in size: left is {left_w}x{left_h}, right is {right_w}x{right_h}"
    )]
    SizeMismatch {
        left_w: usize,
        left_h: usize,
        right_w: usize,
        right_h: usize,
    },
    /// A value given by the user (a flag, a field of a file) is out of range or malformed.
    #[error("{what}: {message}")]
    InvalidValue { what: String, message: String },
    /// A text file has a line that does not parse.
    #[error("{path}:{line}: {message}", path = .path.display())]
    Parse {
        path: PathBuf,
        line: usize,
        message: String,
    },
    /// A point lies outside the picture or so near its edge that no window fits.
    #[error("point ({x}, {y}) {message}")]
    Point { x: f64, y: f64, message: String },
    /// No source gave the focal length.
    #[error("no focal length: {0}")]
    NoFocalLength(String),
}

impl Error {
    pub(crate) fn invalid(what: impl Into<String>, message: impl Into<String>) -> Self {
        Error::InvalidValue {
            what: what.into(),
            message: message.into(),
        }
    }

    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
