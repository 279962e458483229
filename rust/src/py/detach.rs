//! Run core work with the GIL released, mapping its error, for every long call.

use pyo3::prelude::*;

use super::errors::to_py;

/// Release the GIL, run `f` (which may use rayon), map its error.
pub fn run<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce() -> crate::Result<T> + Send,
{
    py.detach(f).map_err(to_py)
}
