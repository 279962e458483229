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
//! * in the zone `g_c < R`, with `z = 1 − g_c/R` and `g_k` the surface distance to the
//!   nearest vertex of segment `k`: the **seam mixture** `M` gives the own segment 1 and
//!   every other segment with `g_k < R` the raw weight `1 − g_k/R`, normalised (on the
//!   seam itself both sides see both segments at `g ≈ 0`: about half each);
//! * the weights **ramp linearly** from the seam mixture on the seam to the own segment
//!   alone at the zone's rim: `w = (1 − z)·own + z·M`;
//! * [`SMOOTHING_SWEEPS`] sweeps of neighbour averaging inside the zone (the rim and
//!   everything outside fixed) remove the jagged steps the per-vertex radius and the
//!   per-vertex mixtures leave between neighbours.
//!
//! The earlier form `w_k ∝ z·(1 − g_k/R)` against 1 for the own segment made the ramp
//! steep where several segments meet (the own weight falls as `1/(1 + n·z²)` with `n`
//! others: on the MakeHuman inner thigh it fell from 0.78 to 0.56 across one edge,
//! about three times the zone's mean slope), and the edges there stretched by the
//! weight step times how far apart the two legs move the vertex (≈ 1.5 dm in the
//! walk). The linear ramp spreads the change evenly over the zone.
//!
//! The weights fall continuously to the single own segment at the zone's edge, and far
//! from seams nothing changes (the cylinder of §7 has no seam). Every term is exact at
//! rest and the weights sum to 1, so the rest pose stays exact.

use crate::math::dv;
use crate::mesh::{surface_distances, EdgeGraph};

/// Sweeps of neighbour averaging of the blend weights inside the seam zone. Measured on
/// the MakeHuman body (worst edge stretch over CMU 02_01 / 01_01 / 05_06 with the linear
/// ramp): 0 → 1.84 / 4.70 / 6.4, 1 → 1.72 / 3.91 / 7.1, 3 → 1.59 / 3.37 / 7.9; more
/// sweeps carry segments far from their own vertices (the walk is back to 2.0 at 60).
/// The 05_06 worst edge rises because the averaging carries a little more weight of the
/// foot into the toes, whose term tears by itself at the hub of five toe planes (see
/// docs/deform.md); the number of edges past 2× there falls (431 → 304).
pub(crate) const SMOOTHING_SWEEPS: usize = 3;
/// Weights under this are dropped during the sweeps (the caller drops terms under 1%).
const NEGLIGIBLE: f64 = 1e-4;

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
                let w = 1.0 - gk[vu] / radius[vu];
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
    // w = (1 − z)·own + z·M, M the normalised seam mixture (own first)
    for (v, w) in weights.iter_mut().enumerate() {
        if w.is_empty() {
            continue;
        }
        let sum: f64 = w.iter().map(|e| e.1).sum();
        let z = (1.0 - gc[v] / radius[v]).clamp(0.0, 1.0);
        for (i, e) in w.iter_mut().enumerate() {
            e.1 = z * e.1 / sum + if i == 0 { 1.0 - z } else { 0.0 };
        }
        tidy(labels[v], w);
    }
    let zone: Vec<usize> = zone.iter().map(|&v| v as usize).collect();
    for _ in 0..SMOOTHING_SWEEPS {
        smooth_sweep(verts, nb, labels, &zone, &mut weights);
    }
    SeamBlend {
        weights,
        seam_edges,
    }
}

/// Drop negligible weights, renormalise, own label first; a lone own label becomes the
/// empty list (unblended).
fn tidy(own: usize, w: &mut Vec<(usize, f64)>) {
    w.retain(|e| e.0 == own || e.1 > NEGLIGIBLE);
    match w.iter().position(|e| e.0 == own) {
        Some(i) => w.swap(0, i),
        None => w.insert(0, (own, 0.0)),
    }
    let sum: f64 = w.iter().map(|e| e.1).sum();
    for e in w.iter_mut() {
        e.1 /= sum;
    }
    if w.len() == 1 {
        w.clear();
    }
}

/// One sweep of neighbour averaging over the `zone` vertices (Jacobi: every new value
/// from the previous sweep's): half the vertex's own weights plus half the mean of its
/// neighbours' weighted by inverse rest edge length. Vertices outside the zone keep
/// their single own label. Parallel over the zone vertices, deterministic.
fn smooth_sweep(
    verts: &[[f32; 3]],
    nb: &EdgeGraph,
    labels: &[usize],
    zone: &[usize],
    weights: &mut [Vec<(usize, f64)>],
) {
    use rayon::prelude::*;
    let inv_len = |a: usize, b: usize| 1.0 / (dv(verts[a]) - dv(verts[b])).length().max(1e-12);
    let prev: &[Vec<(usize, f64)>] = weights;
    let next: Vec<Vec<(usize, f64)>> = zone
        .par_iter()
        .with_min_len(64)
        .map(|&v| {
            let mut acc: Vec<(usize, f64)> = Vec::new();
            let mut add = |u: usize, c: f64| {
                let own = [(labels[u], 1.0)];
                let list: &[(usize, f64)] = if prev[u].is_empty() { &own } else { &prev[u] };
                for &(k, w) in list {
                    match acc.iter_mut().find(|e| e.0 == k) {
                        Some(e) => e.1 += c * w,
                        None => acc.push((k, c * w)),
                    }
                }
            };
            add(v, 0.5);
            let total: f64 = nb
                .neighbours(v)
                .iter()
                .map(|&u| inv_len(v, u as usize))
                .sum();
            for &u in nb.neighbours(v) {
                add(u as usize, 0.5 * inv_len(v, u as usize) / total);
            }
            tidy(labels[v], &mut acc);
            acc
        })
        .collect();
    for (&v, w) in zone.iter().zip(next) {
        weights[v] = w;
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
    fn several_segments_across_a_seam_still_ramp_evenly() {
        // labels 1 and 2 (rails y = 0 and y = 1) beyond x = 10.5, all incompatible: the
        // own label 0's weight falls evenly towards the seam (no step over 1.45 times the
        // mean; the earlier form 1 / (1 + n z²) with n others reached 1.5 here, and more
        // with more segments)
        let (v, f) = strip(21);
        let nb = EdgeGraph::new(v.len(), &f);
        let labels: Vec<usize> = v
            .iter()
            .map(|p| if p[0] < 10.5 { 0 } else { 1 + p[1] as usize })
            .collect();
        let radius = vec![6.0; v.len()];
        let b = seam_weights(&v, &nb, &labels, |a, c| a == c, &radius);
        let own = |i: usize| {
            let w = &b.weights[2 * i];
            if w.is_empty() {
                1.0
            } else {
                assert_eq!(w[0].0, 0);
                w[0].1
            }
        };
        let drop = own(4) - own(10);
        assert!(drop > 0.4, "{drop}");
        for i in 4..10 {
            let d = own(i) - own(i + 1);
            assert!(
                d >= 0.0 && d < 1.45 * drop / 6.0,
                "step {i}: {d} vs mean {}",
                drop / 6.0
            );
        }
        for w in b.weights.iter().filter(|w| !w.is_empty()) {
            assert!((w.iter().map(|e| e.1).sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn independent_of_the_thread_count() {
        let (v, f) = strip(401);
        let nb = EdgeGraph::new(v.len(), &f);
        let labels: Vec<usize> = v
            .iter()
            .map(|p| if p[0] < 200.5 { 0 } else { 1 + p[1] as usize })
            .collect();
        let radius: Vec<f64> = v.iter().map(|p| 60.0 + 0.01 * p[0] as f64).collect();
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| seam_weights(&v, &nb, &labels, |a, c| a == c, &radius).weights)
        };
        let one = run(1);
        assert!(one.iter().filter(|w| !w.is_empty()).count() > 200);
        assert_eq!(one, run(3));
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
        // the strip is symmetric under the point reflection through (10.5, 0.5), which
        // maps vertex (10, 0) to (11, 1)
        let w_top = |i: usize| {
            let w = &b.weights[2 * i + 1];
            w.iter()
                .find(|e| e.0 != labels[2 * i + 1])
                .map_or(0.0, |e| e.1)
        };
        assert!(
            (w_other(10) - w_top(11)).abs() < 1e-9,
            "symmetric about the seam: {} vs {}",
            w_other(10),
            w_top(11)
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
        // the ramp is even: no step between neighbours much steeper than the mean slope
        // from the seam to the rim
        let steps: Vec<f64> = (6..10).map(|i| w_other(i + 1) - w_other(i)).collect();
        let mean = w_other(10) / 4.0;
        assert!(
            steps.iter().all(|&d| d > 0.0 && d < 1.6 * mean),
            "{steps:?} vs {mean}"
        );
        // compatible labels: nothing blended
        let none = seam_weights(&v, &nb, &labels, |_, _| true, &radius);
        assert_eq!(none.seam_edges, 0);
        assert!(none.weights.iter().all(|w| w.is_empty()));
    }
}
