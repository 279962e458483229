//! Binding of [`crate::skeleton`]: frozen `Skeleton` and `Pose` wrappers, FK for a
//! pose and a clip, joint frames, Euler conversion, IK, key-frame sampling and
//! retargeting. All arrays are float64 (float32 is widened); multi-frame arrays are
//! `(frames, joints, k)`.

use std::sync::Arc;

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyIndexError, PyKeyError, PyTypeError, PyValueError};
use pyo3::prelude::*;

use super::arrays::{c_order, flatten};
use super::detach::run;
use super::errors::to_py;
use crate::skeleton::{
    euler_to_quat as core_euler_to_quat, fk, fk_clip, parse_order,
    quat_to_euler as core_quat_to_euler, rest_world, retarget, sample_rotations, sample_vectors,
    skeleton_size, two_bone_ik as core_ik, Clip, ClipWorld, Frame, FrameKind, JointPlanes, Pose,
    Skeleton, WorldPose,
};

type F64Array<'py> = Bound<'py, PyArrayDyn<f64>>;

/// An `(…, K)` float array (ndim dimensions; `None` = any ≥ 1) → (leading shape, rows).
fn rows_nd<const K: usize>(
    obj: &Bound<'_, PyAny>,
    what: &str,
    ndim: Option<usize>,
) -> PyResult<(Vec<usize>, Vec<[f64; K]>)> {
    c_order(obj, what)?;
    let (shape, flat): (Vec<usize>, Vec<f64>) = if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        (a.shape().to_vec(), a.readonly().as_slice()?.to_vec())
    } else if let Ok(a) = obj.cast::<PyArrayDyn<f32>>() {
        (
            a.shape().to_vec(),
            a.readonly().as_slice()?.iter().map(|&v| v as f64).collect(),
        )
    } else {
        let kind = obj
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_default();
        return Err(PyTypeError::new_err(format!(
            "{what} must be a C-contiguous float64 numpy array with last dimension {K}; got {kind}. \
             Fix: np.ascontiguousarray({what}, dtype=np.float64)"
        )));
    };
    let want = match ndim {
        Some(2) => format!("(n, {K})"),
        Some(3) => format!("(frames, joints, {K})"),
        _ => format!("(..., {K})"),
    };
    if shape.last() != Some(&K) || ndim.is_some_and(|d| d != shape.len()) {
        return Err(PyValueError::new_err(format!(
            "{what} must have shape {want}; got shape {shape:?}"
        )));
    }
    let rows = flat
        .chunks_exact(K)
        .map(|c| std::array::from_fn(|i| c[i]))
        .collect();
    Ok((shape[..shape.len() - 1].to_vec(), rows))
}

fn to_nd<'py, const K: usize>(
    py: Python<'py>,
    rows: Vec<[f64; K]>,
    lead: &[usize],
) -> PyResult<F64Array<'py>> {
    let mut shape = lead.to_vec();
    shape.push(K);
    let flat = flatten(rows);
    Ok(ArrayD::from_shape_vec(IxDyn(&shape), flat)
        .map_err(|e| PyValueError::new_err(e.to_string()))?
        .into_pyarray(py))
}

fn vec3(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<[f64; 3]> {
    let v: Vec<f64> = obj
        .extract()
        .map_err(|_| PyTypeError::new_err(format!("{what} must be 3 numbers (x, y, z)")))?;
    <[f64; 3]>::try_from(v.as_slice()).map_err(|_| {
        PyValueError::new_err(format!(
            "{what} must be 3 numbers (x, y, z); got {}",
            v.len()
        ))
    })
}

/// A validated joint hierarchy with its rest pose (immutable).
#[pyclass(frozen, name = "Skeleton", module = "layeranim_rs._core")]
pub struct PySkeleton {
    /// the core skeleton
    pub inner: Arc<Skeleton>,
    planes: Arc<JointPlanes>,
}

impl PySkeleton {
    /// Wrap a core skeleton (computes its frame layout).
    pub fn wrap(s: Skeleton) -> Self {
        let planes = Arc::new(JointPlanes::new(&s));
        PySkeleton {
            inner: Arc::new(s),
            planes,
        }
    }
}

fn frames_to_rows(frames: &[Frame]) -> Vec<[f64; 3]> {
    let mut out = Vec::with_capacity(frames.len() * 4);
    for f in frames {
        out.extend_from_slice(&[f.origin, f.x, f.y, f.z]);
    }
    out
}

fn check_joint(s: &Skeleton, i: i64) -> PyResult<usize> {
    if i < 0 || i as usize >= s.len() {
        return Err(PyIndexError::new_err(format!(
            "joint index {i} out of range 0..{}",
            s.len()
        )));
    }
    Ok(i as usize)
}

#[pymethods]
impl PySkeleton {
    /// Skeleton(names, parents, rest_offsets, rest_rotations=None)
    ///
    /// names: J unique strings; parents: J ints (-1 for the one root, any order,
    /// acyclic); rest_offsets: (J, 3) position in the parent's frame; rest_rotations:
    /// (J, 4) unit quaternions x, y, z, w (identity when None).
    #[new]
    #[pyo3(signature = (names, parents, rest_offsets, rest_rotations=None))]
    fn new(
        py: Python<'_>,
        names: Vec<String>,
        parents: Vec<i64>,
        rest_offsets: &Bound<'_, PyAny>,
        rest_rotations: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let parents = parents
            .iter()
            .enumerate()
            .map(|(i, &p)| match p {
                -1 => Ok(None),
                p if p >= 0 => Ok(Some(p as usize)),
                p => Err(PyValueError::new_err(format!(
                    "parents[{i}] = {p}; use -1 for the root, else a joint index"
                ))),
            })
            .collect::<PyResult<Vec<_>>>()?;
        let (_, off) = rows_nd::<3>(rest_offsets, "rest_offsets", Some(2))?;
        let rot = rest_rotations
            .map(|r| rows_nd::<4>(r, "rest_rotations", Some(2)).map(|x| x.1))
            .transpose()?;
        let s = run(py, move || Skeleton::new(names, parents, off, rot))?;
        Ok(Self::wrap(s))
    }

    /// Joint names (list of J strings).
    #[getter]
    fn names(&self) -> Vec<String> {
        self.inner.names().to_vec()
    }

    /// Parent indices (list of J ints, -1 for the root).
    #[getter]
    fn parents(&self) -> Vec<i64> {
        self.inner
            .parents()
            .iter()
            .map(|p| p.map_or(-1, |p| p as i64))
            .collect()
    }

    /// Rest offsets, (J, 3) float64 (a copy).
    #[getter]
    fn rest_offsets<'py>(&self, py: Python<'py>) -> PyResult<F64Array<'py>> {
        to_nd(py, self.inner.rest_offsets().to_vec(), &[self.inner.len()])
    }

    /// Rest local rotations, (J, 4) float64 x, y, z, w (a copy).
    #[getter]
    fn rest_rotations<'py>(&self, py: Python<'py>) -> PyResult<F64Array<'py>> {
        to_nd(
            py,
            self.inner.rest_rotations().to_vec(),
            &[self.inner.len()],
        )
    }

    /// Index of the root joint.
    #[getter]
    fn root(&self) -> usize {
        self.inner.root()
    }

    /// Number of joints J.
    #[getter]
    fn n_joints(&self) -> usize {
        self.inner.len()
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Children of joint `i` (index order).
    fn children(&self, i: i64) -> PyResult<Vec<usize>> {
        Ok(self.inner.children(check_joint(&self.inner, i)?).to_vec())
    }

    /// Parents-first joint order (depth-first from the root).
    fn order(&self) -> Vec<usize> {
        self.inner.order().to_vec()
    }

    /// Index of the joint called `name` (KeyError if absent).
    fn index(&self, name: &str) -> PyResult<usize> {
        self.inner
            .index_of(name)
            .ok_or_else(|| PyKeyError::new_err(format!("no joint named {name:?} in the skeleton")))
    }

    /// World positions of the joints in the rest pose, (J, 3).
    fn rest_positions<'py>(&self, py: Python<'py>) -> PyResult<F64Array<'py>> {
        to_nd(py, rest_world(&self.inner).positions, &[self.inner.len()])
    }

    /// Diagonal of the bounding box of the rest joint positions.
    fn size(&self) -> f64 {
        skeleton_size(&self.inner)
    }

    /// fk(pose) -> (positions (J, 3), rotations (J, 4)): world transforms of a pose.
    fn fk<'py>(&self, py: Python<'py>, pose: &PyPose) -> PyResult<(F64Array<'py>, F64Array<'py>)> {
        let w = fk(&self.inner, &pose.inner).map_err(to_py)?;
        let n = self.inner.len();
        Ok((to_nd(py, w.positions, &[n])?, to_nd(py, w.rotations, &[n])?))
    }

    /// fk_clip(rotations (F, J, 4), root_translations (F, 3), translations=None (F, J, 3))
    /// -> (positions (F, J, 3), rotations (F, J, 4)). Parallel over frames.
    #[pyo3(signature = (rotations, root_translations, translations=None))]
    fn fk_clip<'py>(
        &self,
        py: Python<'py>,
        rotations: &Bound<'py, PyAny>,
        root_translations: &Bound<'py, PyAny>,
        translations: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(F64Array<'py>, F64Array<'py>)> {
        let clip = clip_from(self.inner.len(), rotations, root_translations, translations)?;
        let s = self.inner.clone();
        let w = run(py, move || fk_clip(&s, &clip))?;
        let lead = [w.frames(), self.inner.len()];
        Ok((
            to_nd(py, w.positions, &lead)?,
            to_nd(py, w.rotations, &lead)?,
        ))
    }

    /// The joint frames' layout: list of (joint, child or -1, kind) with kind one of
    /// "chain", "root", "end", "single" — one entry per child branch of each joint, one
    /// for an end effector. Frame arrays follow this order.
    fn frame_keys(&self) -> Vec<(usize, i64, &'static str)> {
        self.planes
            .keys()
            .iter()
            .map(|k| {
                (
                    k.joint,
                    k.child.map_or(-1, |c| c as i64),
                    match k.kind {
                        FrameKind::Chain => "chain",
                        FrameKind::Root => "root",
                        FrameKind::End => "end",
                        FrameKind::Single => "single",
                    },
                )
            })
            .collect()
    }

    /// Rest joint frames, (K, 4, 3): per frame the rows origin, x, y, z (SPEC §5).
    fn rest_frames<'py>(&self, py: Python<'py>) -> PyResult<F64Array<'py>> {
        let rows = frames_to_rows(&self.planes.rest().frames);
        to_nd(py, rows, &[self.planes.len(), 4])
    }

    /// joint_frames(positions (J, 3), rotations (J, 4)) -> (K, 4, 3): the frames of a
    /// posed skeleton (world transforms from `fk`).
    fn joint_frames<'py>(
        &self,
        py: Python<'py>,
        positions: &Bound<'py, PyAny>,
        rotations: &Bound<'py, PyAny>,
    ) -> PyResult<F64Array<'py>> {
        let (_, p) = rows_nd::<3>(positions, "positions", Some(2))?;
        let (_, r) = rows_nd::<4>(rotations, "rotations", Some(2))?;
        let w = WorldPose {
            positions: p,
            rotations: r,
        };
        let f = self.planes.pose(&w).map_err(to_py)?;
        to_nd(py, frames_to_rows(&f.frames), &[self.planes.len(), 4])
    }

    /// clip_frames(positions (F, J, 3), rotations (F, J, 4)) -> (F, K, 4, 3), parallel.
    fn clip_frames<'py>(
        &self,
        py: Python<'py>,
        positions: &Bound<'py, PyAny>,
        rotations: &Bound<'py, PyAny>,
    ) -> PyResult<F64Array<'py>> {
        let (lp, p) = rows_nd::<3>(positions, "positions", Some(3))?;
        let (lr, r) = rows_nd::<4>(rotations, "rotations", Some(3))?;
        if lp != lr || lp[1] != self.inner.len() {
            return Err(PyValueError::new_err(format!(
                "positions {lp:?} and rotations {lr:?} must both be (frames, {}, k)",
                self.inner.len()
            )));
        }
        let w = ClipWorld {
            n_joints: self.inner.len(),
            positions: p,
            rotations: r,
        };
        let planes = self.planes.clone();
        let f = run(py, move || planes.clip(&w))?;
        to_nd(py, frames_to_rows(&f), &[lp[0], self.planes.len(), 4])
    }

    fn __repr__(&self) -> String {
        format!(
            "Skeleton(n_joints={}, root={:?})",
            self.inner.len(),
            self.inner.names()[self.inner.root()]
        )
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        match other.cast::<PySkeleton>() {
            Ok(o) => *self.inner == *o.get().inner,
            Err(_) => false,
        }
    }
}

fn clip_from(
    n: usize,
    rotations: &Bound<'_, PyAny>,
    root_translations: &Bound<'_, PyAny>,
    translations: Option<&Bound<'_, PyAny>>,
) -> PyResult<Clip> {
    let (lr, r) = rows_nd::<4>(rotations, "rotations", Some(3))?;
    let (lt, t) = rows_nd::<3>(root_translations, "root_translations", Some(2))?;
    if lr[1] != n || lr[0] != lt[0] {
        return Err(PyValueError::new_err(format!(
            "rotations must be (frames, {n}, 4) and root_translations (frames, 3); \
             got {lr:?}+[4] and {lt:?}+[3]"
        )));
    }
    let tr = translations
        .map(|x| rows_nd::<3>(x, "translations", Some(3)))
        .transpose()?;
    if let Some((l, _)) = &tr {
        if *l != lr {
            return Err(PyValueError::new_err(format!(
                "translations must be (frames, {n}, 3) like rotations; got {l:?}+[3]"
            )));
        }
    }
    Clip::new(n, r, t, tr.map(|x| x.1)).map_err(to_py)
}

/// One pose: local rotations (J, 4) x, y, z, w, root translation, optional per-joint
/// local translations (J, 3) (immutable).
#[pyclass(frozen, name = "Pose", module = "layeranim_rs._core")]
pub struct PyPose {
    /// the core pose
    pub inner: Pose,
}

#[pymethods]
impl PyPose {
    /// Pose(rotations, root_translation, translations=None)
    #[new]
    #[pyo3(signature = (rotations, root_translation, translations=None))]
    fn new(
        rotations: &Bound<'_, PyAny>,
        root_translation: &Bound<'_, PyAny>,
        translations: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let (_, r) = rows_nd::<4>(rotations, "rotations", Some(2))?;
        let t = vec3(root_translation, "root_translation")?;
        let tr = translations
            .map(|x| rows_nd::<3>(x, "translations", Some(2)).map(|v| v.1))
            .transpose()?;
        Ok(PyPose {
            inner: Pose::new(r, t, tr).map_err(to_py)?,
        })
    }

    /// The rest pose of `skeleton`.
    #[staticmethod]
    fn rest(skeleton: &PySkeleton) -> Self {
        PyPose {
            inner: Pose::rest(&skeleton.inner),
        }
    }

    /// Local rotations (J, 4) float64.
    #[getter]
    fn rotations<'py>(&self, py: Python<'py>) -> PyResult<F64Array<'py>> {
        to_nd(py, self.inner.rotations().to_vec(), &[self.inner.len()])
    }

    /// Root translation (3,) float64.
    #[getter]
    fn root_translation<'py>(&self, py: Python<'py>) -> PyResult<F64Array<'py>> {
        let v = self.inner.root_translation().to_vec();
        Ok(ArrayD::from_shape_vec(IxDyn(&[3]), v)
            .map_err(|e| PyValueError::new_err(e.to_string()))?
            .into_pyarray(py))
    }

    /// Per-joint local translations (J, 3), or None.
    #[getter]
    fn translations<'py>(&self, py: Python<'py>) -> PyResult<Option<F64Array<'py>>> {
        self.inner
            .translations()
            .map(|t| to_nd(py, t.to_vec(), &[t.len()]))
            .transpose()
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __repr__(&self) -> String {
        format!("Pose(n_joints={})", self.inner.len())
    }
}

/// euler_to_quat(angles (..., 3) degrees in channel order, order "ZYX" etc.)
/// -> (..., 4) unit quaternions x, y, z, w; R = R_order[0]·R_order[1]·R_order[2].
#[pyfunction]
pub fn euler_to_quat<'py>(
    py: Python<'py>,
    angles: &Bound<'py, PyAny>,
    order: &str,
) -> PyResult<F64Array<'py>> {
    let o = parse_order(order).map_err(to_py)?;
    let (lead, a) = rows_nd::<3>(angles, "angles", None)?;
    let q = run(py, move || Ok(core_euler_to_quat(&a, o)))?;
    to_nd(py, q, &lead)
}

/// quat_to_euler(quats (..., 4), order) -> (..., 3) degrees in channel order.
#[pyfunction]
pub fn quat_to_euler<'py>(
    py: Python<'py>,
    quats: &Bound<'py, PyAny>,
    order: &str,
) -> PyResult<F64Array<'py>> {
    let o = parse_order(order).map_err(to_py)?;
    let (lead, q) = rows_nd::<4>(quats, "quats", None)?;
    let e: Vec<[f64; 3]> = q.iter().map(|r| core_quat_to_euler(*r, o)).collect();
    to_nd(py, e, &lead)
}

/// two_bone_ik(skeleton, pose, end, target, pole=None) -> (Pose, reached, distance)
///
/// Pose the limb grandparent(end) → parent(end) → end so that `end` reaches `target`,
/// bending towards the world point `pole`.
#[pyfunction]
#[pyo3(signature = (skeleton, pose, end, target, pole=None))]
pub fn two_bone_ik(
    skeleton: &PySkeleton,
    pose: &PyPose,
    end: i64,
    target: &Bound<'_, PyAny>,
    pole: Option<&Bound<'_, PyAny>>,
) -> PyResult<(PyPose, bool, f64)> {
    let end = check_joint(&skeleton.inner, end)?;
    let t = vec3(target, "target")?;
    let p = pole.map(|p| vec3(p, "pole")).transpose()?;
    let r = core_ik(&skeleton.inner, &pose.inner, end, t, p).map_err(to_py)?;
    Ok((PyPose { inner: r.pose }, r.reached, r.distance))
}

/// sample_rotations(times (K,), keys (K, 4), at (N,)) -> (N, 4) by slerp.
#[pyfunction]
pub fn sample_rotation_track<'py>(
    py: Python<'py>,
    times: Vec<f64>,
    keys: &Bound<'py, PyAny>,
    at: Vec<f64>,
) -> PyResult<F64Array<'py>> {
    let (_, k) = rows_nd::<4>(keys, "keys", Some(2))?;
    let n = at.len();
    let out = sample_rotations(&times, &k, &at).map_err(to_py)?;
    to_nd(py, out, &[n])
}

/// sample_vector_track(times (K,), keys (K, 3), at (N,)) -> (N, 3), linear.
#[pyfunction]
pub fn sample_vector_track<'py>(
    py: Python<'py>,
    times: Vec<f64>,
    keys: &Bound<'py, PyAny>,
    at: Vec<f64>,
) -> PyResult<F64Array<'py>> {
    let (_, k) = rows_nd::<3>(keys, "keys", Some(2))?;
    let n = at.len();
    let out = sample_vectors(&times, &k, &at).map_err(to_py)?;
    to_nd(py, out, &[n])
}

/// retarget_clip(source, rotations (F, Js, 4), root_translations (F, 3),
/// translations (F, Js, 3) | None, target, pairs [(target joint, source joint)],
/// root_scale) -> (rotations (F, Jt, 4), root_translations (F, 3))
#[pyfunction]
#[pyo3(signature = (source, rotations, root_translations, translations, target, pairs, root_scale))]
pub fn retarget_clip<'py>(
    py: Python<'py>,
    source: &PySkeleton,
    rotations: &Bound<'py, PyAny>,
    root_translations: &Bound<'py, PyAny>,
    translations: Option<&Bound<'py, PyAny>>,
    target: &PySkeleton,
    pairs: Vec<(usize, usize)>,
    root_scale: f64,
) -> PyResult<(F64Array<'py>, F64Array<'py>)> {
    let clip = clip_from(
        source.inner.len(),
        rotations,
        root_translations,
        translations,
    )?;
    let (s, t) = (source.inner.clone(), target.inner.clone());
    let out = run(py, move || retarget(&s, &clip, &t, &pairs, root_scale))?;
    let f = out.frames();
    Ok((
        to_nd(py, out.rotations().to_vec(), &[f, target.inner.len()])?,
        to_nd(py, out.root_translations().to_vec(), &[f])?,
    ))
}

/// reeb_graph(mesh, band, source=None) -> dict: the Reeb graph of the edge distance
/// from `source` (default: an extremity of the largest piece), cut in bands of width
/// `band`. Keys: source, distance (V,), node_of (V,) uint32 (2^32-1: unreached),
/// centroids (N, 3), levels (N,), areas (N,), radii (N,), edges (E, 2) uint32.
#[pyfunction]
#[pyo3(signature = (mesh, band, source=None))]
pub fn reeb_graph<'py>(
    py: Python<'py>,
    mesh: &super::mesh::PyTriMesh,
    band: f64,
    source: Option<u32>,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    use super::arrays::{rows_to_py, vec_to_py};
    let m = mesh.inner.clone();
    let g = super::detach::run(py, move || {
        crate::skeleton::reeb_graph(m.vertices(), m.faces(), band, source)
    })?;
    let d = pyo3::types::PyDict::new(py);
    d.set_item("source", g.source)?;
    d.set_item("distance", vec_to_py(py, g.distance))?;
    d.set_item("node_of", vec_to_py(py, g.node_of))?;
    d.set_item("centroids", rows_to_py(py, g.centroids))?;
    d.set_item("levels", vec_to_py(py, g.levels))?;
    d.set_item("areas", vec_to_py(py, g.areas))?;
    d.set_item("radii", vec_to_py(py, g.radii))?;
    d.set_item("edges", rows_to_py(py, g.edges))?;
    Ok(d)
}
