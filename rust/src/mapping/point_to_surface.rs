//! Point-to-surface mapping of a mesh through the normal volumes of its triangles.
//!
//! Based on: Sun et al. 2001, §4.3 and eq. 9 (SPEC §2.2); the per-triangle solve is
//! [`crate::geometry::normal_volume`] (SPEC §2.1).
//!
//! `map(P)` is, over all control triangles, the valid `(T, α, β, d)` of smallest
//! `|d|`. Since `|P − S| ≤ |d|` (interpolated unit normals have `|N| ≤ 1`), a
//! triangle whose bounding box is farther from `P` than the best `|d|` so far cannot
//! win: the search walks the [`AabbTree`] nearest box first with the radius
//! `min(window, best |d|)` and is exact. The window starts at twice the control
//! mesh's mean edge length and doubles until a valid mapping is found or it reaches
//! the cap (four times the control diagonal plus the point's distance from the
//! control's centre). Only then does the point fall back to the Euclidean closest
//! point `S` with `d` from the 1-D least squares along the interpolated normal `N`
//! there, `d = (P − S)·N / N·N`; every fallback is counted and reported.
//!
//! A root is accepted only when its coordinates give `P` back (to 1e-9 of the
//! control's size): where converging normals make the offset triangle degenerate
//! (their focal point) the cubic vanishes without `P` lying in `T(d)`.
//!
//! **Validity rule (SPEC §2.2, amended).** A root `(T, d)` must also agree with the
//! local geometry: `|d| ≤ VALID_FACTOR · e + h_T`, where `e` is the Euclidean distance
//! from `P` to the control surface and `h_T` the longest edge of `T` (the local
//! feature size). Since `|P − S| ≤ |d|`, `|d|` is never below `e`; a sound normal
//! field gives `|d| ≈ e / |N|` with `|N|` near 1 (≥ 1/√3 even on a cube), while a
//! hole, a flipped face or a normal field folding far from the surface lets a
//! triangle capture `P` with `|d|` many times `e`. Such roots are skipped: the
//! point takes the valid root of smallest `|d|` among the others, or the counted
//! fallback. `e` is computed only when `|d| > h_T` (then the rule can fail), so a
//! clean control costs nothing extra.
//!
//! The fallback is exact at rest where it can be: in the closest triangle it takes
//! the root of the cubic within the rule's bound whose barycentrics extrapolate by
//! at most [`FALLBACK_EXTRAPOLATION`] (`P` given back exactly, and moved rigidly by a
//! rigid motion); only where no such root exists does it keep the least-squares `d`
//! at the closest point, whose residual the report gives.
//!
//! Every point is mapped independently, so the result is the same for any number of
//! threads; ties in `|d|` go to the lower triangle index.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geometry::normal_volume::{NvCoord, NvTriangle};
use crate::math::{dv, DVec3};
use crate::mesh::{vertex_normals, Topology, TriMesh, VertexFaces};
use crate::spatial::AabbTree;

/// Options of the mapping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapOptions {
    /// barycentric tolerance: a root is valid when `α, β, γ ≥ −eps` (default 1e-9)
    pub eps: f64,
    /// first search window for `|d|`; `None`: twice the mean control edge length
    pub initial_window: Option<f64>,
    /// apply the validity rule (module docs; default true). Off: the paper's plain
    /// smallest-`|d|` rule, for comparison
    pub validity: bool,
    /// relabel vertices on seam edges ([`crate::mapping::seams`]; default false:
    /// experimental, measured harmful on the demo, see docs/mapping.md; needs the
    /// high-res faces: `SurfaceBinding::bind_mesh`)
    pub seams: bool,
}

impl Default for MapOptions {
    fn default() -> Self {
        MapOptions {
            eps: 1e-9,
            initial_window: None,
            validity: true,
            seams: false,
        }
    }
}

/// Where one point maps to: `P = α(V_a + d N_a) + β(V_b + d N_b) + γ(V_c + d N_c)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    /// control triangle index
    pub face: u32,
    /// barycentric weight of the triangle's first vertex
    pub alpha: f64,
    /// barycentric weight of the second vertex (third: `γ = 1 − α − β`)
    pub beta: f64,
    /// offset along the interpolated (not normalised) normal
    pub d: f64,
    /// no normal volume held the point: Euclidean closest point, least-squares `d`
    pub fallback: bool,
}

/// What mapping a set of points found.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MappingReport {
    /// points mapped
    pub vertices: usize,
    /// points inside some control triangle's normal volume (exact mapping)
    pub inside: usize,
    /// points mapped by the Euclidean fallback
    pub fallback: usize,
    /// points that needed a window larger than the first
    pub window_grown: usize,
    /// the largest `|d|` over all points
    pub max_abs_d: f64,
    /// the largest `|P − (S + d N)|` over the fallback points (0 when none)
    pub max_fallback_residual: f64,
    /// points whose smallest-`|d|` root broke the validity rule (module docs); they
    /// took the smallest valid root or, failing that, the fallback
    pub rule_rejected: usize,
    /// high-res edges joining control triangles that share no vertex, before the
    /// seam relabelling (0 when bound without faces)
    pub seam_edges_before: usize,
    /// the same after it
    pub seam_edges_after: usize,
    /// vertices the seam relabelling moved to another triangle
    pub seam_relabelled: usize,
    /// points bound to each control triangle: `#F_control`
    pub per_triangle: Vec<u32>,
    /// control vertices used by no face (harmless; they get a zero normal)
    pub control_isolated_vertices: usize,
    /// control edges with one face (open control meshes leave gaps: fallbacks)
    pub control_boundary_edges: usize,
    /// control edges with more than two faces
    pub control_non_manifold_edges: usize,
}

/// A control mesh prepared for mapping: its vertex normals (SPEC §1), one
/// [`NvTriangle`] per face and an [`AabbTree`].
#[derive(Debug, Clone)]
pub struct ControlSurface {
    tree: AabbTree,
    tris: Vec<NvTriangle>,
    slabs: Vec<Slab>,
    /// vertex indices of each triangle and the vertex → corner table (the fallback
    /// looks at the triangles touching the closest one)
    corners: Vec<[u32; 3]>,
    vertex_faces: VertexFaces,
    /// longest edge of each triangle: the local feature size of the validity rule
    feature: Vec<f64>,
    max_feature: f64,
    normals: Vec<[f32; 3]>,
    n_vertices: usize,
    window0: f64,
    centre: DVec3,
    diagonal: f64,
    /// isolated control vertices (used by no face; harmless, reported)
    pub isolated_vertices: usize,
    /// control edges with one face (their normal volumes leave gaps: fallbacks)
    pub boundary_edges: usize,
    /// control edges with more than two faces
    pub non_manifold_edges: usize,
}

impl ControlSurface {
    /// Prepare `control` (`#V × 3`, `#F × 3`). Errors on an empty mesh or one without
    /// a triangle of non-zero area; open and non-manifold meshes are accepted (their
    /// gaps give counted fallbacks).
    pub fn new(control: &TriMesh) -> Result<Self> {
        if control.n_vertices() == 0 || control.n_faces() == 0 {
            return Err(Error::Empty {
                what: "control mesh (it needs vertices and faces)".into(),
            });
        }
        if control.degenerate_faces() == control.n_faces() {
            return Err(Error::invalid(format!(
                "control mesh: all {} faces have zero area; it needs at least one proper triangle",
                control.n_faces()
            )));
        }
        let (v, f) = (control.vertices(), control.faces());
        let (normals, _) = vertex_normals(v, f);
        let tris = nv_triangles(v, f, &normals);
        let slabs = tris.iter().map(Slab::new).collect();
        let tree = AabbTree::build(v, f)?;
        let feature: Vec<f64> = tris
            .iter()
            .map(|t: &NvTriangle| t.e1.length().max(t.e2.length()).max((t.e2 - t.e1).length()))
            .collect();
        let max_feature = feature.iter().copied().fold(0.0, f64::max);
        let topo = Topology::new(v.len(), f);
        let mean_edge = f
            .iter()
            .map(|t| {
                let (a, b, c) = (
                    dv(v[t[0] as usize]),
                    dv(v[t[1] as usize]),
                    dv(v[t[2] as usize]),
                );
                (b - a).length() + (c - b).length() + (a - c).length()
            })
            .sum::<f64>()
            / (3 * f.len()) as f64;
        let (lo, hi) = control.bounds().expect("non-empty");
        let diagonal = control.diagonal();
        Ok(ControlSurface {
            tree,
            tris,
            slabs,
            corners: f.to_vec(),
            vertex_faces: VertexFaces::new(v.len(), f),
            feature,
            max_feature,
            normals,
            n_vertices: v.len(),
            window0: (2.0 * mean_edge).max(f64::MIN_POSITIVE),
            centre: (dv(lo) + dv(hi)) * 0.5,
            diagonal,
            isolated_vertices: topo.isolated_vertices,
            boundary_edges: topo.boundary_edges,
            non_manifold_edges: topo.non_manifold_edges.len(),
        })
    }

    /// Number of control vertices.
    pub fn n_vertices(&self) -> usize {
        self.n_vertices
    }

    /// Number of control triangles.
    pub fn n_faces(&self) -> usize {
        self.tris.len()
    }

    /// Control vertex normals by SPEC §1: `#V × 3`.
    pub fn normals(&self) -> &[[f32; 3]] {
        &self.normals
    }

    /// The valid normal-volume mapping of smallest `|d|` with `|d| ≤ window`, by
    /// exact branch-and-bound over the tree; ties go to the lower triangle index.
    /// Returns `(face, α, β, d)`.
    pub fn map_in_window(&self, p: DVec3, window: f64, eps: f64) -> Option<(u32, f64, f64, f64)> {
        self.search(p, window, eps, None, None)
    }

    /// Branch-and-bound from an optional known valid candidate (which sets the radius).
    fn search(
        &self,
        p: DVec3,
        window: f64,
        eps: f64,
        start: Option<(u32, f64, f64, f64)>,
        distance: Option<f64>,
    ) -> Option<(u32, f64, f64, f64)> {
        let mut best = start;
        let feature = &self.feature;
        let (tris, slabs) = (&self.tris, &self.slabs);
        let radius = best.map_or(window, |b| b.3.abs());
        self.tree.nearest_first(p, radius, |f, _| {
            let bound = best.map_or(window, |b| b.3.abs());
            if !slabs[f as usize].may_hold(p, bound, eps) {
                return bound;
            }
            if let Some(c) = tris[f as usize].map(p, bound, eps) {
                // a root where the offset triangle degenerates (the focal point of
                // converging normals) can pass the barycentric test without P lying in
                // T(d): accept only roots that give P back
                if !self.gives_back(f, c, p) {
                    return bound;
                }
                // with the point's distance to the surface known: the validity rule
                if distance.is_some_and(|e| c.d.abs() > VALID_FACTOR * e + feature[f as usize]) {
                    return bound;
                }
                let better = match best {
                    None => true,
                    Some(b) => c.d.abs() < b.3.abs() || (c.d.abs() == b.3.abs() && f < b.0),
                };
                if better {
                    best = Some((f, c.alpha, c.beta, c.d));
                }
            }
            best.map_or(window, |b| b.3.abs())
        });
        best
    }

    /// Does `c` in triangle `f` give `p` back (to 1e-9 of the control's size)?
    #[inline]
    fn gives_back(&self, f: u32, c: NvCoord, p: DVec3) -> bool {
        let tol = 1e-9 * (self.diagonal + (p - self.centre).length());
        (self.tris[f as usize].point(c) - p).length_squared() <= tol * tol
    }

    /// Map one point (SPEC §2.2), with the growing window and the counted fallback.
    /// The second value tells whether the window had to grow.
    pub fn map(&self, p: DVec3, opts: &MapOptions) -> (SurfacePoint, bool) {
        self.map_hinted(p, None, opts)
    }

    /// As [`ControlSurface::map`], trying triangle `hint` first (the winner of a
    /// neighbouring point): when it holds `p`, its `|d|` bounds the search from the
    /// start. The answer is still the exact minimum over all triangles.
    pub fn map_hinted(
        &self,
        p: DVec3,
        hint: Option<u32>,
        opts: &MapOptions,
    ) -> (SurfacePoint, bool) {
        let (sp, grown, _) = self.map_checked(p, hint, opts);
        (sp, grown)
    }

    /// [`ControlSurface::map_hinted`], also telling whether the smallest-`|d|` root
    /// broke the validity rule (module docs).
    pub fn map_checked(
        &self,
        p: DVec3,
        hint: Option<u32>,
        opts: &MapOptions,
    ) -> (SurfacePoint, bool, bool) {
        let cap = 4.0 * self.diagonal + (p - self.centre).length();
        let w0 = opts.initial_window.unwrap_or(self.window0).min(cap);
        let (raw, grown) = self.smallest_root(p, hint, w0, cap, opts.eps);
        if !opts.validity {
            let sp = raw.map_or_else(
                || self.fallback(p),
                |(face, alpha, beta, d)| SurfacePoint {
                    face,
                    alpha,
                    beta,
                    d,
                    fallback: false,
                },
            );
            return (sp, grown, false);
        }
        let found = |(face, alpha, beta, d): (u32, f64, f64, f64)| SurfacePoint {
            face,
            alpha,
            beta,
            d,
            fallback: false,
        };
        match raw {
            // |d| within the local feature size: valid whatever the distance
            Some(r) if r.3.abs() <= self.feature[r.0 as usize] => (found(r), grown, false),
            _ => {
                let hit = self.tree.closest_point(p).expect("control mesh has faces");
                let e = (p - hit.point).length();
                if let Some(r) = raw {
                    if r.3.abs() <= VALID_FACTOR * e + self.feature[r.0 as usize] {
                        return (found(r), grown, false);
                    }
                    // the smallest root broke the rule: the smallest valid one, if any
                    let w = (VALID_FACTOR * e + self.max_feature).min(cap);
                    if let Some(v) = self.search(p, w, opts.eps, None, Some(e)) {
                        return (found(v), grown, true);
                    }
                }
                (self.fallback_at(p, hit, e), grown, raw.is_some())
            }
        }
    }

    /// The valid normal-volume root of smallest `|d|` (no validity rule), with the
    /// window growing from `w` to `cap`; tells whether it grew.
    fn smallest_root(
        &self,
        p: DVec3,
        hint: Option<u32>,
        mut w: f64,
        cap: f64,
        eps: f64,
    ) -> (Option<(u32, f64, f64, f64)>, bool) {
        if let Some(f) = hint.filter(|&f| (f as usize) < self.tris.len()) {
            if self.slabs[f as usize].may_hold(p, w, eps) {
                if let Some(c) = self.tris[f as usize]
                    .map(p, w, eps)
                    .filter(|c| self.gives_back(f, *c, p))
                {
                    let start = Some((f, c.alpha, c.beta, c.d));
                    if let Some(r) = self.search(p, w, eps, start, None) {
                        return (Some(r), false);
                    }
                }
            }
        }
        let mut grown = false;
        loop {
            if let Some(r) = self.search(p, w, eps, None, None) {
                return (Some(r), grown);
            }
            if w >= cap {
                return (None, grown);
            }
            w = (2.0 * w).min(cap);
            grown = true;
        }
    }

    /// The root of `p` in triangle `f` that the validity rule accepts (distance `e`
    /// to the surface), with barycentrics `≥ −eps`, giving `p` back; `None` if none.
    pub(crate) fn valid_root_in(
        &self,
        f: u32,
        p: DVec3,
        e: f64,
        eps: f64,
    ) -> Option<(f64, f64, f64)> {
        let t = self.tris.get(f as usize)?;
        let w = VALID_FACTOR * e + self.feature[f as usize];
        t.map(p, w, eps)
            .filter(|c| self.gives_back(f, *c, p))
            .map(|c| (c.alpha, c.beta, c.d))
    }

    /// Euclidean distance from `p` to the control surface.
    pub(crate) fn distance(&self, p: DVec3) -> f64 {
        let hit = self.tree.closest_point(p).expect("control mesh has faces");
        (p - hit.point).length()
    }

    /// The counted fallback (module docs): exact at rest in the closest triangle
    /// where a root within the rule's bound extrapolates by at most
    /// [`FALLBACK_EXTRAPOLATION`], else the closest point `S` with `d` by least
    /// squares along the interpolated normal at `S` (0 where that normal vanishes).
    pub fn fallback(&self, p: DVec3) -> SurfacePoint {
        let hit = self.tree.closest_point(p).expect("control mesh has faces");
        let e = (p - hit.point).length();
        self.fallback_at(p, hit, e)
    }

    fn fallback_at(&self, p: DVec3, hit: crate::spatial::ClosestHit, e: f64) -> SurfacePoint {
        // the closest triangle and those touching it: the root that extrapolates least
        // (then smallest |d|, lowest index)
        // (extrapolation, |d|, triangle, (α, β, d))
        type Candidate = (f64, f64, u32, (f64, f64, f64));
        let mut best: Option<Candidate> = None;
        let corners = self.corners[hit.face as usize];
        let near = std::iter::once(hit.face).chain(
            corners
                .iter()
                .flat_map(|&v| self.vertex_faces.corners(v as usize).iter().map(|c| c / 3)),
        );
        for f in near {
            if let Some(r) = self.valid_root_in(f, p, e, FALLBACK_EXTRAPOLATION) {
                let out = -(r.0.min(r.1).min(1.0 - r.0 - r.1)).min(0.0);
                let key = (out, r.2.abs(), f);
                if best.is_none_or(|b| key < (b.0, b.1, b.2)) {
                    best = Some((key.0, key.1, f, r));
                }
            }
        }
        if let Some((_, _, face, (alpha, beta, d))) = best {
            return SurfacePoint {
                face,
                alpha,
                beta,
                d,
                fallback: true,
            };
        }
        let t = &self.tris[hit.face as usize];
        let g = 1.0 - hit.alpha - hit.beta;
        let n = t.na + t.f1 * hit.beta + t.f2 * g;
        let nn = n.length_squared();
        let d = if nn > 1e-24 {
            (p - hit.point).dot(n) / nn
        } else {
            0.0
        };
        SurfacePoint {
            face: hit.face,
            alpha: hit.alpha,
            beta: hit.beta,
            d: if d.is_finite() { d } else { 0.0 },
            fallback: true,
        }
    }

    /// The point with coordinates `s` on this (rest) control mesh, f64.
    pub fn point(&self, s: &SurfacePoint) -> DVec3 {
        self.tris[s.face as usize].point(NvCoord {
            alpha: s.alpha,
            beta: s.beta,
            d: s.d,
        })
    }
}

/// A cheap necessary condition for `P` to lie in a triangle's normal volume within
/// `|d| ≤ b`: with `P = S + d N`, `S` in the triangle and `|N| ≤ 1`, `P` is within
/// `b` of the triangle's plane, and for every edge with unit inward in-plane normal
/// `m` through `V_e`, `m·(P − V_e) = m·(S − V_e) + d m·N ≥ −ε h − b max_k |m·N_k|`
/// (`m·N` is linear in the barycentrics, so its extreme is at a corner; `h` is the
/// triangle's height over that edge, for the tolerance `α, β, γ ≥ −ε`). Triangles that
/// fail it are skipped without solving the cubic.
#[derive(Debug, Clone, Copy)]
struct Slab {
    /// unit face normal and its offset (`None` for a zero-area triangle)
    plane: Option<(DVec3, f64)>,
    /// per edge: unit inward normal `m`, offset `m·V_e`, `max_k |m·N_k|`, height `h`
    edges: [(DVec3, f64, f64, f64); 3],
}

impl Slab {
    fn new(t: &NvTriangle) -> Self {
        let l = t.n0.length();
        let corners = [t.va, t.va + t.e1, t.va + t.e2];
        let normals = [t.na, t.na + t.f1, t.na + t.f2];
        let mut edges = [(DVec3::ZERO, 0.0, 0.0, 0.0); 3];
        if !(l > 0.0 && l.is_finite()) {
            return Slab { plane: None, edges };
        }
        let n = t.n0 / l;
        for k in 0..3 {
            let (a, b) = (corners[k], corners[(k + 1) % 3]);
            let m = n.cross(b - a).normalize_or_zero();
            let s = normals
                .iter()
                .map(|nk| m.dot(*nk).abs())
                .fold(0.0, f64::max);
            let h = m.dot(corners[(k + 2) % 3] - a).abs();
            edges[k] = (m, m.dot(a), s * (1.0 + 1e-6) + 1e-12, h);
        }
        Slab {
            plane: Some((n, n.dot(t.va))),
            edges,
        }
    }

    #[inline]
    fn may_hold(&self, p: DVec3, bound: f64, eps: f64) -> bool {
        let Some((n, o)) = self.plane else {
            return false; // a zero-area triangle never gives a valid root
        };
        let scale = p.abs().max_element() * 1e-12;
        // barycentrics down to −eps weigh the corner normals by up to 1 + 4 eps
        let b = bound * (1.0 + 4.0 * eps);
        if (n.dot(p) - o).abs() > b * (1.0 + 1e-6) + scale {
            return false;
        }
        self.edges
            .iter()
            .all(|&(m, o, s, h)| m.dot(p) - o >= -(b * s + (eps + 1e-9) * h + scale))
    }
}

/// One [`NvTriangle`] per face from positions `#V × 3`, faces `#F × 3` and vertex
/// normals `#V × 3`.
pub fn nv_triangles(
    vertices: &[[f32; 3]],
    faces: &[[u32; 3]],
    normals: &[[f32; 3]],
) -> Vec<NvTriangle> {
    faces
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| i as usize);
            NvTriangle::new(
                dv(vertices[a]),
                dv(vertices[b]),
                dv(vertices[c]),
                dv(normals[a]),
                dv(normals[b]),
                dv(normals[c]),
            )
        })
        .collect()
}

const GRAIN: usize = 1024;

/// The validity rule's factor: a root is valid when `|d| ≤ VALID_FACTOR · e + h_T`
/// (`e`: Euclidean distance to the control surface, `h_T`: the root triangle's
/// longest edge). 2 leaves room for `|N|` down to 1/2 at the full distance.
pub const VALID_FACTOR: f64 = 2.0;

/// How far the barycentrics of an exact fallback may extrapolate (`≥ −1`): a point
/// beside a hole's edge follows the nearest triangles, continuously.
pub const FALLBACK_EXTRAPOLATION: f64 = 1.0;

/// Map every point of `points` (`#P × 3`) onto `control` (SPEC §2.2), in parallel;
/// the result does not depend on the thread count. Errors on an empty point set or
/// a non-finite point (naming its row).
pub fn map_points(
    control: &ControlSurface,
    points: &[[f32; 3]],
    opts: &MapOptions,
) -> Result<(Vec<SurfacePoint>, MappingReport)> {
    if points.is_empty() {
        return Err(Error::Empty {
            what: "high-res mesh (no vertices to map)".into(),
        });
    }
    if let Some(row) = points.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
        return Err(Error::NonFinite {
            what: "high-res vertices".into(),
            row,
        });
    }
    if !(opts.eps.is_finite() && opts.eps >= 0.0) {
        return Err(Error::invalid(format!(
            "eps must be a finite number ≥ 0; got {}",
            opts.eps
        )));
    }
    if let Some(w) = opts.initial_window {
        if !(w.is_finite() && w > 0.0) {
            return Err(Error::invalid(format!(
                "window must be a finite number > 0; got {w}"
            )));
        }
    }
    // fixed chunks, each walked in order with the previous winner as the hint: the
    // chunking (not the thread count) fixes which hint each point sees
    let blank = SurfacePoint {
        face: 0,
        alpha: 0.0,
        beta: 0.0,
        d: 0.0,
        fallback: true,
    };
    let mut mapped = vec![(blank, false, false); points.len()];
    mapped
        .par_chunks_mut(GRAIN)
        .zip(points.par_chunks(GRAIN))
        .for_each(|(out, pts)| {
            let mut hint = None;
            for (o, p) in out.iter_mut().zip(pts) {
                *o = control.map_checked(dv(*p), hint, opts);
                hint = (!o.0.fallback).then_some(o.0.face);
            }
        });
    let mut report = MappingReport {
        vertices: points.len(),
        per_triangle: vec![0; control.n_faces()],
        control_isolated_vertices: control.isolated_vertices,
        control_boundary_edges: control.boundary_edges,
        control_non_manifold_edges: control.non_manifold_edges,
        ..Default::default()
    };
    let mut out = Vec::with_capacity(mapped.len());
    for (i, (s, grown, rejected)) in mapped.into_iter().enumerate() {
        report.rule_rejected += rejected as usize;
        report.per_triangle[s.face as usize] += 1;
        report.max_abs_d = report.max_abs_d.max(s.d.abs());
        report.window_grown += grown as usize;
        if s.fallback {
            report.fallback += 1;
            let r = (control.point(&s) - dv(points[i])).length();
            report.max_fallback_residual = report.max_fallback_residual.max(r);
        } else {
            report.inside += 1;
        }
        out.push(s);
    }
    Ok((out, report))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn rng(seed: u64) -> impl FnMut() -> f64 {
        let mut s = seed;
        move || {
            s = s.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// Icosphere of radius `r` (subdivided `k` times), outward faces.
    pub(crate) fn icosphere(r: f32, k: usize) -> TriMesh {
        let t = (1.0 + 5f64.sqrt()) / 2.0;
        let mut v: Vec<DVec3> = [
            [-1.0, t, 0.0],
            [1.0, t, 0.0],
            [-1.0, -t, 0.0],
            [1.0, -t, 0.0],
            [0.0, -1.0, t],
            [0.0, 1.0, t],
            [0.0, -1.0, -t],
            [0.0, 1.0, -t],
            [t, 0.0, -1.0],
            [t, 0.0, 1.0],
            [-t, 0.0, -1.0],
            [-t, 0.0, 1.0],
        ]
        .iter()
        .map(|a| DVec3::from(*a).normalize())
        .collect();
        let mut f: Vec<[u32; 3]> = vec![
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ];
        for _ in 0..k {
            let mut mid = std::collections::HashMap::new();
            let mut nf = Vec::new();
            for tri in &f {
                let mut m = [0u32; 3];
                for e in 0..3 {
                    let (a, b) = (tri[e], tri[(e + 1) % 3]);
                    let key = (a.min(b), a.max(b));
                    m[e] = *mid.entry(key).or_insert_with(|| {
                        v.push(((v[a as usize] + v[b as usize]) * 0.5).normalize());
                        (v.len() - 1) as u32
                    });
                }
                nf.push([tri[0], m[0], m[2]]);
                nf.push([tri[1], m[1], m[0]]);
                nf.push([tri[2], m[2], m[1]]);
                nf.push(m);
            }
            f = nf;
        }
        let verts = v
            .iter()
            .map(|p| (*p * r as f64).as_vec3().to_array())
            .collect();
        TriMesh::new(verts, f).unwrap()
    }

    #[test]
    fn flat_triangle_gives_signed_plane_distance() {
        let m = TriMesh::new(
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2]],
        )
        .unwrap();
        let c = ControlSurface::new(&m).unwrap();
        assert_eq!(c.boundary_edges, 3);
        for (p, d) in [([0.2, 0.3, 0.25], 0.25), ([0.1, 0.1, -0.6], -0.6)] {
            let (s, _) = c.map(DVec3::from(p), &MapOptions::default());
            assert!(!s.fallback);
            assert!((s.d - d).abs() < 1e-12, "{s:?}");
            assert!((c.point(&s) - DVec3::from(p)).length() < 1e-12);
        }
        // outside the prism: a counted fallback, exact at rest by the extrapolated root
        // (barycentrics (−1, 2, 0), at the limit of FALLBACK_EXTRAPOLATION)
        let p = DVec3::new(2.0, 0.0, 0.5);
        let (s, _) = c.map(p, &MapOptions::default());
        assert!(s.fallback);
        assert!(
            (s.d - 0.5).abs() < 1e-12 && (s.alpha + 1.0).abs() < 1e-12,
            "{s:?}"
        );
        assert!((c.point(&s) - p).length() < 1e-12);
        // farther out no root extrapolates that little: the closest point, d by least squares
        let (s, _) = c.map(DVec3::new(3.0, 0.0, 0.5), &MapOptions::default());
        assert!(s.fallback);
        assert!((s.d - 0.5).abs() < 1e-12 && s.alpha.abs() < 1e-12 && (s.beta - 1.0).abs() < 1e-12);
    }

    #[test]
    fn concentric_spheres_give_the_radius_difference() {
        let control = icosphere(1.0, 4);
        let c = ControlSurface::new(&control).unwrap();
        let high = icosphere(1.1, 5);
        let inner = icosphere(0.93, 4);
        for (mesh, dr) in [(&high, 0.1), (&inner, -0.07)] {
            let (sp, rep) = map_points(&c, mesh.vertices(), &MapOptions::default()).unwrap();
            assert_eq!(rep.fallback, 0);
            for (s, p) in sp.iter().zip(mesh.vertices()) {
                // the chords sit up to ~0.001 inside the unit sphere and |N| < 1
                // inside a triangle: d is the radius difference to that accuracy
                assert!((s.d - dr).abs() < 0.002, "{s:?}");
                assert!((c.point(s) - dv(*p)).length() < 1e-9);
            }
            // on the normal line of a control vertex |N| = 1 and d is exact
            for (v, n) in control.vertices().iter().zip(c.normals()) {
                let p = dv(*v) + dv(*n) * dr;
                let (s, _) = c.map(p, &MapOptions::default());
                assert!((s.d - dr).abs() < 1e-6, "{s:?}");
            }
        }
    }

    #[test]
    fn random_points_round_trip_and_search_is_exact() {
        let control = icosphere(1.0, 2);
        let c = ControlSurface::new(&control).unwrap();
        let mut r = rng(42);
        let opts = MapOptions::default();
        for _ in 0..2000 {
            let f = (r() * c.n_faces() as f64) as u32;
            let (a, b) = (r(), r());
            let (a, b) = if a + b > 1.0 {
                (1.0 - a, 1.0 - b)
            } else {
                (a, b)
            };
            let want = SurfacePoint {
                face: f,
                alpha: a,
                beta: b,
                d: (r() - 0.5) * 0.3,
                fallback: false,
            };
            let p = c.point(&want);
            let (got, _) = c.map(p, &opts);
            assert!(!got.fallback);
            assert!((c.point(&got) - p).length() < 1e-9, "{want:?} {got:?}");
            // exact: no triangle (brute force) has a valid root of smaller |d|
            let brute = c
                .tris
                .iter()
                .filter_map(|t| t.map(p, 10.0, opts.eps))
                .map(|x| x.d.abs())
                .fold(f64::INFINITY, f64::min);
            assert!(got.d.abs() <= brute + 1e-12, "{got:?} vs {brute}");
        }
    }

    #[test]
    fn slab_prefilter_never_rejects_a_valid_root_even_with_a_large_eps() {
        let c = ControlSurface::new(&icosphere(1.0, 1)).unwrap();
        let mut r = rng(7);
        for eps in [1e-9, 0.05] {
            for _ in 0..3000 {
                let p = DVec3::new(r() - 0.5, r() - 0.5, r() - 0.5) * 3.0;
                let got = c.map_in_window(p, 2.0, eps).map(|b| b.3.abs());
                // brute force over the roots that give p back (the focal-point roots
                // of a degenerate offset triangle do not)
                let brute = c
                    .tris
                    .iter()
                    .filter_map(|t| {
                        t.map(p, 2.0, eps)
                            .filter(|x| (t.point(*x) - p).length() < 1e-9)
                    })
                    .map(|x| x.d.abs())
                    .reduce(f64::min);
                match (got, brute) {
                    (Some(g), Some(b)) => assert!(g <= b + 1e-12, "{p:?}: {g} vs {b}"),
                    (None, None) => {}
                    other => panic!("{p:?} eps {eps}: {other:?}"),
                }
            }
        }
    }

    #[test]
    fn far_points_grow_the_window_and_open_meshes_fall_back() {
        let control = icosphere(1.0, 1);
        let c = ControlSurface::new(&control).unwrap();
        let (s, grown) = c.map(DVec3::new(0.0, 9.0, 0.3), &MapOptions::default());
        assert!(grown && !s.fallback);
        assert!((c.point(&s) - DVec3::new(0.0, 9.0, 0.3)).length() < 1e-9);
        // an open square: points beside it are in no normal volume
        let sq = TriMesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.0],
            ],
            vec![[0, 1, 2], [0, 2, 3]],
        )
        .unwrap();
        let c = ControlSurface::new(&sq).unwrap();
        assert_eq!(c.boundary_edges, 4);
        let (sp, rep) = map_points(
            &c,
            &[[3.0, 0.5, 1.0], [0.5, 0.5, 0.2]],
            &MapOptions::default(),
        )
        .unwrap();
        assert!(sp[0].fallback && !sp[1].fallback);
        assert_eq!((rep.fallback, rep.inside), (1, 1));
        assert!((sp[0].d - 1.0).abs() < 1e-12);
        assert!((rep.max_fallback_residual - 2.0).abs() < 1e-9);
        assert!(rep.max_fallback_residual.is_finite() && sp[0].d.is_finite());
    }

    #[test]
    fn bad_input_is_an_error() {
        let empty = TriMesh::new(vec![], vec![]).unwrap();
        assert!(matches!(
            ControlSurface::new(&empty),
            Err(Error::Empty { .. })
        ));
        let flat = TriMesh::new(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
            vec![[0, 1, 2]],
        )
        .unwrap();
        assert!(ControlSurface::new(&flat).is_err());
        let c = ControlSurface::new(&icosphere(1.0, 0)).unwrap();
        assert!(matches!(
            map_points(&c, &[], &MapOptions::default()),
            Err(Error::Empty { .. })
        ));
        assert!(matches!(
            map_points(&c, &[[0.0, f32::NAN, 0.0]], &MapOptions::default()),
            Err(Error::NonFinite { row: 0, .. })
        ));
        let bad = MapOptions {
            eps: f64::NAN,
            ..Default::default()
        };
        assert!(map_points(&c, &[[0.0; 3]], &bad).is_err());
    }

    #[test]
    fn isolated_and_non_manifold_control_meshes_map_without_nan() {
        let s = icosphere(1.0, 1);
        let mut v = s.vertices().to_vec();
        v.push([5.0, 5.0, 5.0]); // isolated
        let mut f = s.faces().to_vec();
        let a = f[0];
        v.push([0.0, 3.0, 0.0]);
        f.push([a[0], a[1], (v.len() - 1) as u32]); // a fin: non-manifold edge
        let m = TriMesh::new(v, f).unwrap();
        let c = ControlSurface::new(&m).unwrap();
        assert_eq!(c.isolated_vertices, 1);
        assert_eq!(c.non_manifold_edges, 1);
        let pts: Vec<[f32; 3]> = (0..200)
            .map(|i| {
                let t = i as f32 * 0.37;
                [2.0 * t.cos(), (i as f32 / 50.0) - 2.0, 2.0 * t.sin()]
            })
            .collect();
        let (sp, rep) = map_points(&c, &pts, &MapOptions::default()).unwrap();
        assert_eq!(rep.inside + rep.fallback, 200);
        assert!(sp
            .iter()
            .all(|s| s.alpha.is_finite() && s.beta.is_finite() && s.d.is_finite()));
    }

    /// An icosphere with a hole (faces around one vertex removed) and every 7th face
    /// flipped: the normal field folds, far roots appear.
    fn defective_sphere() -> TriMesh {
        let s = icosphere(1.0, 2);
        let f: Vec<[u32; 3]> = s
            .faces()
            .iter()
            .enumerate()
            .filter(|(_, t)| !t.contains(&0))
            .map(|(i, t)| if i % 7 == 3 { [t[0], t[2], t[1]] } else { *t })
            .collect();
        TriMesh::new(s.vertices().to_vec(), f).unwrap()
    }

    #[test]
    fn far_roots_on_a_defective_control_are_counted_fallbacks() {
        let m = defective_sphere();
        let c = ControlSurface::new(&m).unwrap();
        let mut r = rng(3);
        let pts: Vec<[f32; 3]> = (0..4000)
            .map(|_| {
                let q =
                    DVec3::new(r() - 0.5, r() - 0.5, r() - 0.5).normalize() * (0.85 + 0.3 * r());
                q.as_vec3().to_array()
            })
            .collect();
        let plain = MapOptions {
            validity: false,
            ..Default::default()
        };
        let (off, _) = map_points(&c, &pts, &plain).unwrap();
        let (on, rep) = map_points(&c, &pts, &MapOptions::default()).unwrap();
        let mut broke = 0;
        for ((a, b), p) in off.iter().zip(&on).zip(&pts) {
            let p = dv(*p);
            let e = c.distance(p);
            let rule =
                |s: &SurfacePoint| s.d.abs() <= VALID_FACTOR * e + c.feature[s.face as usize];
            broke += (!a.fallback && !rule(a)) as usize;
            // every root kept passes the rule; the rest are counted fallbacks
            assert!(b.fallback || rule(b), "{b:?} e {e}");
            // exact at rest wherever an exact fallback exists
            let res = (c.point(b) - p).length();
            assert!(res <= rep.max_fallback_residual + 1e-9);
            if !b.fallback {
                assert!(res < 1e-9);
            }
        }
        assert!(
            broke > 0,
            "the plain rule found no far root: the test control is too clean"
        );
        assert!(rep.rule_rejected >= broke.min(1) && rep.fallback > 0);
        assert_eq!(rep.fallback + rep.inside, pts.len());
    }

    #[test]
    fn one_thread_and_two_agree() {
        let c = ControlSurface::new(&icosphere(1.0, 2)).unwrap();
        let pts = icosphere(1.05, 4).vertices().to_vec();
        let run = |n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap()
                .install(|| map_points(&c, &pts, &MapOptions::default()).unwrap())
        };
        assert_eq!(run(1), run(2));
    }
}
