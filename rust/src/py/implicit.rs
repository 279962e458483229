//! Binding of [`crate::geometry::implicit`]: sample a capsule body on a grid.

use numpy::ndarray::Array3;
use numpy::{IntoPyArray, PyArray3};
use pyo3::prelude::*;

use super::arrays::f64_rows;
use super::detach::run;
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
