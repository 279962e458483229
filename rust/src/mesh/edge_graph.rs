//! Based on: the undirected edge graph of a triangle mesh (SPEC §1 meshes) — vertex
//! adjacency for surface distances, normal smoothing and boundary detection.

use rayon::prelude::*;

use super::VertexFaces;
use crate::math::dv;

/// The undirected edge graph of a mesh (CSR, each vertex's neighbours ascending) and
/// its boundary vertices (those of an edge with one face, or of a non-manifold edge).
pub struct EdgeGraph {
    deg: Vec<u32>,
    adj: Vec<u32>,
    boundary: Vec<bool>,
    median_edge: f64,
    non_manifold: bool,
}

impl EdgeGraph {
    /// Build from faces (#F×3) over `nv` vertices.
    pub fn new(nv: usize, faces: &[[u32; 3]]) -> Self {
        Self::build(nv, faces, &VertexFaces::new(nv, faces), None)
    }

    /// Build from faces over `vertices` (#V×3) and their vertex→corner table `vf`,
    /// also estimating the median edge length (from at most about 4k edges).
    pub fn with_median_edge(vertices: &[[f32; 3]], faces: &[[u32; 3]], vf: &VertexFaces) -> Self {
        Self::build(vertices.len(), faces, vf, Some(vertices))
    }

    fn build(
        nv: usize,
        faces: &[[u32; 3]],
        vf: &VertexFaces,
        vertices: Option<&[[f32; 3]]>,
    ) -> Self {
        // Per vertex, from its corners: the other two vertices of each incident face
        // (each undirected edge once per face that has it), sorted; a neighbour seen
        // other than twice marks a boundary or non-manifold edge. Parallel over chunks
        // of vertices, joined in order (no global sort).
        const CHUNK: usize = 4096;
        // per chunk: adjacency, degrees, boundary flags, whether an edge is non-manifold
        type Part = (Vec<u32>, Vec<u32>, Vec<bool>, bool);
        let parts: Vec<Part> = (0..nv.div_ceil(CHUNK))
            .into_par_iter()
            .map(|ci| {
                let (mut adj, mut deg, mut boundary) = (Vec::new(), Vec::new(), Vec::new());
                let mut non_manifold = false;
                let mut seen: Vec<u32> = Vec::new();
                for v in ci * CHUNK..((ci + 1) * CHUNK).min(nv) {
                    seen.clear();
                    for &c in vf.corners(v) {
                        let f = &faces[c as usize / 3];
                        let k = c as usize % 3;
                        for w in [f[(k + 1) % 3], f[(k + 2) % 3]] {
                            if w as usize != v {
                                seen.push(w);
                            }
                        }
                    }
                    seen.sort_unstable();
                    let (mut i, mut on_boundary, start) = (0, false, adj.len());
                    while i < seen.len() {
                        let run = seen[i..].iter().take_while(|&&w| w == seen[i]).count();
                        on_boundary |= run != 2;
                        non_manifold |= run > 2;
                        adj.push(seen[i]);
                        i += run;
                    }
                    deg.push((adj.len() - start) as u32);
                    boundary.push(on_boundary);
                }
                (adj, deg, boundary, non_manifold)
            })
            .collect();
        let mut offsets = Vec::with_capacity(nv + 1);
        offsets.push(0u32);
        let (mut adj, mut boundary) = (Vec::new(), Vec::with_capacity(nv));
        let mut non_manifold = false;
        for (a, d, b, nm) in parts {
            non_manifold |= nm;
            for n in d {
                offsets.push(offsets.last().expect("starts with 0") + n);
            }
            adj.extend_from_slice(&a);
            boundary.extend_from_slice(&b);
        }
        // (both ends of an edge see the same faces of it, so they agree on its count)
        let median_edge = match vertices {
            Some(vs) if !adj.is_empty() => {
                // the unique edges (a < b) in (a, b) order, about 4k of them sampled
                let edges = adj.len() / 2;
                let step = (edges / 4096).max(1);
                let mut l = Vec::with_capacity(edges / step + 1);
                let mut e = 0usize;
                for a in 0..nv {
                    for &b in &adj[offsets[a] as usize..offsets[a + 1] as usize] {
                        if b as usize > a {
                            if e % step == 0 {
                                l.push((dv(vs[a]) - dv(vs[b as usize])).length());
                            }
                            e += 1;
                        }
                    }
                }
                l.sort_by(f64::total_cmp);
                l[l.len() / 2]
            }
            _ => 0.0,
        };
        EdgeGraph {
            deg: offsets,
            adj,
            boundary,
            median_edge,
            non_manifold,
        }
    }

    /// Whether some edge has more than two faces.
    pub fn has_non_manifold_edges(&self) -> bool {
        self.non_manifold
    }

    /// The vertices sharing an edge with `v`, ascending.
    pub fn neighbours(&self, v: usize) -> &[u32] {
        &self.adj[self.deg[v] as usize..self.deg[v + 1] as usize]
    }

    /// Whether `v` lies on a boundary or non-manifold edge.
    pub fn is_boundary(&self, v: usize) -> bool {
        self.boundary[v]
    }

    /// The median edge length (0 when built without positions or without edges).
    pub fn median_edge(&self) -> f64 {
        self.median_edge
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    #[test]
    fn neighbours_and_boundaries_match_an_edge_count() {
        // a fan of 4 triangles around 0 (boundary rim), a fin: three faces on edge
        // (1, 2) (non-manifold), a degenerate face repeating a vertex, an isolated vertex
        let faces: Vec<[u32; 3]> = vec![
            [0, 1, 2],
            [0, 2, 3],
            [0, 3, 4],
            [0, 4, 1],
            [1, 2, 5],
            [6, 6, 7],
        ];
        let nv = 9;
        let mut count: BTreeMap<(u32, u32), usize> = BTreeMap::new();
        for f in &faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                if a != b {
                    *count.entry((a.min(b), a.max(b))).or_default() += 1;
                }
            }
        }
        let g = EdgeGraph::new(nv, &faces);
        for v in 0..nv as u32 {
            let want: Vec<u32> = count
                .keys()
                .filter_map(|&(a, b)| (a == v).then_some(b).or((b == v).then_some(a)))
                .collect::<std::collections::BTreeSet<_>>()
                .into_iter()
                .collect();
            assert_eq!(g.neighbours(v as usize), &want[..], "vertex {v}");
            let boundary = count
                .iter()
                .any(|(&(a, b), &n)| (a == v || b == v) && n != 2);
            assert_eq!(g.is_boundary(v as usize), boundary, "vertex {v}");
        }
        // 0 is interior (every spoke has two faces); 6–7 is counted twice by the
        // degenerate face, as two faces would
        assert!(!g.is_boundary(0) && !g.is_boundary(6) && g.is_boundary(5));
        assert!(g.neighbours(8).is_empty());
        let v: Vec<[f32; 3]> = (0..nv).map(|i| [i as f32, 0.0, 0.0]).collect();
        let m = EdgeGraph::with_median_edge(&v, &faces, &VertexFaces::new(nv, &faces));
        assert_eq!(m.median_edge(), 2.0);
    }
}
