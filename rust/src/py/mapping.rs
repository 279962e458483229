//! Binding of [`crate::mapping`] and [`crate::deform::surface`]: `SurfaceBinding`
//! (bind a high-res mesh to a control mesh, deform it per frame, fig. 9 colours).
//! Saving and loading are the `.npz` format of `layeranim_rs.mapping` (Python owns
//! file formats); the methods here only delegate to it.

use std::sync::{Arc, Mutex};

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::arrays::{c_order, float_rows, rows_to_py, vec_to_py};
use super::detach::run;
use super::mesh::PyTriMesh;
use crate::deform::{Bind, DeformScratch, SurfaceBinding};
use crate::mapping::{face_colours, MapOptions};
use crate::TriMesh;

/// A high-res mesh bound to a control mesh (SPEC §2.2–2.3): per high-res vertex the
/// control triangle, (α, β) and d, 16 bytes.
#[pyclass(frozen, name = "SurfaceBinding", module = "layeranim_rs._core")]
pub struct PySurfaceBinding {
    inner: SurfaceBinding,
    control: Arc<TriMesh>,
    scratch: Mutex<DeformScratch>,
}

impl PySurfaceBinding {
    fn wrap(inner: SurfaceBinding, control: Arc<TriMesh>) -> Self {
        PySurfaceBinding {
            inner,
            control,
            scratch: Mutex::new(DeformScratch::default()),
        }
    }
}

fn f32_vec(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<f32>> {
    c_order(obj, what)?;
    if let Ok(a) = obj.cast::<PyArray1<f32>>() {
        return Ok(a.readonly().as_slice()?.to_vec());
    }
    Err(PyTypeError::new_err(format!(
        "{what} must be a C-contiguous 1-D float32 numpy array. Fix: np.ascontiguousarray({what}, dtype=np.float32)"
    )))
}

fn u32_vec(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<u32>> {
    c_order(obj, what)?;
    if let Ok(a) = obj.cast::<PyArray1<u32>>() {
        return Ok(a.readonly().as_slice()?.to_vec());
    }
    Err(PyTypeError::new_err(format!(
        "{what} must be a C-contiguous 1-D uint32 numpy array. Fix: np.ascontiguousarray({what}, dtype=np.uint32)"
    )))
}

#[pymethods]
impl PySurfaceBinding {
    /// bind(highres, control, eps=1e-9, window=None, validity=True, seams=False): map
    /// every high-res vertex onto the control mesh through the normal volumes (SPEC
    /// §2.2), in parallel; `validity`: reject roots far larger than the distance to
    /// the control surface; `seams` (experimental): move high-res neighbours onto
    /// touching triangles.
    #[staticmethod]
    #[pyo3(signature = (highres, control, eps=1e-9, window=None, validity=true, seams=false))]
    fn bind(
        py: Python<'_>,
        highres: &PyTriMesh,
        control: &PyTriMesh,
        eps: f64,
        window: Option<f64>,
        validity: bool,
        seams: bool,
    ) -> PyResult<Self> {
        let (h, c) = (highres.inner.clone(), control.inner.clone());
        let opts = MapOptions {
            eps,
            initial_window: window,
            validity,
            seams,
        };
        let cc = c.clone();
        let inner = run(py, move || SurfaceBinding::bind_mesh(&h, &cc, &opts))?;
        Ok(Self::wrap(inner, c))
    }

    /// from_arrays(control, faces (n,) uint32, alpha_beta (n,2) float32,
    /// offsets (n,) float32, fallback (k,) uint32, max_fallback_residual=0.0):
    /// rebuild a saved binding, validated against `control`.
    #[staticmethod]
    #[pyo3(signature = (control, faces, alpha_beta, offsets, fallback, max_fallback_residual=0.0))]
    fn from_arrays(
        py: Python<'_>,
        control: &PyTriMesh,
        faces: &Bound<'_, PyAny>,
        alpha_beta: &Bound<'_, PyAny>,
        offsets: &Bound<'_, PyAny>,
        fallback: &Bound<'_, PyAny>,
        max_fallback_residual: f64,
    ) -> PyResult<Self> {
        let t = u32_vec(faces, "faces")?;
        let ab = float_rows::<2>(alpha_beta, "alpha_beta")?;
        let d = f32_vec(offsets, "offsets")?;
        let fb = u32_vec(fallback, "fallback")?;
        if ab.len() != t.len() || d.len() != t.len() {
            return Err(PyValueError::new_err(format!(
                "faces, alpha_beta and offsets must have one row per high-res vertex; got {}, {} and {} rows",
                t.len(),
                ab.len(),
                d.len()
            )));
        }
        let binds: Vec<Bind> = t
            .iter()
            .zip(&ab)
            .zip(&d)
            .map(|((&face, &[alpha, beta]), &d)| Bind {
                face,
                alpha,
                beta,
                d,
            })
            .collect();
        let c = control.inner.clone();
        let cc = c.clone();
        let inner = run(py, move || {
            SurfaceBinding::from_parts(&cc, binds, fb, max_fallback_residual)
        })?;
        Ok(Self::wrap(inner, c))
    }

    /// The control mesh at bind time (rest pose).
    #[getter]
    fn control(&self) -> PyTriMesh {
        PyTriMesh {
            inner: self.control.clone(),
        }
    }

    /// Number of bound high-res vertices.
    #[getter]
    fn n_vertices(&self) -> usize {
        self.inner.len()
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Control triangle of every high-res vertex, `(n,)` uint32.
    #[getter]
    fn faces<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        vec_to_py(py, self.inner.binds().iter().map(|b| b.face).collect())
    }

    /// Barycentric weights (α, β) of the control triangle's first two vertices,
    /// `(n, 2)` float32 (γ = 1 − α − β).
    #[getter]
    fn alpha_beta<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        rows_to_py(
            py,
            self.inner
                .binds()
                .iter()
                .map(|b| [b.alpha, b.beta])
                .collect(),
        )
    }

    /// Offsets d along the interpolated normal, `(n,)` float32.
    #[getter]
    fn offsets<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        vec_to_py(py, self.inner.binds().iter().map(|b| b.d).collect())
    }

    /// High-res vertices bound by the Euclidean fallback, ascending, `(k,)` uint32.
    #[getter]
    fn fallback_vertices<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        vec_to_py(py, self.inner.fallback().to_vec())
    }

    /// Bytes of bind data per high-res vertex (16).
    #[getter]
    fn bytes_per_vertex(&self) -> usize {
        SurfaceBinding::bytes_per_vertex()
    }

    /// What the mapping found: vertices, inside (in a normal volume), fallback,
    /// window_grown, max_abs_d, max_fallback_residual, rule_rejected (smallest root
    /// broke the validity rule), seam_edges_before / seam_edges_after (high-res edges
    /// joining control triangles that share no vertex), seam_relabelled, per_triangle
    /// ((F,) uint32), control_isolated_vertices, control_boundary_edges,
    /// control_non_manifold_edges. A loaded binding has zeros for the bind-time counts.
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let r = self.inner.report();
        let d = PyDict::new(py);
        d.set_item("vertices", r.vertices)?;
        d.set_item("inside", r.inside)?;
        d.set_item("fallback", r.fallback)?;
        d.set_item("window_grown", r.window_grown)?;
        d.set_item("max_abs_d", r.max_abs_d)?;
        d.set_item("max_fallback_residual", r.max_fallback_residual)?;
        d.set_item("rule_rejected", r.rule_rejected)?;
        d.set_item("seam_edges_before", r.seam_edges_before)?;
        d.set_item("seam_edges_after", r.seam_edges_after)?;
        d.set_item("seam_relabelled", r.seam_relabelled)?;
        d.set_item("per_triangle", vec_to_py(py, r.per_triangle.clone()))?;
        d.set_item("control_isolated_vertices", r.control_isolated_vertices)?;
        d.set_item("control_boundary_edges", r.control_boundary_edges)?;
        d.set_item("control_non_manifold_edges", r.control_non_manifold_edges)?;
        Ok(d)
    }

    /// deform(control_vertices (V,3)) -> (n,3) float32: eq. 11 with the control
    /// normals recomputed by SPEC §1. float64 input is rounded to float32.
    fn deform<'py>(
        &self,
        py: Python<'py>,
        control_vertices: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let cv = float_rows::<3>(control_vertices, "control_vertices")?;
        let inner = &self.inner;
        let out = run(py, || inner.deform(&cv))?;
        Ok(rows_to_py(py, out))
    }

    /// deform_into(control_vertices (V,3), out (n,3) float32 C-contiguous): the
    /// per-frame path, writing into the caller's buffer (no high-res allocation).
    fn deform_into(
        &self,
        py: Python<'_>,
        control_vertices: &Bound<'_, PyAny>,
        out: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let cv = float_rows::<3>(control_vertices, "control_vertices")?;
        let arr = out.cast::<PyArray2<f32>>().map_err(|_| {
            PyTypeError::new_err(
                "out must be a writeable C-contiguous (n, 3) float32 numpy array. \
                 Fix: out = np.empty((binding.n_vertices, 3), dtype=np.float32)",
            )
        })?;
        let shape = arr.shape();
        if shape[1] != 3 || shape[0] != self.inner.len() {
            return Err(PyValueError::new_err(format!(
                "out must have shape ({}, 3); got ({}, {})",
                self.inner.len(),
                shape[0],
                shape[1]
            )));
        }
        c_order(out, "out")?;
        let mut rw = arr.try_readwrite().map_err(|e| {
            PyValueError::new_err(format!(
                "out must be writeable and not borrowed elsewhere ({e})"
            ))
        })?;
        let flat = rw.as_slice_mut()?;
        // SAFETY: [f32; 3] has the alignment of f32 and the size of three f32s, and
        // `flat` holds 3·n initialised f32s (shape (n, 3), C-contiguous).
        let rows: &mut [[f32; 3]] = unsafe {
            std::slice::from_raw_parts_mut(flat.as_mut_ptr() as *mut [f32; 3], flat.len() / 3)
        };
        let (inner, scratch) = (&self.inner, &self.scratch);
        // lock with the GIL released: a second Python thread waiting for the lock
        // must not hold the GIL this call needs to return
        run(py, move || {
            let mut s = scratch
                .lock()
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            inner.deform_into(&cv, &mut s, rows)
        })
    }

    /// face_colours(highres) -> (m,3) uint8: the fig. 9 diagnostic, one colour per
    /// high-res face from its control triangle, black where its vertices map to
    /// different control triangles.
    fn face_colours<'py>(
        &self,
        py: Python<'py>,
        highres: &PyTriMesh,
    ) -> PyResult<Bound<'py, PyArray2<u8>>> {
        if highres.inner.n_vertices() != self.inner.len() {
            return Err(PyValueError::new_err(format!(
                "highres has {} vertices but the binding has {}",
                highres.inner.n_vertices(),
                self.inner.len()
            )));
        }
        let tri: Vec<u32> = self.inner.binds().iter().map(|b| b.face).collect();
        let h = highres.inner.clone();
        let c = run(py, move || face_colours(&tri, h.faces()))?;
        Ok(rows_to_py(py, c))
    }

    /// save(path): write the binding as `.npz` (no pickle; `layeranim_rs.mapping`).
    fn save(slf: &Bound<'_, Self>, path: &Bound<'_, PyAny>) -> PyResult<()> {
        slf.py()
            .import("layeranim_rs.mapping")?
            .getattr("save_binding")?
            .call1((slf, path))?;
        Ok(())
    }

    /// load(path, control) -> SurfaceBinding: read a `.npz` binding, validated
    /// against `control` (`layeranim_rs.mapping.load_binding`).
    #[staticmethod]
    fn load(
        py: Python<'_>,
        path: &Bound<'_, PyAny>,
        control: Py<PyTriMesh>,
    ) -> PyResult<Py<PySurfaceBinding>> {
        py.import("layeranim_rs.mapping")?
            .getattr("load_binding")?
            .call1((path, control))?
            .extract()
            .map_err(Into::into)
    }

    fn __repr__(&self) -> String {
        let r = self.inner.report();
        format!(
            "SurfaceBinding({} vertices onto {} control triangles; {} inside, {} fallback)",
            r.vertices,
            self.inner.control_faces().len(),
            r.inside,
            r.fallback
        )
    }
}
