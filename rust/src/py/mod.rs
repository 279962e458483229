//! The Python binding layer: one declarative module listing the exports, no logic.
//! Each file beside this one wraps one core module thinly (borrow numpy inputs →
//! release the GIL → call the core → move the result into numpy).

mod arrays;
mod deform;
mod detach;
mod errors;
mod fusion;
mod implicit;
mod io;
mod mapping;
mod mesh;
mod render;
mod sensor;
mod skeleton;
mod spatial;

use pyo3::prelude::*;

/// `layeranim_rs._core`: the compiled core of layeranim.
#[pymodule]
mod _core {
    #[pymodule_export]
    use super::deform::{PyDualQuaternionSkinning, PyLinearBlendSkinning, PySkeletonBinding};
    #[pymodule_export]
    use super::errors::{FormatError, InvalidInputError, LayeranimError};
    #[pymodule_export]
    use super::fusion::PyFusion;
    #[pymodule_export]
    use super::mapping::PySurfaceBinding;
    #[pymodule_export]
    use super::mesh::PyTriMesh;
    #[pymodule_export]
    use super::skeleton::{PyPose, PySkeleton};
    #[pymodule_export]
    use super::spatial::PyAabbTree;

    use pyo3::prelude::*;

    #[pymodule_init]
    fn init(m: &Bound<'_, PyModule>) -> PyResult<()> {
        m.add("__version__", env!("CARGO_PKG_VERSION"))?;
        m.add_function(wrap_pyfunction!(super::mesh::triangulate_range_grid, m)?)?;
        m.add_function(wrap_pyfunction!(super::mesh::fill_holes, m)?)?;
        m.add_function(wrap_pyfunction!(super::fusion::decimate_mesh, m)?)?;
        m.add_function(wrap_pyfunction!(super::render::render, m)?)?;
        m.add_function(wrap_pyfunction!(super::render::fit_camera, m)?)?;
        m.add_function(wrap_pyfunction!(super::sensor::simulate_scan, m)?)?;
        m.add_function(wrap_pyfunction!(super::sensor::stitch_stripes, m)?)?;
        m.add_function(wrap_pyfunction!(super::sensor::stripes_to_world, m)?)?;
        m.add_function(wrap_pyfunction!(super::sensor::fit_sphere, m)?)?;
        m.add_function(wrap_pyfunction!(super::implicit::sample_capsules, m)?)?;
        m.add_function(wrap_pyfunction!(super::implicit::polygonise, m)?)?;
        m.add_function(wrap_pyfunction!(super::io::obj_load, m)?)?;
        m.add_function(wrap_pyfunction!(super::io::obj_dumps, m)?)?;
        m.add_function(wrap_pyfunction!(super::io::parse_ascii_numbers, m)?)?;
        m.add_function(wrap_pyfunction!(super::skeleton::euler_to_quat, m)?)?;
        m.add_function(wrap_pyfunction!(super::skeleton::quat_to_euler, m)?)?;
        m.add_function(wrap_pyfunction!(super::skeleton::two_bone_ik, m)?)?;
        m.add_function(wrap_pyfunction!(super::skeleton::sample_rotation_track, m)?)?;
        m.add_function(wrap_pyfunction!(super::skeleton::sample_vector_track, m)?)?;
        m.add_function(wrap_pyfunction!(super::skeleton::retarget_clip, m)?)?;
        m.add_function(wrap_pyfunction!(super::skeleton::reeb_graph, m)?)?;
        m.add_function(wrap_pyfunction!(super::spatial::winding_numbers, m)?)?;
        Ok(())
    }
}
