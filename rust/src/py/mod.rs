//! The Python binding layer: one declarative module listing the exports, no logic.
//! Each file beside this one wraps one core module thinly (borrow numpy inputs →
//! release the GIL → call the core → move the result into numpy).

mod arrays;
mod detach;
mod errors;
mod fusion;
mod implicit;
mod io;
mod mesh;
mod spatial;

use pyo3::prelude::*;

/// `layeranim_rs._core`: the compiled core of layeranim.
#[pymodule]
mod _core {
    #[pymodule_export]
    use super::errors::{FormatError, InvalidInputError, LayeranimError};
    #[pymodule_export]
    use super::fusion::PyFusion;
    #[pymodule_export]
    use super::mesh::PyTriMesh;
    #[pymodule_export]
    use super::spatial::PyAabbTree;

    use pyo3::prelude::*;

    #[pymodule_init]
    fn init(m: &Bound<'_, PyModule>) -> PyResult<()> {
        m.add("__version__", env!("CARGO_PKG_VERSION"))?;
        m.add_function(wrap_pyfunction!(super::mesh::triangulate_range_grid, m)?)?;
        m.add_function(wrap_pyfunction!(super::fusion::decimate_mesh, m)?)?;
        m.add_function(wrap_pyfunction!(super::implicit::sample_capsules, m)?)?;
        m.add_function(wrap_pyfunction!(super::implicit::polygonise, m)?)?;
        m.add_function(wrap_pyfunction!(super::io::obj_load, m)?)?;
        m.add_function(wrap_pyfunction!(super::io::obj_dumps, m)?)?;
        Ok(())
    }
}
