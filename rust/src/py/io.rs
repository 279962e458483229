//! Binding of [`crate::io`]: the OBJ reader and writer (the .obj/.mtl files are
//! written atomically by the Python side, `layeranim_rs.io.obj`).

use std::path::PathBuf;

use pyo3::prelude::*;

use super::detach::run;
use super::mesh::PyTriMesh;

/// obj_load(path) -> (TriMesh, notes: list[str])
///
/// Read an OBJ (tobj; polygons fan-triangulated, vertex order kept, groups as
/// `face_groups`). `notes` lists what was dropped or could not be resolved
/// (per-face normals, a missing material library, …).
#[pyfunction]
pub fn obj_load(py: Python<'_>, path: PathBuf) -> PyResult<(PyTriMesh, Vec<String>)> {
    let l = run(py, move || crate::io::load_obj(&path))?;
    Ok((PyTriMesh::wrap(l.mesh), l.notes))
}

/// obj_dumps(mesh, mtl_name=None, texture=None) -> (obj_text, mtl_text | None)
///
/// OBJ text of `mesh` (shortest round-trip floats); the MTL text when `mtl_name`
/// is given and the mesh has a material or texture (`texture` overrides the
/// mesh's texture reference).
#[pyfunction]
#[pyo3(signature = (mesh, mtl_name=None, texture=None))]
pub fn obj_dumps(
    py: Python<'_>,
    mesh: &PyTriMesh,
    mtl_name: Option<String>,
    texture: Option<String>,
) -> PyResult<(String, Option<String>)> {
    let m = mesh.inner.clone();
    run(py, move || {
        Ok(crate::io::obj_dumps(
            &m,
            mtl_name.as_deref(),
            texture.as_deref(),
        ))
    })
}
