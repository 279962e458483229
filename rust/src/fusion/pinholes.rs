//! Pinholes: small clusters of unobserved voxels enclosed by observed ones, filled
//! before polygonising.
//!
//! Based on: beyond the paper (SPEC §3 step 4 polygonises only fully observed cubes).
//! With noise of about a voxel and patches sampled finer than the voxels, the normal
//! volumes of a rough patch need not cover every voxel next to its surface: a line
//! along the (smoothed) normal through a voxel centre can miss the noisy triangles
//! within `|d| ≤ d_max`. Where that happens for every patch that saw the place, a few
//! voxels stay unobserved inside an observed region, and the cubes around them leave
//! a hole of a voxel's size in the fused mesh.
//!
//! A *pinhole* is a face-connected cluster of at most [`MAX_PINHOLE`] unobserved
//! voxels whose face neighbours are all stored and observed (an enclosed gap, not the
//! open space at the rim of what the scans saw, which reaches far or into unstored
//! blocks). Each of its voxels takes the weight-averaged `d` and normal, and the mean
//! weight, of its observed face neighbours (every voxel of so small a cluster has one),
//! so it counts as observed. Whether a voxel is filled depends only on the grid, not on
//! the order of the search, and the fills are listed in a fixed order.

use rayon::prelude::*;

use super::sparse_grid::{
    block_key, decode_normal, encode_normal, key_block, local_index, Block, SparseGrid, Voxel,
    BLOCK,
};
use crate::math::DVec3;

/// The largest cluster of unobserved voxels filled (so small that every voxel of it
/// has an observed face neighbour).
pub const MAX_PINHOLE: usize = 6;

const FACES: [[i64; 3]; 6] = [
    [-1, 0, 0],
    [1, 0, 0],
    [0, -1, 0],
    [0, 1, 0],
    [0, 0, -1],
    [0, 0, 1],
];

/// The pinholes of `grid` (see the module docs) for the observation threshold
/// `min_weight`: `(block index, local voxel index, filled state)`, in block order,
/// then by cluster, then by voxel coordinates (deterministic).
pub fn pinholes(grid: &SparseGrid, min_weight: f32) -> Vec<(u32, u16, Voxel)> {
    let keys = grid.keys();
    let blocks = grid.blocks();
    let observed = |v: &Voxel| v.w > min_weight;
    let found: Vec<Vec<(u32, u16, Voxel)>> = (0..blocks.len())
        .into_par_iter()
        .map(|b| {
            let block = &blocks[b];
            let kb = key_block(keys[b]);
            let base = kb.map(|c| c * BLOCK);
            let mut out = Vec::new();
            // the blocks below this one along x, y and z (for the seed test)
            let below: [Option<u32>; 3] = std::array::from_fn(|a| {
                let mut nb = kb;
                nb[a] -= 1;
                grid.find(block_key(nb))
            });
            // any stored voxel: this block's directly, others through the index
            let at = |c: [i64; 3]| -> Option<&Voxel> {
                let l = [c[0] - base[0], c[1] - base[1], c[2] - base[2]];
                if l.iter().all(|&q| (0..BLOCK).contains(&q)) {
                    Some(&block[local_index(l[0], l[1], l[2])])
                } else {
                    grid.voxel(c)
                }
            };
            for z in 0..BLOCK {
                for y in 0..BLOCK {
                    for x in 0..BLOCK {
                        let li = local_index(x, y, z);
                        if observed(&block[li]) {
                            continue;
                        }
                        // a cluster is searched from its least voxel (coordinates
                        // ordered z, y, x), whose −x, −y and −z neighbours are outside
                        // it: for an enclosed cluster, observed
                        let c = [base[0] + x, base[1] + y, base[2] + z];
                        let l = [x, y, z];
                        let seed = (0..3).all(|a| {
                            let mut m = l;
                            let v = if m[a] > 0 {
                                m[a] -= 1;
                                Some(&block[local_index(m[0], m[1], m[2])])
                            } else {
                                m[a] = BLOCK - 1;
                                below[a]
                                    .map(|nb| &blocks[nb as usize][local_index(m[0], m[1], m[2])])
                            };
                            v.is_some_and(observed)
                        });
                        if !seed {
                            continue;
                        }
                        if let Some(cluster) = enclosed_cluster(c, &at, &observed) {
                            for v in cluster {
                                let bi = grid
                                    .find(block_key(v.map(|q| q >> 3)))
                                    .expect("cluster voxels are stored");
                                let state = fill(v, &at, &observed);
                                out.push((
                                    bi,
                                    local_index(v[0] & 7, v[1] & 7, v[2] & 7) as u16,
                                    state,
                                ));
                            }
                        }
                    }
                }
            }
            out
        })
        .collect();
    found.into_iter().flatten().collect()
}

/// Copies of the blocks of `grid` that have pinholes, with them filled: `(block index,
/// contents)` ascending by block index (for [`super::marching_cubes::marching_cubes_with`];
/// the grid itself is not changed).
pub fn filled_blocks(grid: &SparseGrid, min_weight: f32) -> Vec<(u32, Box<Block>)> {
    let mut holes = pinholes(grid, min_weight);
    holes.sort_by_key(|e| e.0);
    let mut patched: Vec<(u32, Box<Block>)> = Vec::new();
    for (b, li, v) in holes {
        if patched.last().is_none_or(|p| p.0 != b) {
            patched.push((b, grid.blocks()[b as usize].clone()));
        }
        patched.last_mut().expect("pushed above").1[li as usize] = v;
    }
    patched
}

/// The face-connected cluster of unobserved voxels around `start`, sorted by (z, y, x),
/// when it has at most [`MAX_PINHOLE`] voxels, all stored, `start` is its least voxel,
/// and every face neighbour outside it is stored and observed; else `None`.
/// (Breadth-first, in a fixed-size buffer: no allocation per search.)
fn enclosed_cluster<'a>(
    start: [i64; 3],
    at: &impl Fn([i64; 3]) -> Option<&'a Voxel>,
    observed: &impl Fn(&Voxel) -> bool,
) -> Option<Vec<[i64; 3]>> {
    let order = |c: &[i64; 3]| (c[2], c[1], c[0]);
    let mut cluster = [[0i64; 3]; MAX_PINHOLE];
    cluster[0] = start;
    let (mut n, mut i) = (1, 0);
    while i < n {
        let c = cluster[i];
        i += 1;
        for o in FACES {
            let q = [c[0] + o[0], c[1] + o[1], c[2] + o[2]];
            match at(q) {
                None => return None, // unstored: open space
                Some(v) if observed(v) => {}
                Some(_) => {
                    if !cluster[..n].contains(&q) {
                        if n == MAX_PINHOLE || order(&q) < order(&start) {
                            return None;
                        }
                        cluster[n] = q;
                        n += 1;
                    }
                }
            }
        }
    }
    let mut out = cluster[..n].to_vec();
    out.sort_by_key(order);
    Some(out)
}

/// The state given to pinhole voxel `c` from its observed face neighbours.
fn fill<'a>(
    c: [i64; 3],
    at: &impl Fn([i64; 3]) -> Option<&'a Voxel>,
    observed: &impl Fn(&Voxel) -> bool,
) -> Voxel {
    let (mut sw, mut sd, mut sn, mut k) = (0.0f64, 0.0f64, DVec3::ZERO, 0);
    for o in FACES {
        if let Some(v) = at([c[0] + o[0], c[1] + o[1], c[2] + o[2]]).filter(|v| observed(v)) {
            let w = v.w as f64;
            sw += w;
            sd += v.d as f64 * w;
            sn += decode_normal(v.n) * w;
            k += 1;
        }
    }
    Voxel {
        d: (sd / sw) as f32,
        w: (sw / k as f64) as f32,
        n: encode_normal(sn),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fusion::sparse_grid::block_key;

    /// One stored, observed block with `d = z − 3.5` (a plane), minus `holes`.
    fn plane_block(holes: &[[i64; 3]]) -> (SparseGrid, usize) {
        let mut grid = SparseGrid::new();
        let b = grid.get_or_insert(block_key([0, 0, 0])) as usize;
        for z in 0..BLOCK {
            for y in 0..BLOCK {
                for x in 0..BLOCK {
                    grid.blocks_mut()[b][local_index(x, y, z)] = Voxel {
                        d: z as f32 - 3.5,
                        w: 2.0,
                        n: encode_normal(DVec3::Z),
                    };
                }
            }
        }
        for c in holes {
            grid.blocks_mut()[b][local_index(c[0], c[1], c[2])] = Voxel::default();
        }
        (grid, b)
    }

    #[test]
    fn only_small_enclosed_clusters_of_unobserved_voxels_are_filled() {
        // a lone voxel and a bent cluster of three inside; a voxel on the block's face
        // towards unstored space; a row of seven (too many)
        let lone = [3, 4, 3];
        let bent = [[5, 1, 2], [6, 1, 2], [6, 1, 3]];
        let rim = [0, 6, 3];
        let row: Vec<[i64; 3]> = (1..8).map(|x| [x, 6, 5]).collect();
        let mut holes = vec![lone, rim];
        holes.extend_from_slice(&bent);
        holes.extend_from_slice(&row);
        let (grid, b) = plane_block(&holes);
        let found = pinholes(&grid, 0.0);
        let got: Vec<usize> = found.iter().map(|h| h.1 as usize).collect();
        let mut want: Vec<usize> = bent.iter().map(|c| local_index(c[0], c[1], c[2])).collect();
        want.push(local_index(lone[0], lone[1], lone[2]));
        assert_eq!(
            got, want,
            "clusters in order of their least voxel, voxels by (z, y, x)"
        );
        assert!(found.iter().all(|h| h.0 as usize == b));
        // the lone voxel: the weighted mean of its six neighbours, d = -0.5 as the plane
        let v = found[3].2;
        assert!((v.d - (-0.5)).abs() < 1e-6 && v.w == 2.0);
        assert!((decode_normal(v.n) - DVec3::Z).length() < 1e-4);
        // a cluster voxel takes its own observed neighbours: [6, 1, 3] has its −z
        // neighbour in the cluster; four at z = 3 (d = −0.5) and one at z = 4 (0.5)
        let v = found[2].2;
        let want_d = (4.0 * -0.5 + 0.5) / 5.0;
        assert!((v.d - want_d).abs() < 1e-6, "{}", v.d);
        // a higher threshold that the neighbours miss: nothing is enclosed
        assert!(pinholes(&grid, 2.0).is_empty());
    }

    #[test]
    fn a_cluster_of_the_largest_size_is_filled_and_one_more_is_not() {
        let row = |n: i64| -> Vec<[i64; 3]> { (1..=n).map(|x| [x, 3, 3]).collect() };
        let (grid, _) = plane_block(&row(MAX_PINHOLE as i64));
        assert_eq!(pinholes(&grid, 0.0).len(), MAX_PINHOLE);
        let (grid, _) = plane_block(&row(MAX_PINHOLE as i64 + 1));
        assert!(pinholes(&grid, 0.0).is_empty());
    }
}
