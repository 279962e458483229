//! Mesh topology: the vertex→corner table, undirected edges with their face counts,
//! boundary loops, non-manifold and inconsistently oriented edges, connected
//! components, Euler characteristic and watertightness.
//!
//! Edges are found by sorting the `3·#F` half-edges by `(min, max, corner)`, so the
//! result is the same for any thread count.

use rayon::prelude::*;

/// Vertex → face-corner table in compressed rows. Corner `c` is corner `c % 3` of
/// face `c / 3`; each vertex's corners are in ascending order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VertexFaces {
    offsets: Vec<u32>,
    corners: Vec<u32>,
}

impl VertexFaces {
    /// Build for `n_vertices` vertices from `faces` (indices must be in range).
    pub fn new(n_vertices: usize, faces: &[[u32; 3]]) -> Self {
        let mut offsets = vec![0u32; n_vertices + 1];
        for f in faces {
            for &v in f {
                offsets[v as usize + 1] += 1;
            }
        }
        for i in 0..n_vertices {
            offsets[i + 1] += offsets[i];
        }
        let mut fill = offsets.clone();
        let mut corners = vec![0u32; faces.len() * 3];
        for (fi, f) in faces.iter().enumerate() {
            for (k, &v) in f.iter().enumerate() {
                let slot = &mut fill[v as usize];
                corners[*slot as usize] = (fi * 3 + k) as u32;
                *slot += 1;
            }
        }
        VertexFaces { offsets, corners }
    }

    /// Corners of vertex `v`, ascending.
    #[inline]
    pub fn corners(&self, v: usize) -> &[u32] {
        &self.corners[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }

    /// Number of vertices the table covers.
    pub fn n_vertices(&self) -> usize {
        self.offsets.len() - 1
    }
}

/// Topological summary of a mesh.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Topology {
    /// vertices referenced by at least one face
    pub used_vertices: usize,
    /// vertices referenced by no face
    pub isolated_vertices: usize,
    /// distinct undirected edges
    pub edges: usize,
    /// edges with exactly one face
    pub boundary_edges: usize,
    /// edges with more than two faces: `(a, b)` with `a < b`
    pub non_manifold_edges: Vec<[u32; 2]>,
    /// two-face edges whose faces traverse them in the same direction
    pub inconsistent_edges: usize,
    /// closed chains of boundary edges, each in the direction its faces traverse it
    pub boundary_loops: Vec<Vec<u32>>,
    /// connected components of the faces (sharing a vertex connects)
    pub components: usize,
    /// per-face component id (components numbered by their first face)
    pub face_component: Vec<u32>,
    /// `V − E + F` over used vertices
    pub euler_characteristic: i64,
}

/// Connected pieces of `faces` (#F×3) over `n_vertices` (faces sharing a vertex
/// connect): `(count, per-face piece id)`, pieces numbered by their first face.
pub fn face_components(n_vertices: usize, faces: &[[u32; 3]]) -> (usize, Vec<u32>) {
    // union-find over vertices
    let mut parent: Vec<u32> = (0..n_vertices as u32).collect();
    fn root(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    for f in faces {
        for &v in &f[1..] {
            // (the root of f[0] again: the previous union may have moved it)
            let r0 = root(&mut parent, f[0]);
            let r = root(&mut parent, v);
            if r != r0 {
                let (a, b) = (r0.min(r), r0.max(r));
                parent[b as usize] = a;
            }
        }
    }
    let mut comp_of_root = vec![u32::MAX; n_vertices];
    let mut count = 0;
    let ids = faces
        .iter()
        .map(|f| {
            let r = root(&mut parent, f[0]) as usize;
            if comp_of_root[r] == u32::MAX {
                comp_of_root[r] = count as u32;
                count += 1;
            }
            comp_of_root[r]
        })
        .collect();
    (count, ids)
}

/// Walk directed boundary edges `(from, to)`, sorted, into chains: from each unused
/// edge follow from → to, taking the least unused outgoing edge at a vertex with
/// several (deterministic), until the walk returns to its start (closed) or meets a
/// vertex with no unused outgoing edge (open, through a non-manifold place). Calls
/// `f(chain, closed, first edge index)` for each walk, in the order of its first edge.
pub(crate) fn boundary_walks(edges: &[(u32, u32)], mut f: impl FnMut(&[u32], bool, usize)) {
    let mut used = vec![false; edges.len()];
    let find = |v: u32, used: &[bool]| -> Option<usize> {
        let start = edges.partition_point(|e| e.0 < v);
        (start..edges.len())
            .take_while(|&k| edges[k].0 == v)
            .find(|&k| !used[k])
    };
    let mut chain = Vec::new();
    for s in 0..edges.len() {
        if used[s] {
            continue;
        }
        used[s] = true;
        let start = edges[s].0;
        chain.clear();
        chain.push(start);
        let mut cur = edges[s].1;
        let mut closed = true;
        while cur != start {
            chain.push(cur);
            match find(cur, &used) {
                Some(k) => {
                    used[k] = true;
                    cur = edges[k].1;
                }
                None => {
                    closed = false;
                    break;
                }
            }
        }
        f(&chain, closed, s);
    }
}

impl Topology {
    /// Analyse `faces` over `n_vertices` vertices (indices must be in range).
    pub fn new(n_vertices: usize, faces: &[[u32; 3]]) -> Self {
        // half-edges: key = (min << 32 | max), value = corner id; direction from the key
        let mut he: Vec<(u64, u32)> = faces
            .par_iter()
            .enumerate()
            .flat_map_iter(|(fi, f)| {
                (0..3).map(move |k| {
                    let (a, b) = (f[k], f[(k + 1) % 3]);
                    let key = ((a.min(b) as u64) << 32) | a.max(b) as u64;
                    (key, (fi * 3 + k) as u32)
                })
            })
            .collect();
        he.par_sort_unstable();

        let mut t = Topology::default();
        let mut boundary: Vec<(u32, u32)> = Vec::new(); // directed (from, to)
        let mut i = 0;
        while i < he.len() {
            let mut j = i + 1;
            while j < he.len() && he[j].0 == he[i].0 {
                j += 1;
            }
            t.edges += 1;
            let (lo, hi) = ((he[i].0 >> 32) as u32, (he[i].0 & 0xffff_ffff) as u32);
            let dir = |c: u32| {
                let f = faces[(c / 3) as usize];
                f[(c % 3) as usize] == lo
            };
            match j - i {
                1 => {
                    t.boundary_edges += 1;
                    if dir(he[i].1) {
                        boundary.push((lo, hi));
                    } else {
                        boundary.push((hi, lo));
                    }
                }
                2 => {
                    if dir(he[i].1) == dir(he[i + 1].1) {
                        t.inconsistent_edges += 1;
                    }
                }
                _ => t.non_manifold_edges.push([lo, hi]),
            }
            i = j;
        }

        boundary.sort_unstable();
        boundary_walks(&boundary, |chain, _, _| {
            t.boundary_loops.push(chain.to_vec())
        });

        let mut usedv = vec![false; n_vertices];
        for f in faces {
            for &v in f {
                usedv[v as usize] = true;
            }
        }
        (t.components, t.face_component) = face_components(n_vertices, faces);
        t.used_vertices = usedv.iter().filter(|&&u| u).count();
        t.isolated_vertices = n_vertices - t.used_vertices;
        t.euler_characteristic = t.used_vertices as i64 - t.edges as i64 + faces.len() as i64;
        t
    }

    /// Closed two-manifold: at least one face, no boundary and no non-manifold edge.
    pub fn is_watertight(&self) -> bool {
        !self.face_component.is_empty()
            && self.boundary_edges == 0
            && self.non_manifold_edges.is_empty()
    }

    /// Every two-face edge is traversed in opposite directions by its faces.
    pub fn is_consistently_oriented(&self) -> bool {
        self.inconsistent_edges == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TETRA: [[u32; 3]; 4] = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];

    #[test]
    fn tetrahedron_is_a_closed_sphere() {
        let t = Topology::new(4, &TETRA);
        assert!(t.is_watertight() && t.is_consistently_oriented());
        assert_eq!((t.edges, t.components, t.euler_characteristic), (6, 1, 2));
        assert!(t.boundary_loops.is_empty());
    }

    #[test]
    fn open_tetrahedron_has_one_boundary_loop() {
        let t = Topology::new(4, &TETRA[..3]);
        assert_eq!(t.boundary_edges, 3);
        assert_eq!(t.boundary_loops.len(), 1);
        assert_eq!(t.boundary_loops[0].len(), 3);
        assert!(!t.is_watertight());
        assert_eq!(t.euler_characteristic, 1);
    }

    #[test]
    fn three_faces_on_one_edge_are_non_manifold() {
        let t = Topology::new(5, &[[0, 1, 2], [1, 0, 3], [0, 1, 4]]);
        assert_eq!(t.non_manifold_edges, vec![[0, 1]]);
    }

    #[test]
    fn a_face_joining_three_pieces_makes_one() {
        // the union of 2 with 1 moves 2's root; joining 0 must not cut 1 off again
        let t = Topology::new(5, &[[2, 1, 0], [1, 3, 4]]);
        assert_eq!(t.components, 1);
        assert_eq!(t.face_component, vec![0, 0]);
    }

    #[test]
    fn flipped_face_is_inconsistent_and_components_count() {
        let mut f = TETRA.to_vec();
        f[3] = [1, 3, 2];
        f.push([4, 5, 6]);
        let t = Topology::new(8, &f);
        assert_eq!(t.inconsistent_edges, 3);
        assert_eq!(t.components, 2);
        assert_eq!(t.isolated_vertices, 1);
    }

    #[test]
    fn vertex_faces_lists_corners_in_order() {
        let vf = VertexFaces::new(4, &TETRA);
        assert_eq!(vf.corners(0), &[0, 3, 6]);
        assert_eq!(vf.corners(3), &[5, 7, 11]);
    }
}
