//! The triangle mesh type: positions, counter-clockwise faces, optional texture
//! coordinates with their own per-corner index (as OBJ stores them), face groups,
//! material and texture references, and per-vertex attributes (normals, colours,
//! confidence …) so that a textured scan survives every later step.
//!
//! Validated once at construction (parry's `TriMesh::new` is the model): indices in
//! range, values finite. Degenerate faces are counted, not fatal.

use std::collections::BTreeMap;

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::math::dv;

/// A per-vertex attribute (one row per vertex).
#[derive(Debug, Clone, PartialEq)]
pub enum Attribute {
    /// `#V × k` floats, row-major (k columns; e.g. confidence k=1, normals k=3).
    F32 {
        /// number of columns
        cols: usize,
        /// `#V·cols` values
        data: Vec<f32>,
    },
    /// `#V × k` bytes (colours: k = 3 or 4).
    U8 {
        /// number of columns
        cols: usize,
        /// `#V·cols` values
        data: Vec<u8>,
    },
}

impl Attribute {
    /// Number of columns.
    pub fn cols(&self) -> usize {
        match self {
            Attribute::F32 { cols, .. } | Attribute::U8 { cols, .. } => *cols,
        }
    }
    /// Number of rows (values / columns).
    pub fn rows(&self) -> usize {
        match self {
            Attribute::F32 { cols, data } => data.len() / (*cols).max(1),
            Attribute::U8 { cols, data } => data.len() / (*cols).max(1),
        }
    }
}

/// Everything a mesh is made of, before validation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriMeshParts {
    /// positions: `#V × 3`
    pub vertices: Vec<[f32; 3]>,
    /// counter-clockwise triangles: `#F × 3` indices into `vertices`
    pub faces: Vec<[u32; 3]>,
    /// texture coordinates: `#UV × 2`
    pub uvs: Option<Vec<[f32; 2]>>,
    /// per-corner UV index: `#F × 3` indices into `uvs`
    pub uv_faces: Option<Vec<[u32; 3]>>,
    /// per-face group id: `#F` indices into `group_names`
    pub face_groups: Option<Vec<u32>>,
    /// group names (OBJ `g`/`o`), indexed by `face_groups`
    pub group_names: Vec<String>,
    /// per-vertex attributes by name ("normal", "color", "confidence", …)
    pub attributes: BTreeMap<String, Attribute>,
    /// material library file (OBJ `mtllib`), relative to the mesh file
    pub material_library: Option<String>,
    /// material name (OBJ `usemtl`)
    pub material_name: Option<String>,
    /// diffuse texture image, relative to the mesh file
    pub texture: Option<String>,
}

/// A validated triangle mesh. Immutable once built; operations return new meshes.
#[derive(Debug, Clone, PartialEq)]
pub struct TriMesh {
    parts: TriMeshParts,
    degenerate_faces: usize,
}

fn check_index(what: &str, rows: &[[u32; 3]], len: usize) -> Result<()> {
    // (in parallel for large meshes; the first offending row is reported)
    let bad = rows
        .par_iter()
        .with_min_len(1 << 14)
        .position_first(|f| f.iter().any(|&i| i as usize >= len));
    match bad {
        None => Ok(()),
        Some(row) => Err(Error::IndexOutOfRange {
            what: what.to_string(),
            row,
            index: rows[row]
                .iter()
                .find(|&&i| i as usize >= len)
                .copied()
                .unwrap_or(0) as u64,
            len,
        }),
    }
}

impl TriMesh {
    /// Build and validate. Errors name the offending row.
    pub fn new(vertices: Vec<[f32; 3]>, faces: Vec<[u32; 3]>) -> Result<Self> {
        Self::from_parts(TriMeshParts {
            vertices,
            faces,
            ..Default::default()
        })
    }

    /// Build from all parts and validate every array against the others.
    pub fn from_parts(parts: TriMeshParts) -> Result<Self> {
        let nv = parts.vertices.len();
        if let Some(row) = parts
            .vertices
            .par_iter()
            .with_min_len(1 << 14)
            .position_first(|v| !v.iter().all(|x| x.is_finite()))
        {
            return Err(Error::NonFinite {
                what: "vertices".into(),
                row,
            });
        }
        check_index("faces", &parts.faces, nv)?;
        match (&parts.uvs, &parts.uv_faces) {
            (Some(uvs), Some(uvf)) => {
                if uvf.len() != parts.faces.len() {
                    return Err(Error::Shape {
                        what: "uv_faces".into(),
                        expected: format!("{} rows (one per face)", parts.faces.len()),
                        got: format!("{} rows", uvf.len()),
                    });
                }
                for (row, t) in uvs.iter().enumerate() {
                    if !(t[0].is_finite() && t[1].is_finite()) {
                        return Err(Error::NonFinite {
                            what: "uvs".into(),
                            row,
                        });
                    }
                }
                check_index("uv_faces", uvf, uvs.len())?;
            }
            (None, None) => {}
            _ => {
                return Err(Error::invalid(
                    "uvs and uv_faces go together: give both (uv_faces may equal faces when \
                     UVs are per vertex) or neither",
                ))
            }
        }
        if let Some(g) = &parts.face_groups {
            if g.len() != parts.faces.len() {
                return Err(Error::Shape {
                    what: "face_groups".into(),
                    expected: format!("{} entries (one per face)", parts.faces.len()),
                    got: format!("{}", g.len()),
                });
            }
            for (row, &gi) in g.iter().enumerate() {
                if gi as usize >= parts.group_names.len() {
                    return Err(Error::IndexOutOfRange {
                        what: "face_groups".into(),
                        row,
                        index: gi as u64,
                        len: parts.group_names.len(),
                    });
                }
            }
        }
        for (name, a) in &parts.attributes {
            let cols = a.cols();
            let len = match a {
                Attribute::F32 { data, .. } => data.len(),
                Attribute::U8 { data, .. } => data.len(),
            };
            if cols == 0 || len != nv * cols {
                return Err(Error::Shape {
                    what: format!("vertex attribute '{name}'"),
                    expected: format!("{nv} rows × {cols} columns"),
                    got: format!("{len} values"),
                });
            }
            if let Attribute::F32 { data, .. } = a {
                if let Some(i) = data.iter().position(|x| !x.is_finite()) {
                    return Err(Error::NonFinite {
                        what: format!("vertex attribute '{name}'"),
                        row: i / cols,
                    });
                }
            }
        }
        let degenerate_faces = parts
            .faces
            .par_iter()
            .with_min_len(1 << 14)
            .filter(|f| {
                let (a, b, c) = (
                    dv(parts.vertices[f[0] as usize]),
                    dv(parts.vertices[f[1] as usize]),
                    dv(parts.vertices[f[2] as usize]),
                );
                (b - a).cross(c - a).length_squared() == 0.0
            })
            .count();
        Ok(TriMesh {
            parts,
            degenerate_faces,
        })
    }

    /// Positions: `#V × 3`.
    pub fn vertices(&self) -> &[[f32; 3]] {
        &self.parts.vertices
    }
    /// Faces: `#F × 3`.
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.parts.faces
    }
    /// Texture coordinates `#UV × 2`, if any.
    pub fn uvs(&self) -> Option<&[[f32; 2]]> {
        self.parts.uvs.as_deref()
    }
    /// Per-corner UV indices `#F × 3`, if any.
    pub fn uv_faces(&self) -> Option<&[[u32; 3]]> {
        self.parts.uv_faces.as_deref()
    }
    /// Per-face group ids `#F`, if any.
    pub fn face_groups(&self) -> Option<&[u32]> {
        self.parts.face_groups.as_deref()
    }
    /// Group names.
    pub fn group_names(&self) -> &[String] {
        &self.parts.group_names
    }
    /// Per-vertex attributes by name.
    pub fn attributes(&self) -> &BTreeMap<String, Attribute> {
        &self.parts.attributes
    }
    /// Material library reference.
    pub fn material_library(&self) -> Option<&str> {
        self.parts.material_library.as_deref()
    }
    /// Material name.
    pub fn material_name(&self) -> Option<&str> {
        self.parts.material_name.as_deref()
    }
    /// Texture image reference.
    pub fn texture(&self) -> Option<&str> {
        self.parts.texture.as_deref()
    }
    /// All parts (borrowed).
    pub fn parts(&self) -> &TriMeshParts {
        &self.parts
    }
    /// All parts (moved out).
    pub fn into_parts(self) -> TriMeshParts {
        self.parts
    }
    /// Number of vertices.
    pub fn n_vertices(&self) -> usize {
        self.parts.vertices.len()
    }
    /// Number of faces.
    pub fn n_faces(&self) -> usize {
        self.parts.faces.len()
    }
    /// Faces of zero area (counted at construction).
    pub fn degenerate_faces(&self) -> usize {
        self.degenerate_faces
    }

    /// Same connectivity and attributes, new positions (`#V × 3`), validated.
    pub fn with_vertices(&self, vertices: Vec<[f32; 3]>) -> Result<TriMesh> {
        if vertices.len() != self.n_vertices() {
            return Err(Error::Shape {
                what: "vertices".into(),
                expected: format!("{} rows", self.n_vertices()),
                got: format!("{} rows", vertices.len()),
            });
        }
        let mut parts = self.parts.clone();
        parts.vertices = vertices;
        TriMesh::from_parts(parts)
    }

    /// Axis-aligned bounding box `(min, max)`; `None` for a mesh without vertices.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let first = *self.parts.vertices.first()?;
        let (mut lo, mut hi) = (first, first);
        for v in &self.parts.vertices {
            for k in 0..3 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }
        Some((lo, hi))
    }

    /// Length of the bounding-box diagonal (0 for an empty mesh).
    pub fn diagonal(&self) -> f64 {
        self.bounds()
            .map(|(lo, hi)| (dv(hi) - dv(lo)).length())
            .unwrap_or(0.0)
    }

    /// Total surface area (f64 accumulation, fixed order).
    pub fn area(&self) -> f64 {
        self.parts
            .faces
            .iter()
            .map(|f| {
                let (a, b, c) = self.corners(f);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum()
    }

    /// Signed enclosed volume (divergence theorem). Positive for a closed mesh with
    /// outward (counter-clockwise) faces; meaningful only for closed meshes.
    pub fn signed_volume(&self) -> f64 {
        self.parts
            .faces
            .iter()
            .map(|f| {
                let (a, b, c) = self.corners(f);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    #[inline]
    fn corners(
        &self,
        f: &[u32; 3],
    ) -> (crate::math::DVec3, crate::math::DVec3, crate::math::DVec3) {
        let v = &self.parts.vertices;
        (
            dv(v[f[0] as usize]),
            dv(v[f[1] as usize]),
            dv(v[f[2] as usize]),
        )
    }

    /// The sub-mesh of the faces whose group is named `name` (vertices re-indexed,
    /// attributes and UVs carried). Errors list the groups there are.
    pub fn select_group(&self, name: &str) -> Result<TriMesh> {
        let gi = self
            .parts
            .group_names
            .iter()
            .position(|g| g == name)
            .ok_or_else(|| {
                Error::invalid(format!(
                    "no group named '{name}'; the mesh has: {}",
                    if self.parts.group_names.is_empty() {
                        "no groups".to_string()
                    } else {
                        self.parts.group_names.join(", ")
                    }
                ))
            })?;
        let groups = self.parts.face_groups.as_deref().unwrap_or(&[]);
        let keep: Vec<usize> = (0..self.n_faces())
            .filter(|&f| groups.get(f) == Some(&(gi as u32)))
            .collect();
        self.select_faces(&keep, Some(name))
    }

    /// The sub-mesh of the listed faces (in that order), unreferenced vertices and UVs
    /// dropped, attributes carried.
    pub fn select_faces(&self, keep: &[usize], group: Option<&str>) -> Result<TriMesh> {
        let p = &self.parts;
        let mut vmap = vec![u32::MAX; p.vertices.len()];
        let mut vorder = Vec::new();
        let mut faces = Vec::with_capacity(keep.len());
        for &f in keep {
            let tri = *p.faces.get(f).ok_or_else(|| Error::IndexOutOfRange {
                what: "face selection".into(),
                row: f,
                index: f as u64,
                len: p.faces.len(),
            })?;
            let mut nf = [0u32; 3];
            for k in 0..3 {
                let v = tri[k] as usize;
                if vmap[v] == u32::MAX {
                    vmap[v] = vorder.len() as u32;
                    vorder.push(v);
                }
                nf[k] = vmap[v];
            }
            faces.push(nf);
        }
        let (uvs, uv_faces) = match (&p.uvs, &p.uv_faces) {
            (Some(uvs), Some(uvf)) => {
                let mut tmap = vec![u32::MAX; uvs.len()];
                let mut new_uvs = Vec::new();
                let mut new_uvf = Vec::with_capacity(keep.len());
                for &f in keep {
                    let mut nf = [0u32; 3];
                    for k in 0..3 {
                        let t = uvf[f][k] as usize;
                        if tmap[t] == u32::MAX {
                            tmap[t] = new_uvs.len() as u32;
                            new_uvs.push(uvs[t]);
                        }
                        nf[k] = tmap[t];
                    }
                    new_uvf.push(nf);
                }
                (Some(new_uvs), Some(new_uvf))
            }
            _ => (None, None),
        };
        let attributes = p
            .attributes
            .iter()
            .map(|(k, a)| {
                let a = match a {
                    Attribute::F32 { cols, data } => Attribute::F32 {
                        cols: *cols,
                        data: vorder
                            .iter()
                            .flat_map(|&v| data[v * cols..(v + 1) * cols].iter().copied())
                            .collect(),
                    },
                    Attribute::U8 { cols, data } => Attribute::U8 {
                        cols: *cols,
                        data: vorder
                            .iter()
                            .flat_map(|&v| data[v * cols..(v + 1) * cols].iter().copied())
                            .collect(),
                    },
                };
                (k.clone(), a)
            })
            .collect();
        let (face_groups, group_names) = match group {
            Some(g) => (Some(vec![0; faces.len()]), vec![g.to_string()]),
            None => match &p.face_groups {
                Some(fg) => (
                    Some(keep.iter().map(|&f| fg[f]).collect()),
                    p.group_names.clone(),
                ),
                None => (None, Vec::new()),
            },
        };
        TriMesh::from_parts(TriMeshParts {
            vertices: vorder.iter().map(|&v| p.vertices[v]).collect(),
            faces,
            uvs,
            uv_faces,
            face_groups,
            group_names,
            attributes,
            material_library: p.material_library.clone(),
            material_name: p.material_name.clone(),
            texture: p.texture.clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> TriMesh {
        TriMesh::new(
            vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.]],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        )
        .unwrap()
    }

    #[test]
    fn volume_and_area_of_a_tetrahedron() {
        let m = tetra();
        assert!((m.signed_volume() - 1.0 / 6.0).abs() < 1e-12);
        let expect = 1.5 + 0.5 * 3f64.sqrt();
        assert!((m.area() - expect).abs() < 1e-6);
        assert_eq!(m.degenerate_faces(), 0);
    }

    #[test]
    fn bad_index_names_the_face() {
        let e = TriMesh::new(vec![[0.; 3]; 3], vec![[0, 1, 2], [0, 1, 7]]).unwrap_err();
        assert_eq!(
            e,
            Error::IndexOutOfRange {
                what: "faces".into(),
                row: 1,
                index: 7,
                len: 3
            }
        );
        assert!(e.to_string().contains("faces[1]"));
    }

    #[test]
    fn nan_names_the_vertex() {
        let e = TriMesh::new(vec![[0.; 3], [f32::NAN, 0., 0.]], vec![]).unwrap_err();
        assert_eq!(
            e,
            Error::NonFinite {
                what: "vertices".into(),
                row: 1
            }
        );
    }

    #[test]
    fn degenerate_faces_are_counted_not_fatal() {
        let m = TriMesh::new(vec![[0.; 3], [1., 0., 0.], [2., 0., 0.]], vec![[0, 1, 2]]).unwrap();
        assert_eq!(m.degenerate_faces(), 1);
    }

    #[test]
    fn select_faces_reindexes_and_keeps_uvs() {
        let mut p = tetra().into_parts();
        p.uvs = Some(vec![[0., 0.], [1., 0.], [0., 1.], [1., 1.]]);
        p.uv_faces = Some(p.faces.clone());
        let m = TriMesh::from_parts(p).unwrap();
        let s = m.select_faces(&[3], None).unwrap();
        assert_eq!(s.n_vertices(), 3);
        assert_eq!(s.faces(), &[[0, 1, 2]]);
        assert_eq!(s.vertices()[0], [1., 0., 0.]);
        assert_eq!(s.uvs().unwrap(), &[[1., 0.], [0., 1.], [1., 1.]]);
    }
}
