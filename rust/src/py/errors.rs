//! The one mapping from [`crate::Error`] to Python exceptions.
//!
//! `LayeranimError` is the base of everything the core raises. Bad arrays or values
//! raise `InvalidInputError`, unreadable files `FormatError`, operating-system errors
//! the matching built-in (`FileNotFoundError`, `PermissionError`, `OSError`).

use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyFileNotFoundError, PyOSError, PyPermissionError};
use pyo3::PyErr;

use crate::error::{Error, IoKind};

create_exception!(
    _core,
    LayeranimError,
    PyException,
    "Base class of every error layeranim raises."
);
create_exception!(
    _core,
    InvalidInputError,
    LayeranimError,
    "An input array or value is unusable: wrong shape, index out of range, NaN, empty."
);
create_exception!(
    _core,
    FormatError,
    LayeranimError,
    "A file is not valid in its format; the message names the file and the line or byte."
);

/// Convert a core error (the only place this is done).
pub fn to_py(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::Parse { .. } => FormatError::new_err(msg),
        Error::Io { kind, .. } => match kind {
            IoKind::NotFound => PyFileNotFoundError::new_err(msg),
            IoKind::PermissionDenied => PyPermissionError::new_err(msg),
            IoKind::Other => PyOSError::new_err(msg),
        },
        Error::Shape { .. }
        | Error::IndexOutOfRange { .. }
        | Error::NonFinite { .. }
        | Error::Empty { .. }
        | Error::Invalid { .. } => InvalidInputError::new_err(msg),
    }
}
