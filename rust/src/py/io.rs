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

/// Tokens and line counts of [`parse_ascii_numbers`], or the first bad token.
type ParsedNumbers<'py> = (
    Bound<'py, numpy::PyArray1<f64>>,
    Bound<'py, numpy::PyArray1<u32>>,
    Option<(usize, usize)>,
);

/// parse_ascii_numbers(data, start=0) -> (values: float64[N], per_line: uint32[L], bad)
///
/// Every whitespace-separated token of `data[start:]` (bytes) as a float64, in
/// parallel, with the token count of each of its `L` lines (`\n` count + 1). `bad`
/// is `None`, or `(offset, length)` of the first token that is not a number (offset
/// from `start`; `values` and `per_line` are then empty). The number parser of the
/// ASCII PLY reader.
#[pyfunction]
#[pyo3(signature = (data, start=0))]
pub fn parse_ascii_numbers<'py>(
    py: Python<'py>,
    data: &Bound<'py, pyo3::types::PyBytes>,
    start: usize,
) -> PyResult<ParsedNumbers<'py>> {
    use numpy::IntoPyArray;
    let bytes = data.as_bytes();
    let text = bytes.get(start..).ok_or_else(|| {
        pyo3::exceptions::PyValueError::new_err(format!(
            "start {start} is past the end of the data ({} bytes)",
            bytes.len()
        ))
    })?;
    let parsed = py.detach(|| crate::io::parse_numbers(text));
    Ok(match parsed {
        Ok(n) => (n.values.into_pyarray(py), n.per_line.into_pyarray(py), None),
        Err(b) => (
            Vec::<f64>::new().into_pyarray(py),
            Vec::<u32>::new().into_pyarray(py),
            Some((b.offset, b.len)),
        ),
    })
}
