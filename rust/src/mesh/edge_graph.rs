//! Based on: the undirected edge graph of a triangle mesh (SPEC §1 meshes) — vertex
//! adjacency for surface distances, normal smoothing and boundary detection.

use rayon::prelude::*;

use crate::math::dv;

/// The undirected edge graph of a mesh (CSR, each vertex's neighbours ascending) and
/// its boundary vertices (those of an edge with one face, or of a non-manifold edge).
pub struct EdgeGraph {
    deg: Vec<u32>,
    adj: Vec<u32>,
    boundary: Vec<bool>,
    median_edge: f64,
}

impl EdgeGraph {
    /// Build from faces (#F×3) over `nv` vertices.
    pub fn new(nv: usize, faces: &[[u32; 3]]) -> Self {
        Self::build(nv, faces, None)
    }

    /// Build from faces over `vertices` (#V×3), also estimating the median edge
    /// length (from at most about 4k edges).
    pub fn with_median_edge(vertices: &[[f32; 3]], faces: &[[u32; 3]]) -> Self {
        Self::build(vertices.len(), faces, Some(vertices))
    }

    fn build(nv: usize, faces: &[[u32; 3]], vertices: Option<&[[f32; 3]]>) -> Self {
        let mut keys: Vec<u64> = faces
            .par_iter()
            .flat_map_iter(|f| {
                (0..3).map(move |k| {
                    let (a, b) = (f[k], f[(k + 1) % 3]);
                    ((a.min(b) as u64) << 32) | a.max(b) as u64
                })
            })
            .collect();
        keys.par_sort_unstable();
        // unique edges with their face counts
        let mut edges: Vec<(u32, u32)> = Vec::with_capacity(keys.len() / 2 + 1);
        let mut dist = vec![f64::INFINITY; nv];
        let mut i = 0;
        while i < keys.len() {
            let mut j = i + 1;
            while j < keys.len() && keys[j] == keys[i] {
                j += 1;
            }
            let (a, b) = ((keys[i] >> 32) as u32, keys[i] as u32);
            if a != b {
                edges.push((a, b));
                if j - i != 2 {
                    dist[a as usize] = 0.0;
                    dist[b as usize] = 0.0;
                }
            }
            i = j;
        }
        let boundary: Vec<bool> = dist.iter().map(|&d| d == 0.0).collect();
        let median_edge = match vertices {
            Some(vs) if !edges.is_empty() => {
                let mut l: Vec<f64> = edges
                    .iter()
                    .step_by((edges.len() / 4096).max(1))
                    .map(|&(a, b)| (dv(vs[a as usize]) - dv(vs[b as usize])).length())
                    .collect();
                l.sort_by(f64::total_cmp);
                l[l.len() / 2]
            }
            _ => 0.0,
        };
        // CSR adjacency
        let mut deg = vec![0u32; nv + 1];
        for &(a, b) in &edges {
            deg[a as usize + 1] += 1;
            deg[b as usize + 1] += 1;
        }
        for v in 0..nv {
            deg[v + 1] += deg[v];
        }
        let mut fill = deg.clone();
        let mut adj = vec![0u32; edges.len() * 2];
        for &(a, b) in &edges {
            adj[fill[a as usize] as usize] = b;
            fill[a as usize] += 1;
            adj[fill[b as usize] as usize] = a;
            fill[b as usize] += 1;
        }
        EdgeGraph {
            deg,
            adj,
            boundary,
            median_edge,
        }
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
