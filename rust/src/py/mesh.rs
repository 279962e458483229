//! Binding of [`crate::mesh`]: the frozen `TriMesh` wrapper and its queries.

use std::collections::BTreeMap;
use std::sync::Arc;

use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use super::arrays::{
    attribute, float_rows, index_rows, index_vec, rows_to_py, vec_to_py, AttrData,
};
use super::detach::run;
use crate::mesh::{face_normals, vertex_normals, Attribute, Topology, TriMesh, TriMeshParts};

type Corners<'py> = (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>);

/// A validated triangle mesh owned by the Rust core (immutable).
#[pyclass(frozen, name = "TriMesh", module = "layeranim_rs._core")]
pub struct PyTriMesh {
    /// the core mesh
    pub inner: Arc<TriMesh>,
}

impl PyTriMesh {
    /// Wrap a core mesh.
    pub fn wrap(m: TriMesh) -> Self {
        PyTriMesh { inner: Arc::new(m) }
    }
}

fn attr_to_py<'py>(py: Python<'py>, a: &Attribute) -> PyResult<Bound<'py, PyAny>> {
    Ok(match a {
        Attribute::F32 { cols, data } => {
            let arr = vec_to_py(py, data.clone());
            if *cols == 1 {
                arr.into_any()
            } else {
                arr.reshape([data.len() / cols, *cols])?.into_any()
            }
        }
        Attribute::U8 { cols, data } => {
            let arr = vec_to_py(py, data.clone());
            if *cols == 1 {
                arr.into_any()
            } else {
                arr.reshape([data.len() / cols, *cols])?.into_any()
            }
        }
    })
}

use numpy::PyArrayMethods;

#[pymethods]
impl PyTriMesh {
    /// TriMesh(vertices, faces, uvs=None, uv_faces=None, face_groups=None,
    ///         group_names=None, attributes=None, material_library=None,
    ///         material_name=None, texture=None)
    #[new]
    #[pyo3(signature = (vertices, faces, uvs=None, uv_faces=None, face_groups=None,
        group_names=None, attributes=None, material_library=None, material_name=None,
        texture=None))]
    fn new(
        py: Python<'_>,
        vertices: &Bound<'_, PyAny>,
        faces: &Bound<'_, PyAny>,
        uvs: Option<&Bound<'_, PyAny>>,
        uv_faces: Option<&Bound<'_, PyAny>>,
        face_groups: Option<&Bound<'_, PyAny>>,
        group_names: Option<Vec<String>>,
        attributes: Option<&Bound<'_, PyDict>>,
        material_library: Option<String>,
        material_name: Option<String>,
        texture: Option<String>,
    ) -> PyResult<Self> {
        let mut attrs = BTreeMap::new();
        if let Some(d) = attributes {
            for (k, v) in d.iter() {
                let name: String = k.extract()?;
                let a = match attribute(&v, &format!("attributes['{name}']"))? {
                    AttrData::F32(cols, data) => Attribute::F32 { cols, data },
                    AttrData::U8(cols, data) => Attribute::U8 { cols, data },
                };
                attrs.insert(name, a);
            }
        }
        let parts = TriMeshParts {
            vertices: float_rows::<3>(vertices, "vertices")?,
            faces: index_rows::<3>(faces, "faces")?,
            uvs: uvs.map(|u| float_rows::<2>(u, "uvs")).transpose()?,
            uv_faces: uv_faces
                .map(|u| index_rows::<3>(u, "uv_faces"))
                .transpose()?,
            face_groups: face_groups
                .map(|g| index_vec(g, "face_groups"))
                .transpose()?,
            group_names: group_names.unwrap_or_default(),
            attributes: attrs,
            material_library,
            material_name,
            texture,
        };
        Ok(Self::wrap(run(py, move || TriMesh::from_parts(parts))?))
    }

    /// Positions, `(n, 3)` float32 (a copy).
    #[getter]
    fn vertices<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        rows_to_py(py, self.inner.vertices().to_vec())
    }

    /// Triangles, `(m, 3)` uint32 (a copy).
    #[getter]
    fn faces<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<u32>> {
        rows_to_py(py, self.inner.faces().to_vec())
    }

    /// Texture coordinates `(k, 2)` float32, or None.
    #[getter]
    fn uvs<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<f32>>> {
        self.inner.uvs().map(|u| rows_to_py(py, u.to_vec()))
    }

    /// Per-corner UV indices `(m, 3)` uint32, or None.
    #[getter]
    fn uv_faces<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<u32>>> {
        self.inner.uv_faces().map(|u| rows_to_py(py, u.to_vec()))
    }

    /// Per-face group ids `(m,)` uint32, or None.
    #[getter]
    fn face_groups<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<u32>>> {
        self.inner.face_groups().map(|g| vec_to_py(py, g.to_vec()))
    }

    /// Group names, indexed by `face_groups`.
    #[getter]
    fn group_names(&self) -> Vec<String> {
        self.inner.group_names().to_vec()
    }

    /// Per-vertex attributes: name → `(n,)` or `(n, k)` array (copies).
    #[getter]
    fn attributes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, a) in self.inner.attributes() {
            d.set_item(k, attr_to_py(py, a)?)?;
        }
        Ok(d)
    }

    /// Material library file name (OBJ `mtllib`), or None.
    #[getter]
    fn material_library(&self) -> Option<String> {
        self.inner.material_library().map(str::to_string)
    }

    /// Material name (OBJ `usemtl`), or None.
    #[getter]
    fn material_name(&self) -> Option<String> {
        self.inner.material_name().map(str::to_string)
    }

    /// Diffuse texture image path, or None.
    #[getter]
    fn texture(&self) -> Option<String> {
        self.inner.texture().map(str::to_string)
    }

    /// Number of vertices.
    #[getter]
    fn n_vertices(&self) -> usize {
        self.inner.n_vertices()
    }

    /// Number of faces.
    #[getter]
    fn n_faces(&self) -> usize {
        self.inner.n_faces()
    }

    /// Number of zero-area faces (counted at construction).
    #[getter]
    fn degenerate_faces(&self) -> usize {
        self.inner.degenerate_faces()
    }

    /// `(min, max)` corners of the bounding box as two `(3,)` float32 arrays.
    fn bounds<'py>(&self, py: Python<'py>) -> PyResult<Corners<'py>> {
        let (lo, hi) = self.inner.bounds().ok_or_else(|| {
            super::errors::to_py(crate::Error::Empty {
                what: "mesh".into(),
            })
        })?;
        Ok((vec_to_py(py, lo.to_vec()), vec_to_py(py, hi.to_vec())))
    }

    /// Length of the bounding-box diagonal.
    fn diagonal(&self) -> f64 {
        self.inner.diagonal()
    }

    /// Total surface area.
    fn area(&self) -> f64 {
        self.inner.area()
    }

    /// Signed enclosed volume (positive when closed and outward).
    fn signed_volume(&self) -> f64 {
        self.inner.signed_volume()
    }

    /// Angle-weighted unit vertex normals (SPEC §1), `(n, 3)` float32. Isolated
    /// vertices get a zero normal (see `topology()['isolated_vertices']`).
    fn vertex_normals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let m = self.inner.clone();
        let (n, _) = py.detach(move || vertex_normals(m.vertices(), m.faces()));
        Ok(rows_to_py(py, n))
    }

    /// Unit face normals `(m, 3)` float32 (zero for degenerate faces).
    fn face_normals<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        let m = self.inner.clone();
        let n = py.detach(move || face_normals(m.vertices(), m.faces()));
        rows_to_py(py, n)
    }

    /// Topology as a dict: edges, boundary_edges, boundary_loops (list of vertex
    /// index arrays), non_manifold_edges `(k, 2)`, inconsistent_edges, components,
    /// face_component `(m,)`, isolated_vertices, euler_characteristic, watertight,
    /// consistently_oriented.
    fn topology<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let m = self.inner.clone();
        let t = py.detach(move || Topology::new(m.n_vertices(), m.faces()));
        let d = PyDict::new(py);
        d.set_item("edges", t.edges)?;
        d.set_item("boundary_edges", t.boundary_edges)?;
        let loops = PyList::empty(py);
        for l in &t.boundary_loops {
            loops.append(vec_to_py(py, l.clone()))?;
        }
        d.set_item("boundary_loops", loops)?;
        d.set_item(
            "non_manifold_edges",
            rows_to_py(py, t.non_manifold_edges.clone()),
        )?;
        d.set_item("inconsistent_edges", t.inconsistent_edges)?;
        d.set_item("components", t.components)?;
        d.set_item("isolated_vertices", t.isolated_vertices)?;
        d.set_item("euler_characteristic", t.euler_characteristic)?;
        d.set_item("watertight", t.is_watertight())?;
        d.set_item("consistently_oriented", t.is_consistently_oriented())?;
        d.set_item("face_component", vec_to_py(py, t.face_component))?;
        Ok(d)
    }

    /// The sub-mesh of one named face group (OBJ `g`), re-indexed.
    fn select_group(&self, py: Python<'_>, name: String) -> PyResult<Self> {
        let m = self.inner.clone();
        Ok(Self::wrap(run(py, move || m.select_group(&name))?))
    }

    /// The sub-mesh of the given faces `(k,)`, re-indexed.
    fn select_faces(&self, py: Python<'_>, faces: &Bound<'_, PyAny>) -> PyResult<Self> {
        let keep: Vec<usize> = index_vec(faces, "faces")?
            .into_iter()
            .map(|f| f as usize)
            .collect();
        let m = self.inner.clone();
        Ok(Self::wrap(run(py, move || m.select_faces(&keep, None))?))
    }

    /// The same mesh with new positions `(n, 3)`.
    fn with_vertices(&self, py: Python<'_>, vertices: &Bound<'_, PyAny>) -> PyResult<Self> {
        let v = float_rows::<3>(vertices, "vertices")?;
        let m = self.inner.clone();
        Ok(Self::wrap(run(py, move || m.with_vertices(v))?))
    }

    fn __repr__(&self) -> String {
        format!(
            "TriMesh(n_vertices={}, n_faces={}{}{})",
            self.inner.n_vertices(),
            self.inner.n_faces(),
            if self.inner.uvs().is_some() {
                ", uvs"
            } else {
                ""
            },
            match self.inner.texture() {
                Some(t) => format!(", texture={t:?}"),
                None => String::new(),
            }
        )
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        match other.cast::<PyTriMesh>() {
            Ok(o) => *self.inner == *o.get().inner,
            Err(_) => false,
        }
    }
}

/// triangulate_range_grid(points, grid, cols, rows, max_edge_factor=3.0,
/// view=(0, 0, 1)) -> (faces (m,3) uint32, resolution, max_edge)
///
/// Triangulate a range image: `grid` is `(rows*cols,)` int64 with -1 where there is
/// no sample, else an index into `points (n,3)`. Neighbours farther apart than
/// `max_edge_factor` × the median sample spacing are not joined (SPEC §4).
#[pyfunction]
#[pyo3(signature = (points, grid, cols, rows, max_edge_factor=3.0, view=[0.0, 0.0, 1.0]))]
pub fn triangulate_range_grid<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    grid: &Bound<'py, PyAny>,
    cols: usize,
    rows: usize,
    max_edge_factor: f64,
    view: [f64; 3],
) -> PyResult<(Bound<'py, PyArray2<u32>>, f64, f64)> {
    let p = float_rows::<3>(points, "points")?;
    super::arrays::c_order(grid, "grid")?;
    let g: Vec<i64> = match grid.cast::<PyArray1<i64>>() {
        Ok(a) => a.readonly().as_slice()?.to_vec(),
        Err(_) => {
            return Err(pyo3::exceptions::PyTypeError::new_err(
                "grid must be a C-contiguous 1-D int64 numpy array (-1 = no sample). \
                 Fix: np.ascontiguousarray(grid, dtype=np.int64)",
            ))
        }
    };
    let t = run(py, move || {
        crate::geometry::range_grid::triangulate(&p, &g, cols, rows, max_edge_factor, view)
    })?;
    Ok((rows_to_py(py, t.faces), t.resolution, t.max_edge))
}

/// fill_holes(mesh, max_edges=None, max_diameter=None, fair=True) -> (TriMesh, dict)
///
/// Close the boundary loops of at most max_edges edges and at most max_diameter
/// across (None: any) by a constrained Delaunay triangulation of the loop's
/// projection, refined to the density of the mesh around it and faired
/// (bi-Laplacian, the loop's ring fixed) unless fair=False. The dict has `loops`,
/// `filled`, `too_large`, `non_manifold`, `cannot_parameterise` (counts) and `holes`:
/// one dict per loop (edges, first_vertex, perimeter, diameter, status, projection,
/// new_vertices, triangles, area, residual). The output has vertices and faces only.
#[pyfunction]
#[pyo3(signature = (mesh, max_edges=None, max_diameter=None, fair=true))]
pub fn fill_holes<'py>(
    py: Python<'py>,
    mesh: &PyTriMesh,
    max_edges: Option<i64>,
    max_diameter: Option<f64>,
    fair: bool,
) -> PyResult<(PyTriMesh, Bound<'py, PyDict>)> {
    use crate::mesh::{FillOptions, HoleStatus, Projection};
    let max_edges = match max_edges {
        Some(k) if k < 0 => {
            return Err(super::errors::to_py(crate::Error::invalid(format!(
                "max_edges must be ≥ 0 (or None for any), got {k}"
            ))))
        }
        k => k.map(|k| k as usize),
    };
    let opts = FillOptions {
        max_edges,
        max_diameter,
        fair,
    };
    let m = mesh.inner.clone();
    let (out, holes) = run(py, move || crate::mesh::fill_holes(&m, &opts))?;
    let status = |s: HoleStatus| match s {
        HoleStatus::Filled => "filled",
        HoleStatus::TooLarge => "too_large",
        HoleStatus::NonManifold => "non_manifold",
        HoleStatus::CannotParameterise => "cannot_parameterise",
    };
    let list = PyList::empty(py);
    let mut counts = BTreeMap::<&str, usize>::new();
    for h in &holes {
        *counts.entry(status(h.status)).or_default() += 1;
        let d = PyDict::new(py);
        d.set_item("edges", h.edges)?;
        d.set_item("first_vertex", h.first_vertex)?;
        d.set_item("perimeter", h.perimeter)?;
        d.set_item("diameter", h.diameter)?;
        d.set_item("status", status(h.status))?;
        d.set_item(
            "projection",
            h.projection.map(|p| match p {
                Projection::Plane => "plane",
                Projection::Circle => "circle",
            }),
        )?;
        d.set_item("new_vertices", h.new_vertices)?;
        d.set_item("triangles", h.triangles)?;
        d.set_item("area", h.area)?;
        d.set_item("residual", h.residual)?;
        list.append(d)?;
    }
    let d = PyDict::new(py);
    d.set_item("loops", holes.len())?;
    for k in ["filled", "too_large", "non_manifold", "cannot_parameterise"] {
        d.set_item(k, counts.get(k).copied().unwrap_or(0))?;
    }
    d.set_item("holes", list)?;
    Ok((PyTriMesh::wrap(out), d))
}
