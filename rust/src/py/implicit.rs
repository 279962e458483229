//! Binding of [`crate::geometry::implicit`]: sample a capsule body on a grid.

use numpy::ndarray::Array3;
use numpy::{IntoPyArray, PyArray3, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;

use super::arrays::f64_rows;
use super::detach::run;
use super::mesh::PyTriMesh;
use crate::geometry::implicit::{sample, Capsule, Grid, Relief};

/// sample_capsules(a (k,3), b (k,3), radii (k,2), origin, spacing, dims, blend=0.0,
/// relief=None) -> (nz, ny, nx) float32 field, negative inside.
///
/// A smooth union (blend radius `blend`) of tapered capsules from `a[i]` (radius
/// `radii[i,0]`) to `b[i]` (radius `radii[i,1]`); `relief=(amplitude, frequency)`
/// adds surface detail. Sample `(x, y, z)` is at `origin + spacing·(x, y, z)`.
#[pyfunction]
#[pyo3(signature = (a, b, radii, origin, spacing, dims, blend=0.0, relief=None))]
pub fn sample_capsules<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    radii: &Bound<'py, PyAny>,
    origin: [f64; 3],
    spacing: f64,
    dims: [usize; 3],
    blend: f64,
    relief: Option<(f64, f64)>,
) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let a = f64_rows::<3>(a, "a")?;
    let b = f64_rows::<3>(b, "b")?;
    let r = f64_rows::<2>(radii, "radii")?;
    if a.len() != b.len() || a.len() != r.len() {
        return Err(pyo3::exceptions::PyValueError::new_err(format!(
            "a, b and radii must have the same number of rows; got {}, {}, {}",
            a.len(),
            b.len(),
            r.len()
        )));
    }
    let caps: Vec<Capsule> = (0..a.len())
        .map(|i| Capsule {
            a: a[i],
            b: b[i],
            ra: r[i][0],
            rb: r[i][1],
        })
        .collect();
    let grid = Grid {
        origin,
        spacing,
        dims,
    };
    let relief = relief.map(|(amplitude, frequency)| Relief {
        amplitude,
        frequency,
    });
    let v = run(py, move || sample(&caps, blend, relief, &grid))?;
    let arr = Array3::from_shape_vec((dims[2], dims[1], dims[0]), v).expect("sized by sample");
    Ok(arr.into_pyarray(py))
}

/// polygonise(field (nz, ny, nx) float32, origin, spacing) -> TriMesh
///
/// The zero level of a sampled scalar field (negative inside), by the sparse
/// Marching Cubes of the fusion module: welded, outward-oriented, watertight when the
/// level set is closed inside the grid. Sample `[z, y, x]` is at
/// `origin + spacing·(x, y, z)`.
#[pyfunction]
pub fn polygonise(
    py: Python<'_>,
    field: &Bound<'_, PyAny>,
    origin: [f64; 3],
    spacing: f64,
) -> PyResult<PyTriMesh> {
    super::arrays::c_order(field, "field")?;
    let arr = field.cast::<PyArray3<f32>>().map_err(|_| {
        pyo3::exceptions::PyTypeError::new_err(
            "field must be a C-contiguous (nz, ny, nx) float32 numpy array. \
             Fix: np.ascontiguousarray(field, dtype=np.float32)",
        )
    })?;
    let shape = arr.shape().to_vec();
    let values = arr.readonly().as_slice()?.to_vec();
    let grid = Grid {
        origin,
        spacing,
        dims: [shape[2], shape[1], shape[0]],
    };
    Ok(PyTriMesh::wrap(run(py, move || {
        crate::geometry::implicit::polygonise(&values, &grid)
    })?))
}
