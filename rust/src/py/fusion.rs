//! Binding of [`crate::fusion`] and [`crate::simplify`]: the incremental `Fusion`
//! volume and `decimate_mesh`.

use std::sync::Arc;

use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use super::arrays::{attribute, float_rows, index_rows, rows_to_py, vec_to_py, AttrData};
use super::detach::run;
use super::mesh::PyTriMesh;
use crate::fusion::sparse_grid::decode_normal;
use crate::fusion::{Fusion, IntegrateReport, PatchIn};
use crate::mesh::{Attribute, TriMesh};

/// Fusion(voxel_size, d_max=None, normal_agreement=0.5, max_hole_perimeter=None,
/// max_memory=None): an incremental normal-volume fusion volume (SPEC §3) on a sparse
/// grid of 8³ blocks. Each patch's holes with a boundary loop of at most
/// max_hole_perimeter (default 4·d_max; 0: none) and at most 16 edges are closed
/// before it is integrated, so dropouts inside good data do not taper its weights
/// away. A patch whose integration would take more memory than max_memory bytes in
/// all (default: what the system has available, checked before each patch on Linux;
/// float("inf"): no check) is refused before anything is allocated, with the voxel
/// size that would fit.
#[pyclass(name = "Fusion", module = "layeranim_rs._core")]
pub struct PyFusion {
    inner: Fusion,
}

enum PatchData {
    Mesh(Arc<TriMesh>),
    Arrays(Vec<[f32; 3]>, Vec<[u32; 3]>),
}

fn patch_data(patch: &Bound<'_, PyAny>) -> PyResult<PatchData> {
    if let Ok(m) = patch.cast::<PyTriMesh>() {
        return Ok(PatchData::Mesh(m.get().inner.clone()));
    }
    if let Ok(t) = patch.cast::<PyTuple>() {
        if t.len() == 2 {
            let v = float_rows::<3>(&t.get_item(0)?, "patch vertices")?;
            let f = index_rows::<3>(&t.get_item(1)?, "patch faces")?;
            return Ok(PatchData::Arrays(v, f));
        }
    }
    Err(PyTypeError::new_err(format!(
        "patch must be a TriMesh or a (vertices (n,3), faces (m,3)) tuple; got {}. Fix: \
         pass layeranim_rs.TriMesh(vertices, faces) or (vertices, faces)",
        patch.get_type().name()?
    )))
}

impl PyFusion {
    /// Integrate the patches of `pair` (emptied) with `Fusion::integrate_many`,
    /// appending their reports to `out`; an error names the patch by its index in the
    /// whole sequence (`out.len()` before it).
    fn integrate_pair<'py>(
        &mut self,
        py: Python<'py>,
        pair: &mut Vec<(PatchData, Option<Vec<f32>>)>,
        sigma: Option<f64>,
        out: &mut Vec<Bound<'py, PyDict>>,
    ) -> PyResult<()> {
        if pair.is_empty() {
            return Ok(());
        }
        let inner = &mut self.inner;
        let data = std::mem::take(pair);
        let reps = py.detach(|| {
            let ins: Vec<PatchIn<'_>> = data
                .iter()
                .map(|(d, conf)| {
                    let (vertices, faces) = match d {
                        PatchData::Mesh(m) => (m.vertices(), m.faces()),
                        PatchData::Arrays(v, f) => (&v[..], &f[..]),
                    };
                    PatchIn {
                        vertices,
                        faces,
                        sigma,
                        confidence: conf.as_deref(),
                    }
                })
                .collect();
            inner.integrate_many(&ins)
        });
        for rep in reps {
            match rep {
                Ok(rep) => out.push(report_dict(py, &rep)?),
                Err(e) => {
                    let i = out.len();
                    return Err(in_patch(
                        py,
                        super::errors::to_py(e),
                        i,
                        std::mem::take(out),
                    )?);
                }
            }
        }
        Ok(())
    }
}

/// A patch's integration report as a dict.
fn report_dict<'py>(py: Python<'py>, rep: &IntegrateReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("triangles", rep.triangles)?;
    d.set_item("skipped_triangles", rep.skipped_triangles)?;
    d.set_item("candidates", rep.candidates)?;
    d.set_item("new_blocks", rep.new_blocks)?;
    d.set_item("visits", rep.visits)?;
    d.set_item("solves", rep.solves)?;
    d.set_item("duplicate_faces", rep.duplicate_faces)?;
    d.set_item("hole_triangles", rep.hole_triangles)?;
    Ok(d)
}

/// `e`, raised by patch `i` of a batch after the patches before it were integrated
/// with `reports`, as the same exception naming the patch, with attributes `patch`
/// (`i`), `reason` (the message of `e`) and `reports`.
fn in_patch<'py>(
    py: Python<'py>,
    e: PyErr,
    i: usize,
    reports: Vec<Bound<'py, PyDict>>,
) -> PyResult<PyErr> {
    let reason = e.value(py).str()?.to_string();
    let kept = match reports.len() {
        0 => "no patch was integrated".to_string(),
        1 => "patch 0 stays integrated".to_string(),
        n => format!("patches 0–{} stay integrated", n - 1),
    };
    let err = PyErr::from_type(e.get_type(py), format!("patch {i}: {reason} ({kept})"));
    let v = err.value(py);
    v.setattr("patch", i)?;
    v.setattr("reason", reason)?;
    v.setattr("reports", reports)?;
    Ok(err)
}

#[pymethods]
impl PyFusion {
    #[new]
    #[pyo3(signature = (
        voxel_size, d_max=None, normal_agreement=0.5, max_hole_perimeter=None, max_memory=None
    ))]
    fn new(
        voxel_size: f64,
        d_max: Option<f64>,
        normal_agreement: f64,
        max_hole_perimeter: Option<f64>,
        max_memory: Option<f64>,
    ) -> PyResult<Self> {
        let mut inner =
            Fusion::new(voxel_size, d_max, normal_agreement).map_err(super::errors::to_py)?;
        inner
            .set_max_hole_perimeter(max_hole_perimeter)
            .map_err(super::errors::to_py)?;
        inner
            .set_memory_limit(max_memory)
            .map_err(super::errors::to_py)?;
        Ok(PyFusion { inner })
    }

    /// The voxel size.
    #[getter]
    fn voxel_size(&self) -> f64 {
        self.inner.voxel_size()
    }

    /// The memory budget in bytes (None: what the system has available, checked
    /// before each patch).
    #[getter]
    fn max_memory(&self) -> Option<f64> {
        self.inner.memory_limit()
    }

    /// The envelope d_max (None until fixed by the first patch when not given).
    #[getter]
    fn d_max(&self) -> Option<f64> {
        self.inner.d_max()
    }

    /// integrate(patch, sigma=None, confidence=None) -> dict
    ///
    /// Add one patch (a TriMesh or a (vertices, faces) pair; normals must face the
    /// sensor/outward). `sigma` is its measurement error (weight 1/σ²; also sets
    /// d_max = max(4h, 3σ) when d_max was not given); `confidence` (n,) multiplies
    /// the per-vertex weight (default: the mesh's "confidence" attribute if any).
    #[pyo3(signature = (patch, sigma=None, confidence=None))]
    fn integrate<'py>(
        &mut self,
        py: Python<'py>,
        patch: &Bound<'py, PyAny>,
        sigma: Option<f64>,
        confidence: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let data = patch_data(patch)?;
        let mut conf: Option<Vec<f32>> = match confidence {
            Some(c) => match attribute(c, "confidence")? {
                AttrData::F32(1, d) => Some(d),
                _ => {
                    return Err(PyTypeError::new_err(
                        "confidence must be a 1-D (n,) float array, one value per vertex",
                    ))
                }
            },
            None => None,
        };
        if conf.is_none() {
            if let PatchData::Mesh(m) = &data {
                if let Some(Attribute::F32 { cols: 1, data }) = m.attributes().get("confidence") {
                    conf = Some(data.clone());
                }
            }
        }
        let inner = &mut self.inner;
        let rep = run(py, move || match &data {
            PatchData::Mesh(m) => inner.integrate(m.vertices(), m.faces(), sigma, conf.as_deref()),
            PatchData::Arrays(v, f) => inner.integrate(v, f, sigma, conf.as_deref()),
        })?;
        report_dict(py, &rep)
    }

    /// integrate_many(patches, sigma=None) -> list[dict]
    ///
    /// Integrate a sequence of patches in order (each as for integrate, with its
    /// "confidence" attribute when it is a TriMesh that has one): the same result as
    /// integrate on each in turn, faster, since two consecutive patches are prepared
    /// side by side (any iterable, a generator too: it is taken two patches at a
    /// time, never held whole). Returns one report per patch. A patch that fails raises, naming
    /// it; the patches before it stay integrated. The exception has attributes
    /// `patch` (its index), `reason` (the message for that patch alone) and `reports`
    /// (those of the patches integrated).
    #[pyo3(signature = (patches, sigma=None))]
    fn integrate_many<'py>(
        &mut self,
        py: Python<'py>,
        patches: &Bound<'py, PyAny>,
        sigma: Option<f64>,
    ) -> PyResult<Vec<Bound<'py, PyDict>>> {
        // two at a time (what Fusion::integrate_many prepares side by side), so a long
        // sequence or a generator is never held in memory whole
        let mut out = Vec::new();
        let mut pair: Vec<(PatchData, Option<Vec<f32>>)> = Vec::with_capacity(2);
        for (i, p) in patches.try_iter()?.enumerate() {
            let d = match p.and_then(|p| patch_data(&p)) {
                Ok(d) => d,
                Err(e) => {
                    // what came before is integrated first
                    self.integrate_pair(py, &mut pair, sigma, &mut out)?;
                    return Err(in_patch(py, e, i, out)?);
                }
            };
            let conf = match &d {
                PatchData::Mesh(m) => match m.attributes().get("confidence") {
                    Some(Attribute::F32 { cols: 1, data }) => Some(data.clone()),
                    _ => None,
                },
                PatchData::Arrays(..) => None,
            };
            pair.push((d, conf));
            if pair.len() == 2 {
                self.integrate_pair(py, &mut pair, sigma, &mut out)?;
            }
        }
        self.integrate_pair(py, &mut pair, sigma, &mut out)?;
        Ok(out)
    }

    /// extract_mesh(min_weight=0.0, min_piece_faces=16, fill_pinholes=True) -> TriMesh:
    /// sparse Marching Cubes of the fused zero level over cubes whose 8 corners all
    /// have weight > min_weight; with fill_pinholes, clusters of at most 6 unobserved
    /// voxels enclosed by observed ones first take their neighbours' mean (gaps between
    /// the normal volumes of noisy patches, not unseen space); pieces of fewer than
    /// min_piece_faces faces or less than d_max across (voxel-scale noise) are dropped
    /// unless every piece is that small (0 keeps all).
    #[pyo3(signature = (min_weight=0.0, min_piece_faces=16, fill_pinholes=true))]
    fn extract_mesh(
        &self,
        py: Python<'_>,
        min_weight: f64,
        min_piece_faces: usize,
        fill_pinholes: bool,
    ) -> PyResult<PyTriMesh> {
        let inner = &self.inner;
        Ok(PyTriMesh::wrap(run(py, || {
            inner.extract_mesh(min_weight, min_piece_faces, fill_pinholes)
        })?))
    }

    /// voxels(min_weight=0.0) -> dict: the fused field at the voxels of weight >
    /// min_weight, in storage order — "coords" (n,3) int64 voxel indices, "points"
    /// (n,3) float64 centres (coords × voxel_size), "sdf" (n,) float32 signed
    /// distance (> 0 outside), "weight" (n,) float32, "normal" (n,3) float32.
    #[pyo3(signature = (min_weight=0.0))]
    fn voxels<'py>(&self, py: Python<'py>, min_weight: f64) -> PyResult<Bound<'py, PyDict>> {
        let grid = self.inner.grid();
        let h = self.inner.voxel_size();
        let vox = run(py, || Ok(grid.observed(min_weight as f32)))?;
        let coords: Vec<[i64; 3]> = vox.iter().map(|v| v.0).collect();
        let points: Vec<[f64; 3]> = coords.iter().map(|c| c.map(|x| x as f64 * h)).collect();
        let normals: Vec<[f32; 3]> = vox
            .iter()
            .map(|v| {
                let n = decode_normal(v.1.n);
                [n.x as f32, n.y as f32, n.z as f32]
            })
            .collect();
        let d = PyDict::new(py);
        d.set_item("coords", rows_to_py(py, coords))?;
        d.set_item("points", rows_to_py(py, points))?;
        d.set_item("sdf", vec_to_py(py, vox.iter().map(|v| v.1.d).collect()))?;
        d.set_item("weight", vec_to_py(py, vox.iter().map(|v| v.1.w).collect()))?;
        d.set_item("normal", rows_to_py(py, normals))?;
        Ok(d)
    }

    /// memory_estimate(patch, sigma=None) -> dict: what integrating the patch would
    /// take, estimated without allocating — "area" (its surface area), "voxels"
    /// (about area · 2·d_max / voxel_size³ lie in its envelope) and "bytes" (its
    /// prepared triangles, candidates and the grid's growth; the max_memory check).
    #[pyo3(signature = (patch, sigma=None))]
    fn memory_estimate<'py>(
        &self,
        py: Python<'py>,
        patch: &Bound<'py, PyAny>,
        sigma: Option<f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let data = patch_data(patch)?;
        let inner = &self.inner;
        let e = run(py, move || {
            Ok(match &data {
                PatchData::Mesh(m) => inner.memory_estimate(m.vertices(), m.faces(), sigma),
                PatchData::Arrays(v, f) => inner.memory_estimate(v, f, sigma),
            })
        })?;
        let d = PyDict::new(py);
        d.set_item("area", e.area)?;
        d.set_item("voxels", e.voxels)?;
        d.set_item("bytes", e.bytes)?;
        Ok(d)
    }

    /// stats() -> dict: voxels, observed_voxels, blocks, bytes, bytes_per_voxel,
    /// patches, triangles, voxel_size, d_max.
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.stats();
        let d = PyDict::new(py);
        d.set_item("voxels", s.grid.voxels)?;
        d.set_item("observed_voxels", s.grid.observed_voxels)?;
        d.set_item("blocks", s.grid.blocks)?;
        d.set_item("bytes", s.grid.bytes)?;
        d.set_item(
            "bytes_per_voxel",
            if s.grid.voxels > 0 {
                s.grid.bytes as f64 / s.grid.voxels as f64
            } else {
                0.0
            },
        )?;
        d.set_item("patches", s.patches)?;
        d.set_item("triangles", s.triangles)?;
        d.set_item("voxel_size", self.inner.voxel_size())?;
        d.set_item("d_max", s.d_max)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let s = self.inner.stats();
        format!(
            "Fusion(voxel_size={}, d_max={:?}, patches={}, blocks={})",
            self.inner.voxel_size(),
            s.d_max,
            s.patches,
            s.grid.blocks
        )
    }
}

/// decimate_mesh(mesh, target_faces=None, max_error=None, boundary="lock") -> (TriMesh, dict)
///
/// Quadric-error decimation (SPEC §3 step 5); boundary "lock" keeps open boundaries
/// exactly, "free" lets them collapse too. The dict reports faces_before,
/// faces_after, collapses, max_error (rms plane distance), locked_vertices,
/// boundary_vertices, non_manifold_vertices, seam_vertices, the collapses refused by
/// the link condition (refused_link), by flips (refused_flip) and by locked ends
/// (refused_locked), and why it stopped (stop: "target", "max_error", "no_collapse").
#[pyfunction]
#[pyo3(signature = (mesh, target_faces=None, max_error=None, boundary="lock"))]
pub fn decimate_mesh<'py>(
    py: Python<'py>,
    mesh: &PyTriMesh,
    target_faces: Option<usize>,
    max_error: Option<f64>,
    boundary: &str,
) -> PyResult<(PyTriMesh, Bound<'py, PyDict>)> {
    use crate::simplify::Boundary;
    let mode = match boundary {
        "lock" => Boundary::Lock,
        "free" => Boundary::Free,
        other => {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "boundary must be 'lock' or 'free', got {other:?}"
            )))
        }
    };
    let m = mesh.inner.clone();
    let (out, rep) = run(py, move || {
        crate::simplify::decimate_with(&m, target_faces, max_error, mode)
    })?;
    let d = PyDict::new(py);
    d.set_item("faces_before", rep.faces_before)?;
    d.set_item("faces_after", rep.faces_after)?;
    d.set_item("collapses", rep.collapses)?;
    d.set_item("max_error", rep.max_error)?;
    d.set_item("locked_vertices", rep.locked_vertices)?;
    d.set_item("boundary_vertices", rep.boundary_vertices)?;
    d.set_item("non_manifold_vertices", rep.non_manifold_vertices)?;
    d.set_item("seam_vertices", rep.seam_vertices)?;
    d.set_item("refused_link", rep.refused_link)?;
    d.set_item("refused_flip", rep.refused_flip)?;
    d.set_item("refused_locked", rep.refused_locked)?;
    d.set_item("stop", rep.stop.name())?;
    Ok((PyTriMesh::wrap(out), d))
}
