//! Small holes of a mesh: boundary loops short enough to close over their own vertices.
//!
//! Based on: beyond the paper. A range scan or a sensor patch has dropouts (missing
//! samples, triangles dropped for a stretched edge) that leave holes a few samples
//! across inside good data. Fusion tapers a patch's weights to zero towards its
//! boundary edges (SPEC §3 step 2) so that seams between patches do not show; around
//! a dropout there is no seam, and the taper would only throw the good data around it
//! away (and leave the voxels over the hole unobserved). [`small_hole_fills`] lists
//! the triangles that close such holes, so the patch is treated as the surface it is.

use rayon::prelude::*;

use super::fill_holes::close_loop_without_new_vertices;
use super::topology::boundary_walks;
use super::{face_components, VertexFaces};
use crate::math::dv;

/// Loops of more boundary edges than this are never closed (without new vertices a
/// long loop's triangulation would be a poor surface).
pub const MAX_HOLE_EDGES: usize = 16;

/// The triangles that close the holes of `faces` (over `vertices`) whose boundary
/// loop has 3 to [`MAX_HOLE_EDGES`] distinct vertices and a perimeter of at most
/// `max_perimeter`, shorter than the longest loop of its piece (that one is the
/// piece's rim): each loop triangulated over its own vertices by the constrained
/// Delaunay triangulation of its projection (see [`super::fill_holes`]: the plane of
/// its vector area, else the circle by arc length), wound against the loop (so like
/// the faces around it), loops in the order of their least boundary edge
/// (deterministic). A loop whose triangulation would fold (two adjacent triangles
/// facing more than 90° apart, in the fill or across the loop) is left open, where a
/// fan from its first vertex folded over any non-convex or non-planar loop.
/// `vf` is the vertex→corner table of `faces`.
///
/// A boundary edge is a directed face edge `a → b` with no face edge `b → a`; an
/// edge used by several faces in one direction, or by more than two faces, is not
/// followed, so loops through non-manifold places are left open.
pub fn small_hole_fills(
    vertices: &[[f32; 3]],
    faces: &[[u32; 3]],
    vf: &VertexFaces,
    max_perimeter: f64,
) -> Vec<[u32; 3]> {
    if max_perimeter.is_nan() || max_perimeter <= 0.0 {
        return Vec::new();
    }
    let next = |c: u32| faces[c as usize / 3][(c as usize % 3 + 1) % 3];
    let edges = boundary_edges(faces, vf);
    // every closed boundary walk is a loop, kept (its vertices only when it could be
    // closed) with its perimeter and the face along its first edge
    let mut loops: Vec<(u32, f64, Option<Vec<u32>>)> = Vec::new();
    boundary_walks(&edges, |chain, closed, first| {
        let (start, to) = edges[first];
        let c = vf.corners(start as usize).iter().find(|&&c| next(c) == to);
        let (true, Some(&c)) = (closed, c) else {
            return; // an open walk (through a non-manifold place)
        };
        let n = chain.len();
        let perimeter: f64 = (0..n)
            .map(|i| {
                let (p, q) = (chain[i] as usize, chain[(i + 1) % n] as usize);
                (dv(vertices[q]) - dv(vertices[p])).length()
            })
            .sum();
        // short enough to close, and not pinched (no vertex twice)
        let simple = || {
            let mut sorted = chain.to_vec();
            sorted.sort_unstable();
            sorted.windows(2).all(|w| w[0] != w[1])
        };
        let keep = ((3..=MAX_HOLE_EDGES).contains(&n) && simple()).then(|| chain.to_vec());
        loops.push((c / 3, perimeter, keep)); // (face, …): its piece below
    });
    if !loops.iter().any(|l| l.2.is_some() && l.1 <= max_perimeter) {
        return Vec::new();
    }
    // the longest loop of each piece is its rim (a lone triangle's three edges, a
    // patch's outline): never closed
    let (_, piece) = face_components(vf.n_vertices(), faces);
    let loops: Vec<(u32, f64, Option<Vec<u32>>)> = loops
        .into_iter()
        .map(|(f, per, chain)| (piece[f as usize], per, chain))
        .collect();
    let mut rim = std::collections::HashMap::<u32, f64>::new();
    for &(p, per, _) in &loops {
        let r = rim.entry(p).or_insert(per);
        *r = r.max(per);
    }
    let mut fills = Vec::new();
    for (p, per, chain) in loops {
        let Some(chain) = chain else { continue };
        if per > max_perimeter || per >= rim[&p] {
            continue;
        }
        if let Some(t) = close_loop_without_new_vertices(vertices, faces, vf, &chain) {
            fills.extend(t);
        }
    }
    fills
}

/// The directed boundary edges `(a, b)` of `faces`, ascending: face edges `a → b`
/// with no face edge `b → a`, used by exactly one face in that direction (an edge of
/// several faces in one direction is not a boundary edge, so walks through
/// non-manifold places stop). `vf`: the vertex→corner table of `faces`.
pub(crate) fn boundary_edges(faces: &[[u32; 3]], vf: &VertexFaces) -> Vec<(u32, u32)> {
    let next = |c: u32| faces[c as usize / 3][(c as usize % 3 + 1) % 3];
    let prev = |c: u32| faces[c as usize / 3][(c as usize % 3 + 2) % 3];
    // directed boundary edges (a, b), ascending: per vertex a, the next vertices b of
    // its corners that follow a in exactly one face and precede it in none (a face
    // with the edge b → a has a corner at a whose previous vertex is b)
    (0..vf.n_vertices())
        .into_par_iter()
        .with_min_len(4096)
        .flat_map_iter(|a| {
            let cs = vf.corners(a);
            // the corners' next and previous vertices, once (on the stack: a vertex
            // has few corners)
            let k = cs.len();
            let (mut small, mut big) = ([0u32; 32], Vec::new());
            let buf: &mut [u32] = if k <= 16 {
                &mut small[..2 * k]
            } else {
                big.resize(2 * k, 0);
                &mut big
            };
            let (nexts, prevs) = buf.split_at_mut(k);
            for (i, &c) in cs.iter().enumerate() {
                nexts[i] = next(c);
                prevs[i] = prev(c);
            }
            let (nexts, prevs) = (&*nexts, &*prevs);
            if k > 16 {
                // many corners (a fan, or faces repeated thousands of times): count
                // over sorted copies, k log k instead of the k² scan below
                let (mut ns, mut ps) = (nexts.to_vec(), prevs.to_vec());
                ns.sort_unstable();
                ps.sort_unstable();
                let mut e = Vec::new();
                let mut i = 0;
                while i < k {
                    let b = ns[i];
                    let run = ns[i..].partition_point(|&x| x == b);
                    if run == 1 && b as usize != a && ps.binary_search(&b).is_err() {
                        e.push((a as u32, b));
                    }
                    i += run;
                }
                return e;
            }
            let mut e: Vec<(u32, u32)> = nexts
                .iter()
                .copied()
                .filter(|&b| {
                    b as usize != a
                        && nexts.iter().filter(|&&o| o == b).count() == 1
                        && !prevs.contains(&b)
                })
                .map(|b| (a as u32, b))
                .collect();
            e.sort_unstable();
            e
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Topology;

    /// An `n × n` vertex grid of unit spacing (two triangles per cell, counter-
    /// clockwise seen from +z), without the cells in `missing`.
    fn grid(n: u32, missing: &[(u32, u32)]) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let v = (0..n * n)
            .map(|i| [(i % n) as f32, (i / n) as f32, 0.0])
            .collect();
        let mut f = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                if missing.contains(&(i, j)) {
                    continue;
                }
                let a = j * n + i;
                f.push([a, a + 1, a + n + 1]);
                f.push([a, a + n + 1, a + n]);
            }
        }
        (v, f)
    }

    #[test]
    fn small_holes_close_consistently_and_the_rim_and_large_holes_stay_open() {
        // a one-cell hole (perimeter 4), a 2×2-cell hole (perimeter 8), the rim
        let missing = [(2, 2), (6, 6), (7, 6), (6, 7), (7, 7)];
        let (v, f) = grid(12, &missing);
        let vf = VertexFaces::new(v.len(), &f);
        let before = Topology::new(v.len(), &f);
        assert_eq!(before.boundary_loops.len(), 3);

        let fills = small_hole_fills(&v, &f, &vf, 5.0);
        assert_eq!(fills.len(), 2, "the one-cell hole: two triangles");
        let mut all = f.clone();
        all.extend(&fills);
        let after = Topology::new(v.len(), &all);
        assert_eq!(after.boundary_loops.len(), 2);
        assert_eq!(after.inconsistent_edges, 0);
        assert!(after.non_manifold_edges.is_empty());
        // the fills face the way their neighbours do (+z)
        for t in &fills {
            let p = t.map(|i| dv(v[i as usize]));
            assert!((p[1] - p[0]).cross(p[2] - p[0]).z > 0.0, "{t:?}");
        }

        // a larger bound closes the 2×2 hole too (8 edges → 6 triangles), never the rim
        let fills = small_hole_fills(&v, &f, &vf, 1e9);
        assert_eq!(fills.len(), 2 + 6);
        let mut all = f.clone();
        all.extend(&fills);
        let after = Topology::new(v.len(), &all);
        assert_eq!(after.boundary_loops.len(), 1, "the rim (44 edges) stays");
        assert_eq!(after.inconsistent_edges, 0);
        assert!(small_hole_fills(&v, &f, &vf, 0.0).is_empty());
    }

    #[test]
    fn a_pinched_loop_or_a_lone_triangle_is_left_alone() {
        // two holes sharing a corner vertex make one pinched boundary walk
        let (v, f) = grid(8, &[(2, 2), (3, 3)]);
        let vf = VertexFaces::new(v.len(), &f);
        let fills = small_hole_fills(&v, &f, &vf, 1e9);
        let mut all = f.clone();
        all.extend(&fills);
        let t = Topology::new(v.len(), &all);
        assert!(t.non_manifold_edges.is_empty());
        assert_eq!(t.inconsistent_edges, 0);
        // a single triangle's boundary is its own three edges: closing it would
        // make a two-sided sliver; so would closing the rim of a small piece
        let v = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let f = vec![[0, 1, 2]];
        let vf = VertexFaces::new(3, &f);
        assert!(small_hole_fills(&v, &f, &vf, 1e9).is_empty());
        let (v, f) = grid(3, &[]);
        let vf = VertexFaces::new(v.len(), &f);
        assert!(
            small_hole_fills(&v, &f, &vf, 1e9).is_empty(),
            "an 8-edge rim"
        );
    }

    #[test]
    fn non_convex_and_non_planar_dropouts_close_without_folding() {
        // U- and L-shaped dropouts (reflex corners: a fan from most of their vertices
        // folds over the notch), on a flat and on a curved patch
        let missing = [
            (2, 2),
            (3, 2),
            (4, 2),
            (2, 3),
            (4, 3),
            (8, 7),
            (9, 7),
            (8, 8),
        ];
        for bend in [0.0f32, 0.15] {
            let (mut v, f) = grid(13, &missing);
            for p in &mut v {
                p[2] = bend * ((p[0] - 6.0).powi(2) - (p[1] - 6.0).powi(2)) / 6.0;
            }
            let vf = VertexFaces::new(v.len(), &f);
            let fills = small_hole_fills(&v, &f, &vf, 1e9);
            assert_eq!(fills.len(), (12 - 2) + (8 - 2), "bend {bend}");
            let mut all = f.clone();
            all.extend(&fills);
            let t = Topology::new(v.len(), &all);
            assert_eq!(t.boundary_loops.len(), 1, "only the rim is left");
            assert_eq!(t.inconsistent_edges, 0);
            assert!(t.non_manifold_edges.is_empty());
            for tri in &fills {
                let p = tri.map(|i| dv(v[i as usize]));
                let n = (p[1] - p[0]).cross(p[2] - p[0]);
                assert!(n.z > 0.1 * n.length(), "bend {bend}: {tri:?} folds");
            }
        }
    }
}
