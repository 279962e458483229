//! Binding of [`crate::mapping::point_to_line`] and [`crate::deform`]: the skeleton
//! binding (joint-plane deformer), linear-blend and dual-quaternion skinning, all with
//! the same `deform(pose)` / `deform_into(pose, out)`.

use std::sync::Arc;

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::arrays::{c_order, rows_to_py, vec_to_py};
use super::detach::run;
use super::mesh::PyTriMesh;
use super::skeleton::{PyPose, PySkeleton};
use crate::deform::{Deformer, DualQuaternionSkinning, LinearBlendSkinning, SkinWeights};
use crate::mapping::{Constraint, SkeletonBinding};
use crate::skeleton::Skeleton;

fn deform_py<'py, D: Deformer + Send + Sync>(
    py: Python<'py>,
    d: &D,
    pose: &PyPose,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let out = run(py, || d.deform(&pose.inner))?;
    Ok(rows_to_py(py, out))
}

fn deform_into_py<D: Deformer + Send + Sync>(
    py: Python<'_>,
    d: &D,
    pose: &PyPose,
    out: &Bound<'_, PyAny>,
) -> PyResult<()> {
    let n = d.n_vertices();
    let arr = out.cast::<PyArray2<f32>>().map_err(|_| {
        PyTypeError::new_err(format!(
            "out must be a writeable C-contiguous ({n}, 3) float32 numpy array. Fix: \
             out = np.empty(({n}, 3), dtype=np.float32)"
        ))
    })?;
    c_order(arr.as_any(), "out")?;
    if arr.shape() != [n, 3] {
        return Err(PyValueError::new_err(format!(
            "out must have shape ({n}, 3) (one row per control vertex); got {:?}",
            arr.shape()
        )));
    }
    let mut rw = arr.try_readwrite().map_err(|e| {
        PyValueError::new_err(format!(
            "out is not writeable or is borrowed elsewhere: {e}"
        ))
    })?;
    let flat = rw.as_slice_mut()?;
    // SAFETY: `[f32; 3]` has the size of three f32 and the alignment of f32, and the
    // slice holds exactly 3·n initialised f32 (shape checked above).
    let rows: &mut [[f32; 3]] =
        unsafe { std::slice::from_raw_parts_mut(flat.as_mut_ptr() as *mut [f32; 3], n) };
    run(py, || d.deform_into(&pose.inner, rows))
}

fn joint_index(s: &Skeleton, obj: &Bound<'_, PyAny>, what: &str) -> PyResult<usize> {
    if let Ok(name) = obj.extract::<String>() {
        return s.index_of(&name).ok_or_else(|| {
            PyValueError::new_err(format!("{what}: no joint named '{name}' in the skeleton"))
        });
    }
    let i: i64 = obj.extract().map_err(|_| {
        PyTypeError::new_err(format!("{what} must be a joint index (int) or name (str)"))
    })?;
    if i < 0 || i as usize >= s.len() {
        return Err(PyValueError::new_err(format!(
            "{what} = {i} is not a joint index (0..{})",
            s.len()
        )));
    }
    Ok(i as usize)
}

fn parse_constraints(s: &Skeleton, obj: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<Constraint>> {
    let Some(obj) = obj else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for (i, item) in obj.try_iter()?.enumerate() {
        let item = item?;
        let what = format!("constraints[{i}]");
        let (point, normal, forbidden): (Vec<f64>, Vec<f64>, Bound<'_, PyAny>) =
            item.extract().map_err(|_| {
                PyTypeError::new_err(format!(
                    "{what} must be a tuple (point[3], normal[3], forbidden segments), the \
                     segments named by their child joint (index or name)"
                ))
            })?;
        if point.len() != 3 || normal.len() != 3 {
            return Err(PyValueError::new_err(format!(
                "{what}: point and normal must have 3 values each"
            )));
        }
        let mut f = Vec::new();
        if forbidden.is_instance_of::<pyo3::types::PyString>() {
            f.push(joint_index(s, &forbidden, &format!("{what} segment"))?);
        } else {
            for (k, seg) in forbidden.try_iter()?.enumerate() {
                f.push(joint_index(s, &seg?, &format!("{what} segment {k}"))?);
            }
        }
        out.push(Constraint {
            point: [point[0], point[1], point[2]],
            normal: [normal[0], normal[1], normal[2]],
            forbidden: f,
        });
    }
    Ok(out)
}

/// The point-to-line binding of a control model to a skeleton and its joint-plane
/// deformer (SPEC §6–§7).
#[pyclass(frozen, name = "SkeletonBinding", module = "layeranim_rs._core")]
pub struct PySkeletonBinding {
    /// the core binding
    pub inner: Arc<SkeletonBinding>,
}

#[pymethods]
impl PySkeletonBinding {
    /// bind(control, skeleton, constraints=None): attach every control vertex to a
    /// segment. `constraints`: list of `(point, normal, segments)` — vertices with
    /// `normal·(P − point) > 0` may not attach to those segments (child joint index or
    /// name).
    #[staticmethod]
    #[pyo3(signature = (control, skeleton, constraints=None))]
    fn bind(
        py: Python<'_>,
        control: &PyTriMesh,
        skeleton: &PySkeleton,
        constraints: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let c = parse_constraints(&skeleton.inner, constraints)?;
        let mesh = control.inner.clone();
        let s = skeleton.inner.clone();
        let b = run(py, move || SkeletonBinding::bind(&mesh, &s, &c))?;
        Ok(PySkeletonBinding { inner: Arc::new(b) })
    }

    /// Deformed control vertices for `pose`, `(n, 3)` float32.
    fn deform<'py>(&self, py: Python<'py>, pose: &PyPose) -> PyResult<Bound<'py, PyArray2<f32>>> {
        deform_py(py, self.inner.as_ref(), pose)
    }

    /// Deform into `out` (`(n, 3)` float32, C-contiguous, writeable): the per-frame path.
    fn deform_into(&self, py: Python<'_>, pose: &PyPose, out: &Bound<'_, PyAny>) -> PyResult<()> {
        deform_into_py(py, self.inner.as_ref(), pose, out)
    }

    /// What binding found: counts of bracketed vertices and of every fallback.
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let r = self.inner.report();
        let d = PyDict::new(py);
        d.set_item("vertices", r.vertices)?;
        d.set_item("bracketed", r.bracketed)?;
        d.set_item("clamped", r.clamped)?;
        d.set_item("occluded", r.occluded)?;
        d.set_item("constrained", r.constrained)?;
        d.set_item("unconstrained", r.unconstrained)?;
        d.set_item("oblique", r.oblique)?;
        d.set_item("branch_blended", r.branch_blended)?;
        d.set_item("regularised", r.regularised)?;
        d.set_item("seam_blended", r.seam_blended)?;
        d.set_item("seam_edges", r.seam_edges)?;
        d.set_item("skipped_segments", r.skipped_segments.clone())?;
        d.set_item("joints_outside", r.joints_outside.clone())?;
        d.set_item("outside_segments", r.outside_segments.clone())?;
        d.set_item("per_segment", r.per_segment.clone())?;
        Ok(d)
    }

    /// The segment each vertex is attached to (its child joint index), `(n,)` uint32.
    #[getter]
    fn segments<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        vec_to_py(py, self.inner.segments().to_vec())
    }

    /// Per-vertex parameters of SPEC §6 (of the heaviest term when a vertex blends
    /// several distal planes): `alpha`, `rho_prox`, `theta_prox`, `rho_dist`,
    /// `theta_dist`, `d0` (rest distance to the segment), each `(n,)` float64, and
    /// `terms` `(n,)` uint32 (number of distal planes blended).
    fn parameters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let b = &self.inner;
        let n = b.len();
        let mut cols: [Vec<f64>; 6] = Default::default();
        let mut terms = Vec::with_capacity(n);
        for v in 0..n {
            let ts = b.terms_of(v);
            let t = ts
                .iter()
                .max_by(|a, c| a.weight.total_cmp(&c.weight))
                .expect("every vertex has a term");
            let vals = [
                t.alpha,
                t.prox[0].hypot(t.prox[2]),
                t.prox[2].atan2(t.prox[0]),
                t.dist[0].hypot(t.dist[2]),
                t.dist[2].atan2(t.dist[0]),
                t.d0,
            ];
            for (c, x) in cols.iter_mut().zip(vals) {
                c.push(x);
            }
            terms.push(ts.len() as u32);
        }
        let d = PyDict::new(py);
        let names = [
            "alpha",
            "rho_prox",
            "theta_prox",
            "rho_dist",
            "theta_dist",
            "d0",
        ];
        for (name, c) in names.into_iter().zip(cols) {
            d.set_item(name, vec_to_py(py, c))?;
        }
        d.set_item("terms", vec_to_py(py, terms))?;
        Ok(d)
    }

    /// The skeleton bound to.
    #[getter]
    fn skeleton(&self) -> PySkeleton {
        PySkeleton::wrap(self.inner.skeleton().clone())
    }

    /// Number of control vertices.
    #[getter]
    fn n_vertices(&self) -> usize {
        self.inner.len()
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __repr__(&self) -> String {
        let r = self.inner.report();
        format!(
            "SkeletonBinding({} vertices, {} joints, {} clamped, {} occluded)",
            r.vertices,
            self.inner.skeleton().len(),
            r.clamped,
            r.occluded
        )
    }
}

/// `(n, k)` joint indices and `(n, k)` weights → [`SkinWeights`].
fn weights_from(
    s: &Skeleton,
    joints: &Bound<'_, PyAny>,
    weights: &Bound<'_, PyAny>,
) -> PyResult<SkinWeights> {
    c_order(joints, "joints")?;
    c_order(weights, "weights")?;
    let (jshape, j): (Vec<usize>, Vec<u32>) = if let Ok(a) = joints.cast::<PyArray2<u32>>() {
        (a.shape().to_vec(), a.readonly().as_slice()?.to_vec())
    } else if let Ok(a) = joints.cast::<PyArray2<i64>>() {
        let ro = a.readonly();
        let mut out = Vec::with_capacity(ro.len());
        for (i, &x) in ro.as_slice()?.iter().enumerate() {
            if x < 0 || x > u32::MAX as i64 {
                return Err(PyValueError::new_err(format!(
                    "joints[{}] holds {x}; joint indices must be ≥ 0",
                    i / a.shape()[1].max(1)
                )));
            }
            out.push(x as u32);
        }
        (a.shape().to_vec(), out)
    } else if let Ok(a) = joints.cast::<PyArray2<i32>>() {
        let ro = a.readonly();
        let mut out = Vec::with_capacity(ro.len());
        for (i, &x) in ro.as_slice()?.iter().enumerate() {
            if x < 0 {
                return Err(PyValueError::new_err(format!(
                    "joints[{}] holds {x}; joint indices must be ≥ 0",
                    i / a.shape()[1].max(1)
                )));
            }
            out.push(x as u32);
        }
        (a.shape().to_vec(), out)
    } else {
        return Err(PyTypeError::new_err(
            "joints must be a C-contiguous (n, k) integer numpy array (uint32, int32 or \
             int64). Fix: np.ascontiguousarray(joints, dtype=np.uint32)",
        ));
    };
    let (wshape, w): (Vec<usize>, Vec<f64>) = if let Ok(a) = weights.cast::<PyArray2<f64>>() {
        (a.shape().to_vec(), a.readonly().as_slice()?.to_vec())
    } else if let Ok(a) = weights.cast::<PyArray2<f32>>() {
        let ro = a.readonly();
        (
            a.shape().to_vec(),
            ro.as_slice()?.iter().map(|&x| x as f64).collect(),
        )
    } else {
        return Err(PyTypeError::new_err(
            "weights must be a C-contiguous (n, k) float64 or float32 numpy array. Fix: \
             np.ascontiguousarray(weights, dtype=np.float64)",
        ));
    };
    if jshape != wshape {
        return Err(PyValueError::new_err(format!(
            "joints and weights must have the same shape (n, k); got {jshape:?} and {wshape:?}"
        )));
    }
    SkinWeights::from_rows(s.len(), s.root(), jshape[1], &j, &w).map_err(super::errors::to_py)
}

/// `(joints (n, k) uint32, weights (n, k) float64)`.
type WeightArrays<'py> = (Bound<'py, PyArray2<u32>>, Bound<'py, PyArray2<f64>>);

fn weights_to_py<'py>(py: Python<'py>, w: &SkinWeights) -> PyResult<WeightArrays<'py>> {
    let (k, j, ww) = w.to_rows();
    let n = w.len();
    Ok((
        vec_to_py(py, j).reshape([n, k])?,
        vec_to_py(py, ww).reshape([n, k])?,
    ))
}

fn weights_report<'py>(py: Python<'py>, w: &SkinWeights) -> PyResult<Bound<'py, PyDict>> {
    let r = w.report();
    let d = PyDict::new(py);
    d.set_item("vertices", r.vertices)?;
    d.set_item("unweighted", r.unweighted)?;
    d.set_item("max_influences", r.max_influences)?;
    Ok(d)
}

macro_rules! skinning_class {
    ($py_name:ident, $core:ident, $name:literal, $doc:literal) => {
        #[doc = $doc]
        #[pyclass(frozen, name = $name, module = "layeranim_rs._core")]
        pub struct $py_name {
            /// the core deformer
            pub inner: Arc<$core>,
        }

        #[pymethods]
        impl $py_name {
            /// (control, skeleton, joints, weights): `joints` `(n, k)` joint indices and
            /// `weights` `(n, k)` (zero = padding), one row per control vertex; rows are
            /// normalised, a row without weight binds to the root (counted in `report`).
            #[new]
            fn new(
                py: Python<'_>,
                control: &PyTriMesh,
                skeleton: &PySkeleton,
                joints: &Bound<'_, PyAny>,
                weights: &Bound<'_, PyAny>,
            ) -> PyResult<Self> {
                let w = weights_from(&skeleton.inner, joints, weights)?;
                let mesh = control.inner.clone();
                let s = skeleton.inner.clone();
                let d = run(py, move || $core::new(mesh.vertices(), &s, w))?;
                Ok(Self { inner: Arc::new(d) })
            }

            /// With automatic weights derived from a skeleton binding.
            #[staticmethod]
            fn from_binding(py: Python<'_>, binding: &PySkeletonBinding) -> PyResult<Self> {
                let b = binding.inner.clone();
                let d = run(py, move || Ok($core::from_binding(&b)))?;
                Ok(Self { inner: Arc::new(d) })
            }

            /// Deformed control vertices for `pose`, `(n, 3)` float32.
            fn deform<'py>(
                &self,
                py: Python<'py>,
                pose: &PyPose,
            ) -> PyResult<Bound<'py, PyArray2<f32>>> {
                deform_py(py, self.inner.as_ref(), pose)
            }

            /// Deform into `out` (`(n, 3)` float32, C-contiguous, writeable).
            fn deform_into(
                &self,
                py: Python<'_>,
                pose: &PyPose,
                out: &Bound<'_, PyAny>,
            ) -> PyResult<()> {
                deform_into_py(py, self.inner.as_ref(), pose, out)
            }

            /// The weights as `(joints (n, k) uint32, weights (n, k) float64)`.
            #[getter]
            fn weights<'py>(&self, py: Python<'py>) -> PyResult<WeightArrays<'py>> {
                weights_to_py(py, self.inner.weights())
            }

            /// What weight construction did (`unweighted` vertices bound to the root).
            #[getter]
            fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                weights_report(py, self.inner.weights())
            }

            /// Number of control vertices.
            #[getter]
            fn n_vertices(&self) -> usize {
                self.inner.n_vertices()
            }

            fn __len__(&self) -> usize {
                self.inner.n_vertices()
            }
        }
    };
}

skinning_class!(
    PyLinearBlendSkinning,
    LinearBlendSkinning,
    "LinearBlendSkinning",
    "Linear-blend skinning of a control model (same interface as SkeletonBinding)."
);
skinning_class!(
    PyDualQuaternionSkinning,
    DualQuaternionSkinning,
    "DualQuaternionSkinning",
    "Dual-quaternion skinning of a control model (same interface as SkeletonBinding)."
);
