//! The crate's one error type. Every variant carries the data a user needs to find
//! the problem (which face, which vertex, which file and where).

use std::fmt;

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// Everything that can go wrong in the core.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// An array has the wrong length or shape: `what` names it.
    Shape {
        /// which input
        what: String,
        /// what was expected
        expected: String,
        /// what was given
        got: String,
    },
    /// A face refers to a vertex that does not exist.
    IndexOutOfRange {
        /// which index array ("faces", "uv_faces", …)
        what: String,
        /// row (face) number
        row: usize,
        /// the offending index
        index: u64,
        /// number of valid targets
        len: usize,
    },
    /// A NaN or infinity in an input array.
    NonFinite {
        /// which array
        what: String,
        /// row number
        row: usize,
    },
    /// A mesh, skeleton or other input is empty where it must not be.
    Empty {
        /// which input
        what: String,
    },
    /// An input is valid in form but not usable by the algorithm (explained).
    Invalid {
        /// explanation, naming the input and what was expected
        message: String,
    },
    /// A file could not be read or parsed.
    Parse {
        /// the file
        path: String,
        /// line number (1-based) or 0 when the position is a byte offset
        line: usize,
        /// byte offset, when known
        offset: Option<u64>,
        /// what was found and what was expected
        message: String,
    },
    /// An operating-system I/O error on a path.
    Io {
        /// the path
        path: String,
        /// `std::io::ErrorKind` as text ("NotFound", "PermissionDenied", …)
        kind: IoKind,
        /// the OS message
        message: String,
    },
}

/// The I/O error kinds the binding layer maps to distinct Python exceptions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IoKind {
    /// file or folder missing
    NotFound,
    /// no permission
    PermissionDenied,
    /// anything else
    Other,
}

impl Error {
    /// Shorthand for [`Error::Invalid`].
    pub fn invalid(message: impl Into<String>) -> Self {
        Error::Invalid {
            message: message.into(),
        }
    }

    /// Wrap an OS error on `path`.
    pub fn io(path: impl AsRef<std::path::Path>, e: &std::io::Error) -> Self {
        let kind = match e.kind() {
            std::io::ErrorKind::NotFound => IoKind::NotFound,
            std::io::ErrorKind::PermissionDenied => IoKind::PermissionDenied,
            _ => IoKind::Other,
        };
        Error::Io {
            path: path.as_ref().display().to_string(),
            kind,
            message: e.to_string(),
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Shape {
                what,
                expected,
                got,
            } => write!(f, "{what}: expected {expected}, got {got}"),
            Error::IndexOutOfRange {
                what,
                row,
                index,
                len,
            } => write!(
                f,
                "{what}[{row}] refers to index {index}, but there are only {len} (valid: 0..{len})"
            ),
            Error::NonFinite { what, row } => {
                write!(f, "{what}[{row}] is not finite (NaN or infinity)")
            }
            Error::Empty { what } => write!(f, "{what} is empty"),
            Error::Invalid { message } => f.write_str(message),
            Error::Parse {
                path,
                line,
                offset,
                message,
            } => {
                write!(f, "{path}")?;
                if *line > 0 {
                    write!(f, ":{line}")?;
                }
                if let Some(o) = offset {
                    write!(f, " (byte {o})")?;
                }
                write!(f, ": {message}")
            }
            Error::Io { path, message, .. } => write!(f, "{path}: {message}"),
        }
    }
}

impl std::error::Error for Error {}
