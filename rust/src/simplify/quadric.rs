//! Quadric-error edge-collapse decimation.
//!
//! Based on: Garland & Heckbert 1997, "Surface simplification using quadric error
//! metrics" (SPEC §3 step 5, "optimisation").
//!
//! Every vertex carries the area-weighted sum of the plane quadrics of its original
//! faces; an edge `(a, b)` collapses to the point minimising `vᵀ(Q_a + Q_b)v` (or to
//! the best of `a`, `b` and the midpoint when that is ill-conditioned). Edges are
//! taken cheapest first by the error `sqrt(vᵀQv / A)` — the area-weighted rms
//! distance of the new vertex to the planes of the original faces it stands for.
//!
//! Kept invariants: vertices on non-manifold edges never move; vertices on open
//! boundaries never move either (boundaries are kept exactly) unless the boundary is
//! freed ([`Boundary::Free`]): then boundary edges collapse too, each carrying the
//! quadric of the plane through it perpendicular to its face (weighted by ten times
//! its squared length, so the outline keeps its shape), an interior edge whose two
//! ends lie on a boundary is refused (it would pinch the surface), and a boundary edge
//! obeys the link condition with one shared neighbour; when the mesh has texture coordinates, vertices on
//! UV seams (several UV indices) never move and the UV of a merged vertex is
//! interpolated along the collapsed edge; a collapse must satisfy the link condition
//! (the two end points share exactly the two opposite vertices of the edge, so a
//! manifold stays manifold and a closed mesh stays closed) and must not flip or
//! collapse any face it changes. Single-threaded and deterministic (ties by vertex
//! index).

use std::cmp::Ordering;

use crate::error::{Error, Result};
use crate::math::{dv, DMat3, DVec3};
use crate::mesh::{TriMesh, TriMeshParts};

/// What [`decimate`] did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DecimateReport {
    /// faces before
    pub faces_before: usize,
    /// faces after
    pub faces_after: usize,
    /// edge collapses performed
    pub collapses: usize,
    /// the largest error (rms plane distance, mesh units) of any collapse performed
    pub max_error: f64,
    /// vertices that were kept fixed (boundary, non-manifold or UV seam)
    pub locked_vertices: usize,
    /// vertices on an open boundary (locked unless the boundary is free)
    pub boundary_vertices: usize,
    /// vertices on an edge with more than two faces (always locked)
    pub non_manifold_vertices: usize,
    /// vertices on a UV seam (always locked)
    pub seam_vertices: usize,
    /// collapses refused because the link condition failed (would make the mesh non-manifold)
    pub refused_link: usize,
    /// collapses refused because a face would flip or degenerate
    pub refused_flip: usize,
    /// collapses refused because both ends were locked, or an interior edge joined two
    /// boundary vertices
    pub refused_locked: usize,
    /// why it stopped
    pub stop: Stop,
}

/// Why [`decimate`] stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Stop {
    /// the face count reached the target
    #[default]
    Target,
    /// the next collapse would have exceeded the error bound
    MaxError,
    /// no edge left could be collapsed (locked, link condition or flips)
    NoCollapse,
}

impl Stop {
    /// `"target"`, `"max_error"` or `"no_collapse"`.
    pub fn name(self) -> &'static str {
        match self {
            Stop::Target => "target",
            Stop::MaxError => "max_error",
            Stop::NoCollapse => "no_collapse",
        }
    }
}

/// What open boundaries do during [`decimate_with`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Boundary {
    /// boundary vertices never move (the outline is kept exactly)
    #[default]
    Lock,
    /// boundary edges collapse too, held to their outline by boundary quadrics
    Free,
}

enum Refusal {
    Link,
    Flip,
    Locked,
}

#[derive(Clone, Copy, Default)]
struct Quadric([f64; 10], f64); // upper triangle of the 4×4, and the area

impl Quadric {
    fn plane(n: DVec3, d: f64, area: f64) -> Self {
        let (a, b, c) = (n.x, n.y, n.z);
        let w = area;
        Quadric(
            [
                w * a * a,
                w * a * b,
                w * a * c,
                w * a * d,
                w * b * b,
                w * b * c,
                w * b * d,
                w * c * c,
                w * c * d,
                w * d * d,
            ],
            area,
        )
    }
    fn add(&self, o: &Self) -> Self {
        let mut q = self.0;
        for k in 0..10 {
            q[k] += o.0[k];
        }
        Quadric(q, self.1 + o.1)
    }
    fn eval(&self, p: DVec3) -> f64 {
        let q = &self.0;
        let (x, y, z) = (p.x, p.y, p.z);
        (q[0] * x * x
            + 2.0 * q[1] * x * y
            + 2.0 * q[2] * x * z
            + 2.0 * q[3] * x
            + q[4] * y * y
            + 2.0 * q[5] * y * z
            + 2.0 * q[6] * y
            + q[7] * z * z
            + 2.0 * q[8] * z
            + q[9])
            .max(0.0)
    }
    fn error(&self, p: DVec3) -> f64 {
        if self.1 > 0.0 {
            (self.eval(p) / self.1).sqrt()
        } else {
            0.0
        }
    }
    fn minimiser(&self) -> Option<DVec3> {
        let q = &self.0;
        let a = DMat3::from_cols(
            DVec3::new(q[0], q[1], q[2]),
            DVec3::new(q[1], q[4], q[5]),
            DVec3::new(q[2], q[5], q[7]),
        );
        let det = a.determinant();
        let scale = (q[0] + q[4] + q[7]).powi(3);
        if det.is_nan() || det.abs() <= 1e-10 * scale {
            return None;
        }
        let p = a.inverse() * DVec3::new(-q[3], -q[6], -q[8]);
        p.is_finite().then_some(p)
    }
}

#[derive(PartialEq)]
struct Entry {
    err: f64,
    a: u32,
    b: u32,
    va: u32,
    vb: u32,
}
impl Eq for Entry {}
impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        // min-heap by error, then by (a, b)
        o.err
            .total_cmp(&self.err)
            .then(o.a.cmp(&self.a))
            .then(o.b.cmp(&self.b))
    }
}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// A 4-ary max-heap (the greatest by `Ord` pops first): half the depth of a binary
/// heap, so fewer cache misses per pop on a queue of a million collapses. For a total
/// order it pops in the same order as `std::collections::BinaryHeap`.
struct Heap4<T> {
    v: Vec<T>,
}

impl<T: Ord> Heap4<T> {
    /// Heapify `v` bottom-up (linear time).
    fn from_vec(v: Vec<T>) -> Self {
        let mut h = Heap4 { v };
        if h.v.len() > 1 {
            for i in (0..=(h.v.len() - 2) / 4).rev() {
                h.sift_down(i);
            }
        }
        h
    }

    fn push(&mut self, x: T) {
        self.v.push(x);
        let mut i = self.v.len() - 1;
        while i > 0 {
            let p = (i - 1) / 4;
            if self.v[i] <= self.v[p] {
                break;
            }
            self.v.swap(i, p);
            i = p;
        }
    }

    fn pop(&mut self) -> Option<T> {
        if self.v.is_empty() {
            return None;
        }
        let top = self.v.swap_remove(0);
        if !self.v.is_empty() {
            self.sift_down(0);
        }
        Some(top)
    }

    fn sift_down(&mut self, mut i: usize) {
        let n = self.v.len();
        loop {
            let c = 4 * i + 1;
            if c >= n {
                return;
            }
            let mut m = c;
            for j in c + 1..(c + 4).min(n) {
                if self.v[j] > self.v[m] {
                    m = j;
                }
            }
            if self.v[m] <= self.v[i] {
                return;
            }
            self.v.swap(i, m);
            i = m;
        }
    }
}

struct State {
    pos: Vec<DVec3>,
    faces: Vec<[u32; 3]>,
    alive: Vec<bool>,
    vfaces: Vec<Vec<u32>>,
    quad: Vec<Quadric>,
    locked: Vec<bool>,
    boundary: Vec<bool>,
    version: Vec<u32>,
    uv_of: Option<Vec<u32>>, // per vertex its single UV index, u32::MAX on a seam
    uvs: Vec<[f32; 2]>,
    uv_faces: Option<Vec<[u32; 3]>>,
}

impl State {
    fn placement(&self, a: u32, b: u32) -> (DVec3, f64) {
        let q = self.quad[a as usize].add(&self.quad[b as usize]);
        let (pa, pb) = (self.pos[a as usize], self.pos[b as usize]);
        if self.locked[a as usize] {
            return (pa, q.error(pa));
        }
        if self.locked[b as usize] {
            return (pb, q.error(pb));
        }
        let mut best = (pa, q.error(pa));
        for p in [pb, (pa + pb) * 0.5] {
            let e = q.error(p);
            if e < best.1 {
                best = (p, e);
            }
        }
        if let Some(p) = q.minimiser() {
            // stay near the edge: far-away minimisers are numerically suspect
            let l = (pb - pa).length();
            if (p - (pa + pb) * 0.5).length() <= 2.0 * l {
                let e = q.error(p);
                if e <= best.1 {
                    best = (p, e);
                }
            }
        }
        best
    }

    fn usable(&self, a: u32, b: u32) -> bool {
        if self.locked[a as usize] && self.locked[b as usize] {
            return false;
        }
        if let Some(u) = &self.uv_of {
            if u[a as usize] == u32::MAX || u[b as usize] == u32::MAX {
                return false;
            }
        }
        true
    }

    fn push(&self, heap: &mut Heap4<Entry>, a: u32, b: u32) {
        if let Some(e) = self.entry(a, b) {
            heap.push(e);
        }
    }

    /// The queue entry of edge `(a, b)`, when it may be collapsed.
    fn entry(&self, a: u32, b: u32) -> Option<Entry> {
        let (a, b) = (a.min(b), a.max(b));
        if !self.usable(a, b) {
            return None;
        }
        let (_, err) = self.placement(a, b);
        Some(Entry {
            err,
            a,
            b,
            va: self.version[a as usize],
            vb: self.version[b as usize],
        })
    }

    fn neighbours(&self, v: u32, out: &mut Vec<u32>) {
        out.clear();
        for &f in &self.vfaces[v as usize] {
            for &u in &self.faces[f as usize] {
                if u != v {
                    out.push(u);
                }
            }
        }
        out.sort_unstable();
        out.dedup();
    }

    /// Try to collapse `b` into `a` (or `a` into `b` when `a` is locked) at `p`.
    fn collapse(
        &mut self,
        a: u32,
        b: u32,
        p: DVec3,
        na: &mut Vec<u32>,
        nb: &mut Vec<u32>,
    ) -> std::result::Result<u32, Refusal> {
        let (keep, gone) = if self.locked[a as usize] {
            (a, b)
        } else if self.locked[b as usize] {
            (b, a)
        } else {
            (a, b)
        };
        let shared: Vec<u32> = self.vfaces[keep as usize]
            .iter()
            .copied()
            .filter(|&f| self.faces[f as usize].contains(&gone))
            .collect();
        let on_boundary = self.boundary[keep as usize] && self.boundary[gone as usize];
        match shared.len() {
            2 if on_boundary => return Err(Refusal::Locked), // would pinch
            2 => {}
            1 if on_boundary => {}
            _ => return Err(Refusal::Link),
        }
        // link condition: the ends share exactly the opposite vertices of the edge
        self.neighbours(keep, na);
        self.neighbours(gone, nb);
        let common = na.iter().filter(|u| nb.binary_search(u).is_ok()).count();
        if common != shared.len() {
            return Err(Refusal::Link);
        }
        // no flipped or collapsed face
        for &v in &[keep, gone] {
            for &f in &self.vfaces[v as usize] {
                let t = self.faces[f as usize];
                if t.contains(&keep) && t.contains(&gone) {
                    continue;
                }
                let old = [0, 1, 2].map(|k| self.pos[t[k] as usize]);
                let new = [0, 1, 2].map(|k| if t[k] == v { p } else { old[k] });
                let n0 = (old[1] - old[0]).cross(old[2] - old[0]);
                let n1 = (new[1] - new[0]).cross(new[2] - new[0]);
                if n1.dot(n0) <= 0.25 * n0.length() * n1.length()
                    || n1.length_squared() <= 1e-12 * n0.length_squared()
                {
                    return Err(Refusal::Flip);
                }
            }
        }
        // UV of the merged vertex: interpolate along the edge
        if let (Some(uv_of), Some(_)) = (&self.uv_of, &self.uv_faces) {
            let (ua, ub) = (uv_of[keep as usize], uv_of[gone as usize]);
            let (pa, pb) = (self.pos[keep as usize], self.pos[gone as usize]);
            let e = pb - pa;
            let t = if e.length_squared() > 0.0 {
                ((p - pa).dot(e) / e.length_squared()).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let (x, y) = (self.uvs[ua as usize], self.uvs[ub as usize]);
            self.uvs[ua as usize] = [
                x[0] + (y[0] - x[0]) * t as f32,
                x[1] + (y[1] - x[1]) * t as f32,
            ];
        }
        for &f in &shared {
            self.alive[f as usize] = false;
        }
        let moved: Vec<u32> = std::mem::take(&mut self.vfaces[gone as usize]);
        let keep_uv = self.uv_of.as_ref().map(|u| u[keep as usize]);
        for f in moved {
            if !self.alive[f as usize] {
                continue;
            }
            for k in 0..3 {
                if self.faces[f as usize][k] == gone {
                    self.faces[f as usize][k] = keep;
                    if let (Some(uf), Some(ku)) = (&mut self.uv_faces, keep_uv) {
                        uf[f as usize][k] = ku;
                    }
                }
            }
            self.vfaces[keep as usize].push(f);
        }
        let alive = &self.alive;
        self.vfaces[keep as usize].retain(|&f| alive[f as usize]);
        for &o in na.iter().chain(nb.iter()) {
            if o != keep && o != gone {
                let af = &self.alive;
                self.vfaces[o as usize].retain(|&f| af[f as usize]);
            }
        }
        self.pos[keep as usize] = p;
        self.quad[keep as usize] = self.quad[keep as usize].add(&self.quad[gone as usize]);
        self.version[keep as usize] += 1;
        self.version[gone as usize] += 1;
        self.locked[gone as usize] = true; // dead
        self.boundary[keep as usize] |= self.boundary[gone as usize];
        Ok(keep)
    }
}

/// Decimate `mesh` to at most `target_faces` faces, stopping before any collapse whose
/// error would exceed `max_error` (at least one of the two must be given); open
/// boundaries are kept.
pub fn decimate(
    mesh: &TriMesh,
    target_faces: Option<usize>,
    max_error: Option<f64>,
) -> Result<(TriMesh, DecimateReport)> {
    decimate_with(mesh, target_faces, max_error, Boundary::Lock)
}

/// [`decimate`] with a choice of what open boundaries do.
pub fn decimate_with(
    mesh: &TriMesh,
    target_faces: Option<usize>,
    max_error: Option<f64>,
    boundary_mode: Boundary,
) -> Result<(TriMesh, DecimateReport)> {
    let free = boundary_mode == Boundary::Free;
    if target_faces.is_none() && max_error.is_none() {
        return Err(Error::invalid(
            "decimate needs a target face count, an error bound, or both",
        ));
    }
    if let Some(e) = max_error {
        if !(e >= 0.0 && e.is_finite()) {
            return Err(Error::invalid(format!(
                "max_error must be a number ≥ 0, got {e}"
            )));
        }
    }
    let target = target_faces.unwrap_or(0);
    let nv = mesh.n_vertices();
    let faces = mesh.faces().to_vec();
    let pos: Vec<DVec3> = mesh.vertices().iter().map(|&p| dv(p)).collect();
    let mut vfaces: Vec<Vec<u32>> = vec![Vec::new(); nv];
    let mut quad = vec![Quadric::default(); nv];
    for (fi, f) in faces.iter().enumerate() {
        let (a, b, c) = (pos[f[0] as usize], pos[f[1] as usize], pos[f[2] as usize]);
        let n = (b - a).cross(c - a);
        let l = n.length();
        for &v in f {
            vfaces[v as usize].push(fi as u32);
        }
        if l > 0.0 && l.is_finite() {
            let nn = n / l;
            let q = Quadric::plane(nn, -nn.dot(a), 0.5 * l);
            for &v in f {
                quad[v as usize] = quad[v as usize].add(&q);
            }
        }
    }
    // edges and their face counts → boundary / non-manifold vertices are locked
    let mut keys: Vec<u64> = faces
        .iter()
        .flat_map(|f| {
            (0..3).map(move |k| {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                ((a.min(b) as u64) << 32) | a.max(b) as u64
            })
        })
        .collect();
    keys.sort_unstable();
    let mut locked = vec![false; nv];
    let mut boundary = vec![false; nv];
    let mut non_manifold = vec![false; nv];
    let mut edges = Vec::new();
    let mut boundary_edges = Vec::new();
    let mut i = 0;
    while i < keys.len() {
        let mut j = i + 1;
        while j < keys.len() && keys[j] == keys[i] {
            j += 1;
        }
        let (a, b) = ((keys[i] >> 32) as u32, keys[i] as u32);
        if j - i == 1 {
            boundary[a as usize] = true;
            boundary[b as usize] = true;
            if a != b {
                boundary_edges.push((a, b));
            }
        } else if j - i != 2 {
            non_manifold[a as usize] = true;
            non_manifold[b as usize] = true;
        } else if a != b {
            edges.push((a, b));
        }
        i = j;
    }
    for v in 0..nv {
        locked[v] = non_manifold[v] || (boundary[v] && !free);
    }
    if free {
        // boundary quadrics: the plane through each boundary edge perpendicular to its
        // face, so the outline is kept in shape (it carries no area of its own)
        for f in &faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                let key = (a.min(b), a.max(b));
                if boundary_edges.binary_search(&key).is_err() {
                    continue;
                }
                let (pa, pb, pc) = (
                    pos[a as usize],
                    pos[b as usize],
                    pos[f[(k + 2) % 3] as usize],
                );
                let e = pb - pa;
                let m = e.cross((pb - pa).cross(pc - pa));
                let l = m.length();
                if l > 0.0 && l.is_finite() {
                    let mm = m / l;
                    let q = Quadric::plane(mm, -mm.dot(pa), 10.0 * e.length_squared());
                    let q = Quadric(q.0, 0.0);
                    quad[a as usize] = quad[a as usize].add(&q);
                    quad[b as usize] = quad[b as usize].add(&q);
                }
            }
        }
        edges.extend(boundary_edges.iter().copied());
        edges.sort_unstable();
    }
    let (uv_of, uvs, uv_faces) = match (mesh.uvs(), mesh.uv_faces()) {
        (Some(uvs), Some(uvf)) => {
            let mut of = vec![u32::MAX - 1; nv];
            for (f, t) in faces.iter().zip(uvf) {
                for k in 0..3 {
                    let v = f[k] as usize;
                    if of[v] == u32::MAX - 1 {
                        of[v] = t[k];
                    } else if of[v] != t[k] {
                        of[v] = u32::MAX;
                    }
                }
            }
            // a UV shared by two vertices would be moved for both: treat as a seam
            let mut owner = vec![u32::MAX; uvs.len()];
            for v in 0..nv {
                let u = of[v];
                if u < u32::MAX - 1 {
                    if owner[u as usize] == u32::MAX {
                        owner[u as usize] = v as u32;
                    } else {
                        of[v] = u32::MAX;
                        let o = owner[u as usize] as usize;
                        of[o] = u32::MAX;
                    }
                }
            }
            (Some(of), uvs.to_vec(), Some(uvf.to_vec()))
        }
        _ => (None, Vec::new(), None),
    };
    let seam = |v: usize| uv_of.as_ref().is_some_and(|u| u[v] == u32::MAX);
    let locked_vertices = (0..nv).filter(|&v| locked[v] || seam(v)).count();
    let seam_vertices = (0..nv).filter(|&v| seam(v)).count();
    let boundary_vertices = boundary.iter().filter(|&&b| b).count();
    let non_manifold_vertices = non_manifold.iter().filter(|&&b| b).count();
    let mut st = State {
        pos,
        alive: vec![true; faces.len()],
        faces,
        vfaces,
        quad,
        locked,
        boundary: if free { boundary } else { vec![false; nv] },
        version: vec![0; nv],
        uv_of,
        uvs,
        uv_faces,
    };
    let entries: Vec<Entry> = edges.iter().filter_map(|&(a, b)| st.entry(a, b)).collect();
    let never = edges.len() - entries.len();
    let mut heap = Heap4::from_vec(entries);
    let mut n_faces = st.faces.len();
    let mut report = DecimateReport {
        faces_before: n_faces,
        locked_vertices,
        boundary_vertices,
        non_manifold_vertices,
        seam_vertices,
        refused_locked: never,
        stop: Stop::NoCollapse,
        ..Default::default()
    };
    let (mut na, mut nb) = (Vec::new(), Vec::new());
    loop {
        if n_faces <= target.max(4) {
            report.stop = Stop::Target;
            break;
        }
        let Some(e) = heap.pop() else { break };
        if st.version[e.a as usize] != e.va || st.version[e.b as usize] != e.vb {
            continue;
        }
        if max_error.is_some_and(|m| e.err > m) {
            report.stop = Stop::MaxError;
            break;
        }
        let (p, err) = st.placement(e.a, e.b);
        let before = st.vfaces[e.a as usize].len() + st.vfaces[e.b as usize].len();
        let keep = match st.collapse(e.a, e.b, p, &mut na, &mut nb) {
            Ok(k) => k,
            Err(r) => {
                match r {
                    Refusal::Link => report.refused_link += 1,
                    Refusal::Flip => report.refused_flip += 1,
                    Refusal::Locked => report.refused_locked += 1,
                }
                continue;
            }
        };
        // the faces the collapse removed: those of both ends less those of the kept one
        let removed = before - st.vfaces[keep as usize].len();
        n_faces -= removed / 2;
        report.collapses += 1;
        report.max_error = report.max_error.max(err);
        let mut nbrs = Vec::new();
        st.neighbours(keep, &mut nbrs);
        for &o in &nbrs {
            st.push(&mut heap, keep, o);
        }
    }
    // compact
    let mut remap = vec![u32::MAX; nv];
    let mut vertices = Vec::new();
    let mut faces = Vec::with_capacity(n_faces);
    let mut kept_faces = Vec::with_capacity(n_faces);
    for (fi, f) in st.faces.iter().enumerate() {
        if !st.alive[fi] {
            continue;
        }
        kept_faces.push(fi);
        faces.push(f.map(|v| {
            if remap[v as usize] == u32::MAX {
                remap[v as usize] = vertices.len() as u32;
                let p = st.pos[v as usize];
                vertices.push([p.x as f32, p.y as f32, p.z as f32]);
            }
            remap[v as usize]
        }));
    }
    let src = mesh.parts();
    let (uvs, uv_faces) = match st.uv_faces {
        Some(uf) => {
            let used: Vec<[u32; 3]> = kept_faces.iter().map(|&f| uf[f]).collect();
            let mut uremap = vec![u32::MAX; st.uvs.len()];
            let mut nuv = Vec::new();
            let used = used
                .iter()
                .map(|t| {
                    t.map(|u| {
                        if uremap[u as usize] == u32::MAX {
                            uremap[u as usize] = nuv.len() as u32;
                            nuv.push(st.uvs[u as usize]);
                        }
                        uremap[u as usize]
                    })
                })
                .collect();
            (Some(nuv), Some(used))
        }
        None => (None, None),
    };
    report.faces_after = faces.len();
    let parts = TriMeshParts {
        vertices,
        faces,
        uvs,
        uv_faces,
        face_groups: src
            .face_groups
            .as_ref()
            .map(|g| kept_faces.iter().map(|&f| g[f]).collect()),
        group_names: src.group_names.clone(),
        attributes: Default::default(),
        material_library: src.material_library.clone(),
        material_name: src.material_name.clone(),
        texture: src.texture.clone(),
    };
    Ok((TriMesh::from_parts(parts)?, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Topology;

    #[test]
    fn the_four_ary_heap_pops_greatest_first_like_the_binary_heap() {
        let mut x = 0x9e37_79b9_u64;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x % 1000
        };
        let start: Vec<u64> = (0..777).map(|_| next()).collect();
        let mut ours = Heap4::from_vec(start.clone());
        let mut std_heap = std::collections::BinaryHeap::from(start);
        for round in 0..2000 {
            if round % 3 == 0 {
                let v = next();
                ours.push(v);
                std_heap.push(v);
            } else {
                assert_eq!(ours.pop(), std_heap.pop());
            }
        }
        while let Some(v) = std_heap.pop() {
            assert_eq!(ours.pop(), Some(v));
        }
        assert_eq!(ours.pop(), None);
    }

    /// A UV sphere: `n` rings × `2n` segments (poles as single vertices).
    fn sphere(n: usize) -> TriMesh {
        let mut v = vec![[0.0, 0.0, 1.0f32]];
        let m = 2 * n;
        for i in 1..n {
            let th = std::f64::consts::PI * i as f64 / n as f64;
            for j in 0..m {
                let ph = 2.0 * std::f64::consts::PI * j as f64 / m as f64;
                v.push([
                    (th.sin() * ph.cos()) as f32,
                    (th.sin() * ph.sin()) as f32,
                    th.cos() as f32,
                ]);
            }
        }
        v.push([0.0, 0.0, -1.0]);
        let last = (v.len() - 1) as u32;
        let ring = |i: usize, j: usize| (1 + (i - 1) * m + j % m) as u32;
        let mut f = Vec::new();
        for j in 0..m {
            f.push([0, ring(1, j), ring(1, j + 1)]);
            f.push([last, ring(n - 1, j + 1), ring(n - 1, j)]);
        }
        for i in 1..n - 1 {
            for j in 0..m {
                f.push([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)]);
                f.push([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]);
            }
        }
        TriMesh::new(v, f).unwrap()
    }

    #[test]
    fn closed_sphere_stays_closed_and_near() {
        let m = sphere(40);
        let (d, rep) = decimate(&m, Some(500), None).unwrap();
        assert!(d.n_faces() <= 500 && d.n_faces() >= 490, "{}", d.n_faces());
        let t = Topology::new(d.n_vertices(), d.faces());
        assert!(t.is_watertight() && t.is_consistently_oriented() && t.components == 1);
        for p in d.vertices() {
            let r = (p[0] as f64).hypot(p[1] as f64).hypot(p[2] as f64);
            assert!((r - 1.0).abs() < 0.02, "{r}");
        }
        assert!(rep.max_error < 0.02);
        assert!((d.signed_volume() - m.signed_volume()).abs() < 0.03 * m.signed_volume());
    }

    #[test]
    fn open_boundary_is_kept_and_error_bound_stops() {
        // a flat grid with a bump: its boundary must survive unchanged
        let n = 30;
        let mut v = Vec::new();
        for y in 0..=n {
            for x in 0..=n {
                let (fx, fy) = (x as f32 / n as f32, y as f32 / n as f32);
                v.push([
                    fx,
                    fy,
                    0.1 * (-(((fx - 0.5).powi(2) + (fy - 0.5).powi(2)) * 20.0)).exp(),
                ]);
            }
        }
        let mut f = Vec::new();
        let id = |x: usize, y: usize| (y * (n + 1) + x) as u32;
        for y in 0..n {
            for x in 0..n {
                f.push([id(x, y), id(x + 1, y), id(x + 1, y + 1)]);
                f.push([id(x, y), id(x + 1, y + 1), id(x, y + 1)]);
            }
        }
        let uvs: Vec<[f32; 2]> = v.iter().map(|p| [p[0], p[1]]).collect();
        let m = TriMesh::from_parts(TriMeshParts {
            vertices: v.clone(),
            faces: f.clone(),
            uvs: Some(uvs),
            uv_faces: Some(f.clone()),
            ..Default::default()
        })
        .unwrap();
        let before = Topology::new(m.n_vertices(), m.faces());
        let (d, rep) = decimate(&m, Some(200), None).unwrap();
        let after = Topology::new(d.n_vertices(), d.faces());
        assert_eq!(after.boundary_edges, before.boundary_edges);
        assert!(after.non_manifold_edges.is_empty() && after.is_consistently_oriented());
        assert_eq!(rep.locked_vertices, 4 * n);
        // UVs still map x, y (a planar parameterisation survives interpolation up to
        // the height field's slope)
        let (uv, uvf) = (d.uvs().unwrap(), d.uv_faces().unwrap());
        for (fc, tc) in d.faces().iter().zip(uvf) {
            for k in 0..3 {
                let p = d.vertices()[fc[k] as usize];
                let t = uv[tc[k] as usize];
                assert!((p[0] - t[0]).abs() < 0.05 && (p[1] - t[1]).abs() < 0.05);
            }
        }
        let (e, rep2) = decimate(&m, None, Some(1e-4)).unwrap();
        assert!(rep2.max_error <= 1e-4 && e.n_faces() < m.n_faces());
        assert!(decimate(&m, None, None).is_err());
    }
}
