//! Sparse Marching Cubes over the fused grid: the zero level of `d` as a welded,
//! outward-oriented triangle mesh.
//!
//! Based on: SPEC §3 step 4; Lorensen & Cline 1987 with the consistent face rule of
//! [`super::mc_tables`].
//!
//! A cube is the 2×2×2 voxels with its lowest corner at a voxel; it emits triangles
//! only when all eight corners are observed (weight > `min_weight`), so unmeasured
//! regions stay open. An edge vertex is owned by the lower voxel of its grid edge and
//! numbered by (block in key order, voxel, axis), so vertices on shared cube edges
//! are welded and the numbering is independent of thread count. Both passes run in
//! parallel over blocks; unused edge vertices (on edges no emitting cube touches) are
//! removed at the end.

use rayon::prelude::*;

use super::mc_tables::{cases, edge_corner_axis};
use super::sparse_grid::{block_key, key_block, local_index, Block, SparseGrid, Voxel, BLOCK};

const CENTRE_TAG: u32 = 0x8000_0000;

/// Polygonise the zero level of `grid` (voxel size `h`); vertices `#V × 3`, faces
/// `#F × 3` counter-clockwise seen from `d > 0`.
pub fn marching_cubes(
    grid: &SparseGrid,
    h: f64,
    min_weight: f32,
) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    marching_cubes_with(grid, &[], h, min_weight)
}

/// [`marching_cubes`] with some blocks replaced: `patched` holds `(block index, its
/// contents)` to read instead of the grid's (the grid itself is not changed).
pub fn marching_cubes_with(
    grid: &SparseGrid,
    patched: &[(u32, Box<Block>)],
    h: f64,
    min_weight: f32,
) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let keys = grid.keys();
    let mut blocks: Vec<&Block> = grid.blocks().iter().map(|b| &**b).collect();
    for (b, block) in patched {
        blocks[*b as usize] = block;
    }
    let blocks = &blocks;
    let mut order: Vec<u32> = (0..keys.len() as u32).collect();
    order.sort_unstable_by_key(|&b| keys[b as usize]);
    // neighbours (ox + 2 oy + 4 oz) of every block
    let nbs: Vec<[u32; 8]> = (0..keys.len())
        .into_par_iter()
        .map(|b| {
            let c = key_block(keys[b]);
            let mut out = [u32::MAX; 8];
            for (o, slot) in out.iter_mut().enumerate() {
                let k = block_key([
                    c[0] + (o & 1) as i64,
                    c[1] + ((o >> 1) & 1) as i64,
                    c[2] + ((o >> 2) & 1) as i64,
                ]);
                *slot = grid.find(k).unwrap_or(u32::MAX);
            }
            out
        })
        .collect();
    let observed = |v: &Voxel| v.w > min_weight;
    // the voxel at local coordinates (possibly 8 = in the +1 neighbour) of block b
    let at = |b: usize, x: i64, y: i64, z: i64| -> Option<&Voxel> {
        let o = (x >> 3) + 2 * (y >> 3) + 4 * (z >> 3);
        let nb = nbs[b][o as usize];
        if nb == u32::MAX {
            return None;
        }
        Some(&blocks[nb as usize][local_index(x & 7, y & 7, z & 7)])
    };

    // pass 1: edge vertices owned by each block
    type EdgeList = (Vec<u16>, Vec<[f32; 3]>);
    let edges: Vec<EdgeList> = order
        .par_iter()
        .map(|&b| {
            let b = b as usize;
            let base = key_block(keys[b]).map(|c| c * BLOCK);
            let mut ids = Vec::new();
            let mut pos = Vec::new();
            for z in 0..BLOCK {
                for y in 0..BLOCK {
                    for x in 0..BLOCK {
                        let li = local_index(x, y, z);
                        let v0 = &blocks[b][li];
                        if !observed(v0) {
                            continue;
                        }
                        for axis in 0..3 {
                            let d = [(axis == 0) as i64, (axis == 1) as i64, (axis == 2) as i64];
                            let Some(v1) = at(b, x + d[0], y + d[1], z + d[2]) else {
                                continue;
                            };
                            if !observed(v1) || (v0.d < 0.0) == (v1.d < 0.0) {
                                continue;
                            }
                            let t = (v0.d as f64 / (v0.d as f64 - v1.d as f64)).clamp(0.0, 1.0);
                            let mut p = [
                                (base[0] + x) as f64 * h,
                                (base[1] + y) as f64 * h,
                                (base[2] + z) as f64 * h,
                            ];
                            p[axis] += t * h;
                            ids.push((li * 3 + axis) as u16);
                            pos.push([p[0] as f32, p[1] as f32, p[2] as f32]);
                        }
                    }
                }
            }
            (ids, pos)
        })
        .collect();
    let mut rank = vec![0u32; keys.len()]; // block index -> position in `order`
    for (r, &b) in order.iter().enumerate() {
        rank[b as usize] = r as u32;
    }
    let mut edge_base = Vec::with_capacity(order.len() + 1);
    let mut n = 0u32;
    for e in &edges {
        edge_base.push(n);
        n += e.0.len() as u32;
    }
    let n_edge_vertices = n;

    // pass 2: cubes → triangles (edge vertices by global index, centres tagged)
    type Tris = (Vec<[u32; 3]>, Vec<[f32; 3]>);
    let table = cases();
    let tris: Vec<Tris> = order
        .par_iter()
        .map(|&b| {
            let b = b as usize;
            let mut out = Vec::new();
            let mut centres: Vec<[f32; 3]> = Vec::new();
            for z in 0..BLOCK {
                for y in 0..BLOCK {
                    for x in 0..BLOCK {
                        let mut mask = 0usize;
                        let mut full = true;
                        for c in 0..8i64 {
                            match at(b, x + (c & 1), y + ((c >> 1) & 1), z + ((c >> 2) & 1)) {
                                Some(v) if observed(v) => {
                                    if v.d < 0.0 {
                                        mask |= 1 << c;
                                    }
                                }
                                _ => {
                                    full = false;
                                    break;
                                }
                            }
                        }
                        if !full || mask == 0 || mask == 255 {
                            continue;
                        }
                        let case = &table[mask];
                        let vertex = |e: u8| -> (u32, [f32; 3]) {
                            let (c, axis) = edge_corner_axis(e);
                            let (cx, cy, cz) = (
                                x + (c & 1) as i64,
                                y + ((c >> 1) & 1) as i64,
                                z + ((c >> 2) & 1) as i64,
                            );
                            let o = (cx >> 3) + 2 * (cy >> 3) + 4 * (cz >> 3);
                            let owner = nbs[b][o as usize] as usize;
                            let id =
                                (local_index(cx & 7, cy & 7, cz & 7) * 3 + axis as usize) as u16;
                            let list = &edges[rank[owner] as usize];
                            let k = list.0.binary_search(&id).expect("edge vertex exists");
                            (edge_base[rank[owner] as usize] + k as u32, list.1[k])
                        };
                        let first_centre = centres.len() as u32;
                        for lp in &case.centres {
                            let mut s = [0.0f64; 3];
                            for &e in lp {
                                let p = vertex(e).1;
                                for k in 0..3 {
                                    s[k] += p[k] as f64;
                                }
                            }
                            let m = lp.len() as f64;
                            centres.push([(s[0] / m) as f32, (s[1] / m) as f32, (s[2] / m) as f32]);
                        }
                        for t in &case.triangles {
                            out.push(t.map(|r| {
                                if r < 12 {
                                    vertex(r).0
                                } else {
                                    CENTRE_TAG | (first_centre + (r - 12) as u32)
                                }
                            }));
                        }
                    }
                }
            }
            (out, centres)
        })
        .collect();

    // assemble: edge vertices, then centres block by block
    let mut vertices: Vec<[f32; 3]> = Vec::with_capacity(n_edge_vertices as usize);
    for e in &edges {
        vertices.extend_from_slice(&e.1);
    }
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(tris.iter().map(|t| t.0.len()).sum());
    for (tri, cen) in &tris {
        let base = vertices.len() as u32;
        vertices.extend_from_slice(cen);
        faces.extend(tri.iter().map(|t| {
            t.map(|i| {
                if i & CENTRE_TAG != 0 {
                    base + (i & !CENTRE_TAG)
                } else {
                    i
                }
            })
        }));
    }
    // drop edge vertices no emitted cube uses
    let mut used = vec![u32::MAX; vertices.len()];
    for f in &faces {
        for &i in f {
            used[i as usize] = 0;
        }
    }
    let mut m = 0u32;
    let mut kept = Vec::with_capacity(vertices.len());
    for (i, u) in used.iter_mut().enumerate() {
        if *u == 0 {
            *u = m;
            m += 1;
            kept.push(vertices[i]);
        }
    }
    faces
        .par_iter_mut()
        .for_each(|f| *f = f.map(|i| used[i as usize]));
    (kept, faces)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fusion::sparse_grid::Voxel;
    use crate::mesh::{Topology, TriMesh};

    /// Write an analytic signed distance into every voxel of a box of blocks.
    fn grid_from_sdf(h: f64, lo: i64, hi: i64, mut sdf: impl FnMut([f64; 3]) -> f64) -> SparseGrid {
        let mut g = SparseGrid::new();
        for bz in lo..hi {
            for by in lo..hi {
                for bx in lo..hi {
                    let b = g.get_or_insert(block_key([bx, by, bz])) as usize;
                    for z in 0..BLOCK {
                        for y in 0..BLOCK {
                            for x in 0..BLOCK {
                                let p = [
                                    (bx * BLOCK + x) as f64 * h,
                                    (by * BLOCK + y) as f64 * h,
                                    (bz * BLOCK + z) as f64 * h,
                                ];
                                g.blocks_mut()[b][local_index(x, y, z)] = Voxel {
                                    d: sdf(p) as f32,
                                    w: 1.0,
                                    n: [0, 0],
                                };
                            }
                        }
                    }
                }
            }
        }
        g
    }

    #[test]
    fn sphere_sdf_gives_a_closed_outward_mesh() {
        let h = 0.1;
        let g = grid_from_sdf(h, -2, 2, |p| {
            (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.05
        });
        let (v, f) = marching_cubes(&g, h, 0.0);
        let t = Topology::new(v.len(), &f);
        assert!(t.is_watertight() && t.is_consistently_oriented(), "{t:?}");
        assert_eq!(t.components, 1);
        assert_eq!(t.isolated_vertices, 0);
        let m = TriMesh::new(v.clone(), f).unwrap();
        let vol = m.signed_volume();
        let want = 4.0 / 3.0 * std::f64::consts::PI * 1.05f64.powi(3);
        assert!((vol - want).abs() < 0.02 * want, "{vol} vs {want}");
        for p in v {
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() as f64;
            assert!((r - 1.05).abs() < 0.01, "{r}");
        }
    }

    #[test]
    fn unobserved_voxels_leave_the_surface_open_and_random_fields_stay_manifold() {
        let h = 0.1;
        let mut g = grid_from_sdf(h, -2, 2, |p| {
            (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.05
        });
        // unobserve the cap z > 0.6
        for (k, b) in g.keys().to_vec().iter().zip(0..) {
            let c = key_block(*k);
            for z in 0..BLOCK {
                if (c[2] * BLOCK + z) as f64 * h > 0.6 {
                    for y in 0..BLOCK {
                        for x in 0..BLOCK {
                            g.blocks_mut()[b][local_index(x, y, z)].w = 0.0;
                        }
                    }
                }
            }
        }
        let (v, f) = marching_cubes(&g, h, 0.0);
        let t = Topology::new(v.len(), &f);
        assert_eq!(t.boundary_loops.len(), 1);
        assert!(t.non_manifold_edges.is_empty() && t.is_consistently_oriented());
        assert!(v.iter().all(|p| p[2] <= 0.61));

        // noise: every ambiguous configuration appears; the result is still a
        // manifold, consistently oriented surface
        let mut s = 12345u64;
        let g = grid_from_sdf(h, -1, 1, |_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) as f64 / (1u64 << 31) as f64) - 0.5
        });
        let (v, f) = marching_cubes(&g, h, 0.0);
        let t = Topology::new(v.len(), &f);
        assert!(f.len() > 1000);
        assert!(
            t.non_manifold_edges.is_empty(),
            "{:?}",
            t.non_manifold_edges.len()
        );
        assert!(t.is_consistently_oriented());
    }
}
