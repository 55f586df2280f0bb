//! The library's one error type.
//!
//! Errors are sorted by who is at fault, so a caller can tell "fix your input" from "this scene is
//! too big for the limits" from "tegula has a bug". Draw calls never return an error for bad
//! geometry: NaN, Inf and degenerate triangles are dropped (and counted in [`crate::FrameStats`]);
//! only things that make a whole frame impossible (a zero-sized target, a degenerate camera) are
//! errors.

use std::fmt;
use std::path::PathBuf;

/// Everything that can go wrong in tegula.
#[derive(Debug)]
#[non_exhaustive]
pub enum Error {
    /// A parameter the caller passed is out of its documented range (a resolution of 0, a tile
    /// size that is not supported, a camera with near >= far, ...).
    InvalidParameter(String),
    /// A file could not be read.
    Io {
        /// The file that was being read or written.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// An OBJ or MTL file is malformed beyond the documented fallbacks.
    Parse {
        /// The file being parsed.
        path: PathBuf,
        /// 1-based line number, 0 if the problem is not tied to a line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// An image could not be decoded or encoded.
    Image {
        /// The image file.
        path: PathBuf,
        /// The codec's message.
        message: String,
    },
    /// The input exceeds a documented capacity limit (see [`crate::limits`]).
    Capacity(String),
    /// An internal invariant was broken: this is a bug in tegula, please report it.
    Internal(String),
}

/// Shorthand for `Result<T, tegula::Error>`.
pub type Result<T> = std::result::Result<T, Error>;

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidParameter(m) => write!(f, "invalid parameter: {m}"),
            Error::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Error::Parse {
                path,
                line,
                message,
            } => {
                if *line > 0 {
                    write!(f, "{}:{line}: {message}", path.display())
                } else {
                    write!(f, "{}: {message}", path.display())
                }
            }
            Error::Image { path, message } => write!(f, "{}: {message}", path.display()),
            Error::Capacity(m) => write!(f, "capacity exceeded: {m}"),
            Error::Internal(m) => write!(f, "internal error (a tegula bug, please report): {m}"),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// Builds an [`Error::InvalidParameter`] from a format string.
macro_rules! invalid {
    ($($t:tt)*) => { $crate::error::Error::InvalidParameter(format!($($t)*)) };
}
pub(crate) use invalid;
