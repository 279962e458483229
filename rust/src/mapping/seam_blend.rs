//! Based on: SPEC §5 (branching joints: "the whole body animates without tears") and
//! §7 (the deformation must be continuous) — beyond the paper: blending across the
//! seams of the point-to-line attachment that no joint plane makes seamless.
//!
//! A mesh edge whose two vertices are attached to segments that meet at a joint (one's
//! child joint is the other's parent joint) crosses a joint plane, and the deformation
//! is seamless across it (SPEC §7). An edge between segments that share no joint — the
//! flank of the chest against the upper arm, the inner thighs of the two legs, two face
//! bones of one hub — is a *seam*: each side follows its own bone and the edge tears.
//! Around seams the vertex blends the positions of the segments nearby on the surface:
//!
//! * `g_c(v)`: surface distance (Dijkstra along mesh edges, rest lengths) from `v` to
//!   the nearest seam vertex; `R(v)` the blend radius given by the caller (the
//!   distance from `v` to the nearest bone times a constant: about the limb's thickness, a
//!   continuous function of the position, so both sides of a seam agree on it);
//! * in the zone `g_c < R`, with `z = 1 − g_c/R`: weight 1 for the vertex's own segment
//!   and `z · (1 − g_k/R)` for every other segment `k` whose nearest vertex on the
//!   surface is at `g_k < R`, normalised.
//!
//! Both sides of a seam edge then take about half of each segment, the weights fall
//! continuously to the single own segment at the zone's edge, and far from seams
//! nothing changes (the cylinder of §7 has no seam). Every term is exact at rest and
//! the weights sum to 1, so the rest pose stays exact.

use crate::mesh::{surface_distances, EdgeGraph};

/// What [`seam_weights`] found.
pub(crate) struct SeamBlend {
    /// per vertex: `(label, weight)` summing to 1 with the own label first, or empty
    /// when the vertex follows its own label alone
    pub weights: Vec<Vec<(usize, f64)>>,
    /// mesh edges joining labels that are not `compatible` (seams)
    pub seam_edges: usize,
}

/// Blend weights around seams (see the module docs). `labels` (#V): the segment of each
/// vertex; `compatible(a, b)`: whether labels `a` and `b` meet at a joint (true for
/// `a == b`); `radius` (#V): the blend radius `R(v)`. Deterministic (sequential).
pub(crate) fn seam_weights(
    verts: &[[f32; 3]],
    nb: &EdgeGraph,
    labels: &[usize],
    compatible: impl Fn(usize, usize) -> bool,
    radius: &[f64],
) -> SeamBlend {
    let n = labels.len();
    let mut seam_vertices = Vec::new();
    let mut seam_edges = 0;
    for v in 0..n {
        let mut on_seam = false;
        for &w in nb.neighbours(v) {
            if !compatible(labels[v], labels[w as usize]) {
                on_seam = true;
                seam_edges += (v < w as usize) as usize;
            }
        }
        if on_seam {
            seam_vertices.push(v as u32);
        }
    }
    let mut weights = vec![Vec::new(); n];
    if seam_vertices.is_empty() {
        return SeamBlend {
            weights,
            seam_edges,
        };
    }
    let limit = radius.iter().copied().fold(0.0, f64::max);
    let mut gc = vec![f64::INFINITY; n];
    let zone = surface_distances(
        verts,
        |v| nb.neighbours(v),
        seam_vertices.iter().copied(),
        limit,
        |_| true,
        &mut gc,
    );
    let in_zone = |v: usize| gc[v] < radius[v];
    let zone: Vec<u32> = zone.into_iter().filter(|&v| in_zone(v as usize)).collect();
    // per label present in the zone: surface distance from its zone vertices
    let mut by_label: Vec<(usize, u32)> = zone.iter().map(|&v| (labels[v as usize], v)).collect();
    by_label.sort_unstable();
    let mut gk = vec![f64::INFINITY; n];
    let mut i = 0;
    while i < by_label.len() {
        let k = by_label[i].0;
        let j = i + by_label[i..].iter().take_while(|e| e.0 == k).count();
        let sources: Vec<u32> = by_label[i..j].iter().map(|e| e.1).collect();
        let reached = surface_distances(
            verts,
            |v| nb.neighbours(v),
            sources.iter().copied(),
            limit,
            in_zone,
            &mut gk,
        );
        for &v in &reached {
            let vu = v as usize;
            if labels[vu] != k && gk[vu] < radius[vu] {
                let z = 1.0 - gc[vu] / radius[vu];
                let w = z * (1.0 - gk[vu] / radius[vu]);
                if w > 1e-3 {
                    if weights[vu].is_empty() {
                        weights[vu].push((labels[vu], 1.0));
                    }
                    weights[vu].push((k, w));
                }
            }
            gk[vu] = f64::INFINITY;
        }
        i = j;
    }
    for w in &mut weights {
        let sum: f64 = w.iter().map(|e| e.1).sum();
        for e in w.iter_mut() {
            e.1 /= sum;
        }
    }
    SeamBlend {
        weights,
        seam_edges,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A strip of quads along x, vertices `(i, 0)` and `(i, 1)`.
    fn strip(n: u32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let mut v = Vec::new();
        for i in 0..n {
            v.push([i as f32, 0.0, 0.0]);
            v.push([i as f32, 1.0, 0.0]);
        }
        let mut f = Vec::new();
        for i in 0..n - 1 {
            let (a, b, c, d) = (2 * i, 2 * i + 1, 2 * i + 2, 2 * i + 3);
            f.push([a, c, d]);
            f.push([a, d, b]);
        }
        (v, f)
    }

    #[test]
    fn weights_fall_off_from_a_seam_and_only_across_incompatible_labels() {
        let (v, f) = strip(21);
        let nb = EdgeGraph::new(v.len(), &f);
        // labels 0 | 1 meet at x = 10 | 11; 0 and 1 are incompatible
        let labels: Vec<usize> = v.iter().map(|p| (p[0] > 10.5) as usize).collect();
        let radius = vec![4.0; v.len()];
        let b = seam_weights(&v, &nb, &labels, |a, c| a == c, &radius);
        assert_eq!(
            b.seam_edges, 3,
            "two rungs' diagonals and rails cross x = 10.5"
        );
        let w_other = |i: usize| {
            let w = &b.weights[2 * i];
            w.iter().find(|e| e.0 != labels[2 * i]).map_or(0.0, |e| e.1)
        };
        assert!(
            (w_other(10) - w_other(11)).abs() < 1e-12,
            "symmetric about the seam"
        );
        assert!(w_other(10) > 0.35 && w_other(10) < 0.5);
        // monotone decreasing away from the seam, zero beyond the radius
        for i in 7..10 {
            assert!(w_other(i) < w_other(i + 1), "{i}");
        }
        assert!(b.weights[2 * 5].is_empty() && b.weights[2 * 16].is_empty());
        for w in b.weights.iter().filter(|w| !w.is_empty()) {
            assert!((w.iter().map(|e| e.1).sum::<f64>() - 1.0).abs() < 1e-12);
        }
        // compatible labels: nothing blended
        let none = seam_weights(&v, &nb, &labels, |_, _| true, &radius);
        assert_eq!(none.seam_edges, 0);
        assert!(none.weights.iter().all(|w| w.is_empty()));
    }
}
