//! Seam-consistent binding: a labelling of the high-res vertices with control
//! triangles that keeps neighbours on touching triangles (SPEC §2.2, amended:
//! continuity).
//!
//! The paper's mapping is continuous across *adjacent* normal volumes. Where normal
//! volumes overlap (concavities: armpits, crotch, between fingers) two neighbouring
//! high-res vertices may pick triangles that share no vertex; under motion those
//! triangles move apart and the high-res edge between them tears. A *seam edge* is
//! a high-res edge whose two vertices are bound to control triangles sharing no
//! vertex.
//!
//! Rule: every vertex on a seam edge may move to another control triangle that
//! holds it — a root of its cubic that gives the vertex back exactly (rest exactness
//! holds), that passes the validity rule, and whose barycentrics extrapolate by at
//! most [`SEAM_EXTRAPOLATION`] — among its neighbours' triangles and the triangles
//! touching them. It takes the candidate with the fewest neighbours on triangles it
//! does not touch, then the smallest `|d|`, then the lowest index, and moves only when
//! that count strictly drops. Each move lowers the number of seam edge ends, so the
//! relabelling ends; it runs over a worklist in ascending vertex order (vertices whose
//! neighbours moved are queued again), serially, so the result does not depend on the
//! thread count. Vertices that are on no seam edge are never touched: a clean control
//! costs one parallel scan of the high-res faces.
//!
//! Experimental and off by default (`MapOptions::seams`): a vertex moved onto a root
//! that extrapolates past its new triangle is exact at rest but not stable under
//! motion (measurements in docs/deform.md); continuity needs a two-candidate blend.

use rayon::prelude::*;
use std::collections::VecDeque;

use super::point_to_surface::{ControlSurface, SurfacePoint};
use crate::math::dv;
use crate::mesh::VertexFaces;

/// How far a relabelled vertex's barycentrics may extrapolate (`≥ −0.1`): a vertex
/// just past a triangle's edge may follow that triangle, continuously.
pub const SEAM_EXTRAPOLATION: f64 = 0.1;

/// What the relabelling did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SeamReport {
    /// high-res edges between control triangles sharing no vertex, before
    pub before: usize,
    /// the same, after
    pub after: usize,
    /// vertices moved to another control triangle
    pub relabelled: usize,
}

/// Do control triangles `a` and `b` share a vertex (or are they the same)?
#[inline]
fn touching(cf: &[[u32; 3]], a: u32, b: u32) -> bool {
    if a == b {
        return true;
    }
    let (x, y) = (cf[a as usize], cf[b as usize]);
    x.iter().any(|v| y.contains(v))
}

/// Unique seam edges `(min, max)` of the high-res faces under `labels`.
fn seam_edges(cf: &[[u32; 3]], faces: &[[u32; 3]], labels: &[SurfacePoint]) -> Vec<(u32, u32)> {
    let mut e: Vec<(u32, u32)> = faces
        .par_iter()
        .with_min_len(4096)
        .flat_map_iter(|f| {
            (0..3).filter_map(move |k| {
                let (u, v) = (f[k], f[(k + 1) % 3]);
                let (tu, tv) = (labels[u as usize].face, labels[v as usize].face);
                (!touching(cf, tu, tv)).then_some((u.min(v), u.max(v)))
            })
        })
        .collect();
    e.par_sort_unstable();
    e.dedup();
    e
}

/// Number of high-res edges (faces `faces`) joining control triangles (`cf`) that
/// share no vertex under `labels`.
pub fn seam_edge_count(cf: &[[u32; 3]], faces: &[[u32; 3]], labels: &[SurfacePoint]) -> usize {
    seam_edges(cf, faces, labels).len()
}

/// Relabel `labels` (one per high-res vertex `vertices`, faces `faces`) so that fewer
/// high-res edges join control triangles that share no vertex (module docs).
pub fn relabel(
    surface: &ControlSurface,
    control_faces: &[[u32; 3]],
    vertices: &[[f32; 3]],
    faces: &[[u32; 3]],
    labels: &mut [SurfacePoint],
) -> SeamReport {
    let cf = control_faces;
    let seams = seam_edges(cf, faces, labels);
    let mut report = SeamReport {
        before: seams.len(),
        ..Default::default()
    };
    if seams.is_empty() {
        return report;
    }
    let hv = VertexFaces::new(vertices.len(), faces);
    let cv = VertexFaces::new(surface.n_vertices(), cf);
    // neighbours of `u` over the high-res faces (each face contributes two)
    let neighbours = |u: usize, out: &mut Vec<u32>| {
        out.clear();
        for &c in hv.corners(u) {
            let (f, k) = ((c / 3) as usize, (c % 3) as usize);
            out.push(faces[f][(k + 1) % 3]);
            out.push(faces[f][(k + 2) % 3]);
        }
    };
    let score = |labels: &[SurfacePoint], t: u32, nb: &[u32]| {
        nb.iter()
            .filter(|&&v| !touching(cf, t, labels[v as usize].face))
            .count()
    };
    let mut queued = vec![false; vertices.len()];
    let mut queue: VecDeque<u32> = VecDeque::new();
    let mut start: Vec<u32> = seams.iter().flat_map(|&(u, v)| [u, v]).collect();
    start.sort_unstable();
    start.dedup();
    for u in start {
        queued[u as usize] = true;
        queue.push_back(u);
    }
    let (mut nb, mut cand) = (Vec::new(), Vec::new());
    let mut moved = vec![false; vertices.len()];
    while let Some(u) = queue.pop_front() {
        let u = u as usize;
        queued[u] = false;
        neighbours(u, &mut nb);
        let own = labels[u].face;
        let now = score(labels, own, &nb);
        if now == 0 {
            continue;
        }
        // candidates: the neighbours' triangles and every triangle touching them
        cand.clear();
        for &v in &nb {
            let t = labels[v as usize].face;
            for &corner in &cf[t as usize] {
                cand.extend(cv.corners(corner as usize).iter().map(|c| c / 3));
            }
        }
        cand.sort_unstable();
        cand.dedup();
        let p = dv(vertices[u]);
        let e = surface.distance(p);
        // (score, |d|, triangle, (α, β, d))
        type Candidate = (usize, f64, u32, (f64, f64, f64));
        let mut best: Option<Candidate> = None;
        for &t in &cand {
            if t == own {
                continue;
            }
            let s = score(labels, t, &nb);
            if s >= now || best.is_some_and(|b| s > b.0) {
                continue;
            }
            if let Some(r) = surface.valid_root_in(t, p, e, SEAM_EXTRAPOLATION) {
                let key = (s, r.2.abs(), t);
                if best.is_none_or(|b| (key.0, key.1, key.2) < (b.0, b.1, b.2)) {
                    best = Some((s, r.2.abs(), t, r));
                }
            }
        }
        let Some((_, _, t, (alpha, beta, d))) = best else {
            continue;
        };
        labels[u] = SurfacePoint {
            face: t,
            alpha,
            beta,
            d,
            fallback: labels[u].fallback,
        };
        moved[u] = true;
        for &v in &nb {
            let v = v as usize;
            if !queued[v] && score(labels, labels[v].face, std::slice::from_ref(&(u as u32))) > 0 {
                queued[v] = true;
                queue.push_back(v as u32);
            }
        }
    }
    report.relabelled = moved.iter().filter(|&&m| m).count();
    report.after = seam_edges(cf, faces, labels).len();
    report
}
