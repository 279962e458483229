//! Binding of [`crate::spatial`]: batch closest-point and ray queries.

use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use rayon::prelude::*;

use super::arrays::{f64_rows, finite_rows, rows_to_py, vec_to_py};
use super::detach::run;
use super::mesh::PyTriMesh;
use crate::math::DVec3;
use crate::spatial::AabbTree;

type Closest<'py> = (
    Bound<'py, PyArray1<u32>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
);
type Rays<'py> = (
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
);

/// AabbTree(mesh): a triangle AABB tree over a TriMesh (built in parallel).
#[pyclass(frozen, name = "AabbTree", module = "layeranim_rs._core")]
pub struct PyAabbTree {
    inner: AabbTree,
}

#[pymethods]
impl PyAabbTree {
    #[new]
    fn new(py: Python<'_>, mesh: &PyTriMesh) -> PyResult<Self> {
        let m = mesh.inner.clone();
        let inner = run(py, move || AabbTree::build(m.vertices(), m.faces()))?;
        Ok(PyAabbTree { inner })
    }

    /// Number of triangles.
    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// closest_points(points (n,3)) -> (faces (n,) uint32, points (n,3) float64,
    /// distances (n,) float64). Raises on an empty tree.
    fn closest_points<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
    ) -> PyResult<Closest<'py>> {
        let q = f64_rows::<3>(points, "points")?;
        finite_rows(&q, "points")?;
        if self.inner.is_empty() {
            return Err(super::errors::to_py(crate::Error::Empty {
                what: "mesh of the AabbTree".into(),
            }));
        }
        let tree = &self.inner;
        let hits = py.detach(|| {
            q.par_iter()
                .map(|&p| {
                    tree.closest_point(DVec3::from(p))
                        .expect("tree is not empty")
                })
                .collect::<Vec<_>>()
        });
        Ok((
            vec_to_py(py, hits.iter().map(|h| h.face).collect()),
            rows_to_py(py, hits.iter().map(|h| h.point.to_array()).collect()),
            vec_to_py(py, hits.iter().map(|h| h.dist2.sqrt()).collect()),
        ))
    }

    /// ray_cast(origins (n,3), directions (n,3), t_max=inf) -> (faces (n,) int64,
    /// -1 for a miss; t (n,) float64, inf for a miss; barycentrics (n,3) float64).
    #[pyo3(signature = (origins, directions, t_max=f64::INFINITY))]
    fn ray_cast<'py>(
        &self,
        py: Python<'py>,
        origins: &Bound<'py, PyAny>,
        directions: &Bound<'py, PyAny>,
        t_max: f64,
    ) -> PyResult<Rays<'py>> {
        let o = f64_rows::<3>(origins, "origins")?;
        let d = f64_rows::<3>(directions, "directions")?;
        finite_rows(&o, "origins")?;
        finite_rows(&d, "directions")?;
        if o.len() != d.len() {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "origins has {} rows but directions has {}",
                o.len(),
                d.len()
            )));
        }
        let tree = &self.inner;
        let hits = py.detach(|| {
            o.par_iter()
                .zip(d.par_iter())
                .map(|(&o, &d)| tree.ray(DVec3::from(o), DVec3::from(d), t_max))
                .collect::<Vec<_>>()
        });
        Ok((
            vec_to_py(
                py,
                hits.iter()
                    .map(|h| h.map_or(-1, |h| h.face as i64))
                    .collect(),
            ),
            vec_to_py(
                py,
                hits.iter()
                    .map(|h| h.map_or(f64::INFINITY, |h| h.t))
                    .collect(),
            ),
            rows_to_py(
                py,
                hits.iter()
                    .map(|h| h.map_or([0.0; 3], |h| [h.alpha, h.beta, 1.0 - h.alpha - h.beta]))
                    .collect(),
            ),
        ))
    }
}

/// winding_numbers(mesh, points) -> (n,) float64: the generalised winding number of
/// the mesh at each point (1 inside a closed outward surface, 0 outside, in between
/// near holes; inside when > 0.5).
#[pyfunction]
pub fn winding_numbers<'py>(
    py: Python<'py>,
    mesh: &PyTriMesh,
    points: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let pts = f64_rows::<3>(points, "points")?;
    let m = mesh.inner.clone();
    let w = run(py, move || {
        Ok(crate::geometry::winding::winding_numbers(
            m.vertices(),
            m.faces(),
            &pts,
        ))
    })?;
    Ok(vec_to_py(py, w))
}
