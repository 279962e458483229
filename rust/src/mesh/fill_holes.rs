//! Hole filling: each boundary loop under a size limit closed by a constrained
//! Delaunay triangulation of its projection, refined to the density of the mesh
//! around it and faired so that it meets the surface smoothly.
//!
//! Based on: Liepa 2003, "Filling holes in meshes" (triangulate the loop, refine to
//! the boundary's edge lengths, fair with a bi-Laplacian with the surrounding mesh
//! fixed), with the triangulation step done as a constrained Delaunay triangulation
//! of a planar image of the loop instead of Liepa's minimum-weight dynamic programme:
//!
//! 1. the loop projected on the plane of its vector area (Newell's normal, the plane
//!    on which the loop encloses the most area); when that image is not a simple
//!    polygon, or its fill folds, the loop mapped to a circle by arc length (the
//!    boundary of a harmonic parameterisation of a disc: a convex polygon, so always
//!    simple);
//! 2. spade's constrained Delaunay triangulation of the image, refined until no
//!    triangle is larger than an equilateral one of the mean edge length around the
//!    loop, the loop's edges kept whole (see [`crate::geometry::triangulate`]);
//! 3. interior vertices placed by the projection's inverse (the plane) or by the
//!    harmonic map (the circle), then faired: the discrete bi-Laplacian energy
//!    `Σ_j |L x_j|² / d_j` over the fill's vertices and the loop (L the umbrella
//!    operator with uniform weights, d_j the valence) is minimised with the loop and
//!    its one-ring in the mesh fixed, by conjugate gradients (f64). Fixing the ring
//!    makes the fill meet the surface with a continuous tangent plane, not just
//!    touch it.
//!
//! A fill is accepted only when no triangle of it is degenerate, no two edge-adjacent
//! triangles (in the fill, or across the loop with the mesh's own faces) face more
//! than 90° apart, and no new edge repeats one the mesh already has. Loops through a
//! non-manifold vertex (one with two boundary passes), pinched loops and loops
//! whose both images fold are left open and counted, never closed with folded
//! triangles. Loops are filled in parallel, each by itself: the output is the same
//! for any thread count.

use std::collections::HashMap;

use rayon::prelude::*;

use super::holes::boundary_edges;
use super::topology::boundary_walks;
use super::{TriMesh, VertexFaces};
use crate::error::{Error, Result};
use crate::geometry::triangulate::triangulate_polygon;
use crate::math::{dv, to_f32, DVec3};

/// Which holes [`fill_holes`] fills, and whether it fairs them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FillOptions {
    /// fill loops of at most this many edges (`None`: any number)
    pub max_edges: Option<usize>,
    /// fill loops whose diameter (largest distance between two of their vertices) is
    /// at most this (`None`: any)
    pub max_diameter: Option<f64>,
    /// fair the fill (bi-Laplacian, meeting the surface with a continuous tangent
    /// plane); without it the interior is the harmonic (membrane) surface spanning
    /// the loop, which meets the surface at an angle
    pub fair: bool,
}

impl Default for FillOptions {
    fn default() -> Self {
        FillOptions {
            max_edges: None,
            max_diameter: None,
            fair: true,
        }
    }
}

/// What became of one boundary loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HoleStatus {
    /// closed
    Filled,
    /// over `max_edges` or `max_diameter`: left open
    TooLarge,
    /// through a non-manifold vertex or edge, or visiting a vertex twice: left open
    NonManifold,
    /// neither the plane image nor the circle gave a fill without folds: left open
    CannotParameterise,
}

/// The planar image a fill was triangulated on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Projection {
    /// the loop's best-fit (vector-area) plane
    Plane,
    /// the loop mapped to a circle by arc length, interior by the harmonic map
    Circle,
}

/// The report of one boundary loop.
#[derive(Debug, Clone, PartialEq)]
pub struct HoleReport {
    /// boundary edges of the loop
    pub edges: usize,
    /// the loop's first vertex (its least boundary edge starts there)
    pub first_vertex: u32,
    /// length of the loop
    pub perimeter: f64,
    /// largest distance between two of its vertices
    pub diameter: f64,
    /// filled or why not
    pub status: HoleStatus,
    /// the image the fill was made on (`None` when not filled)
    pub projection: Option<Projection>,
    /// vertices the fill added
    pub new_vertices: usize,
    /// triangles the fill added
    pub triangles: usize,
    /// area of the fill
    pub area: f64,
    /// relative residual `|b − A x| / |b|` of the fairing system at the end (0: no
    /// interior vertex; NaN: not faired)
    pub residual: f64,
}

/// Fairing stops at this relative residual (or after [`MAX_ITERATIONS`]).
const TOLERANCE: f64 = 1e-9;
/// Conjugate-gradient iterations at most per solve.
const MAX_ITERATIONS: usize = 20_000;
/// Interior vertices refinement may add to one hole at most.
const MAX_NEW_VERTICES: usize = 200_000;

/// `mesh` with its boundary loops within `opts` closed, and a report per loop (in
/// the order of their least boundary edge). New vertices follow the mesh's (hole by
/// hole), new faces follow its faces; the result has vertices and faces only (UVs,
/// groups and attributes are not carried: the fill has no values for them).
///
/// Errors: `max_diameter` not a positive number.
pub fn fill_holes(mesh: &TriMesh, opts: &FillOptions) -> Result<(TriMesh, Vec<HoleReport>)> {
    if let Some(d) = opts.max_diameter {
        if d.is_nan() || d <= 0.0 {
            return Err(Error::invalid(format!(
                "max_diameter must be a positive length (or None for any), got {d}"
            )));
        }
    }
    let (vs, fs) = (mesh.vertices(), mesh.faces());
    let vf = VertexFaces::new(vs.len(), fs);
    let loops = boundary_loops(fs, &vf);
    let results: Vec<(HoleReport, Option<Fill>)> = loops
        .par_iter()
        .map(|l| fill_one(vs, fs, &vf, l, opts))
        .collect();
    let mut vertices = vs.to_vec();
    let mut faces = fs.to_vec();
    let mut reports = Vec::with_capacity(results.len());
    for ((rep, fill), l) in results.into_iter().zip(&loops) {
        if let Some(fill) = fill {
            let base = vertices.len() as u32;
            let n = l.vertices.len() as u32;
            vertices.extend(fill.positions[n as usize..].iter().map(|&p| to_f32(p)));
            faces.extend(fill.triangles.iter().map(|t| {
                t.map(|i| {
                    if i < n {
                        l.vertices[i as usize]
                    } else {
                        base + i - n
                    }
                })
            }));
        }
        reports.push(rep);
    }
    Ok((TriMesh::new(vertices, faces)?, reports))
}

/// A boundary walk: its vertices in the faces' direction, and whether it can be
/// filled at all (closed, no vertex twice, every vertex on one boundary pass).
struct BoundaryLoop {
    vertices: Vec<u32>,
    manifold: bool,
}

/// The boundary walks of `faces` (vertex→corner table `vf`).
fn boundary_loops(faces: &[[u32; 3]], vf: &VertexFaces) -> Vec<BoundaryLoop> {
    let edges = boundary_edges(faces, vf);
    // boundary passes per vertex: more than one out (or in) is a non-manifold vertex
    let mut out = vec![0u8; vf.n_vertices()];
    let mut inc = vec![0u8; vf.n_vertices()];
    for &(a, b) in &edges {
        out[a as usize] = out[a as usize].saturating_add(1);
        inc[b as usize] = inc[b as usize].saturating_add(1);
    }
    let mut loops = Vec::new();
    boundary_walks(&edges, |chain, closed, _| {
        let mut sorted = chain.to_vec();
        sorted.sort_unstable();
        let manifold = closed
            && chain.len() >= 3
            && sorted.windows(2).all(|w| w[0] != w[1])
            && chain
                .iter()
                .all(|&v| out[v as usize] == 1 && inc[v as usize] == 1);
        loops.push(BoundaryLoop {
            vertices: chain.to_vec(),
            manifold,
        });
    });
    loops
}

/// A hole's fill in the loop's local numbering: `0..n` the loop's vertices, `n..`
/// the new ones.
struct Fill {
    /// #(n+m)×3, the loop's own first
    positions: Vec<DVec3>,
    /// wound like the faces around the hole
    triangles: Vec<[u32; 3]>,
}

/// What the mesh around a loop is: each loop vertex's neighbours in the mesh, the
/// normal of the mesh face on each loop edge, and the mean length of the mesh edges
/// at the loop's vertices (the density the fill is refined to).
struct Surround {
    neighbours: Vec<Vec<u32>>,
    edge_normals: Vec<DVec3>,
    mean_edge: f64,
}

fn surround(vs: &[[f32; 3]], fs: &[[u32; 3]], vf: &VertexFaces, l: &[u32]) -> Surround {
    let n = l.len();
    let corner = |c: u32, k: usize| fs[c as usize / 3][(c as usize % 3 + k) % 3];
    let mut neighbours = Vec::with_capacity(n);
    let mut edge_normals = Vec::with_capacity(n);
    let (mut sum, mut count) = (0.0, 0usize);
    for i in 0..n {
        let (a, b) = (l[i], l[(i + 1) % n]);
        let mut nb: Vec<u32> = Vec::new();
        let mut normal = DVec3::ZERO;
        for &c in vf.corners(a as usize) {
            let (p, q) = (corner(c, 1), corner(c, 2));
            nb.push(p);
            nb.push(q);
            if p == b {
                let [x, y, z] = fs[c as usize / 3].map(|v| dv(vs[v as usize]));
                normal = (y - x).cross(z - x);
            }
        }
        nb.sort_unstable();
        nb.dedup();
        nb.retain(|&v| v != a);
        for &v in &nb {
            sum += (dv(vs[v as usize]) - dv(vs[a as usize])).length();
            count += 1;
        }
        neighbours.push(nb);
        edge_normals.push(normal);
    }
    Surround {
        neighbours,
        edge_normals,
        mean_edge: if count > 0 { sum / count as f64 } else { 0.0 },
    }
}

/// Largest distance between two of `p` (exact up to a few thousand points, else the
/// bounding box's diagonal, an upper bound within √3).
fn diameter(p: &[DVec3]) -> f64 {
    if p.len() <= 4096 {
        let mut d2: f64 = 0.0;
        for i in 0..p.len() {
            for j in i + 1..p.len() {
                d2 = d2.max(p[i].distance_squared(p[j]));
            }
        }
        return d2.sqrt();
    }
    let lo = p.iter().fold(DVec3::splat(f64::INFINITY), |a, &b| a.min(b));
    let hi = p
        .iter()
        .fold(DVec3::splat(f64::NEG_INFINITY), |a, &b| a.max(b));
    (hi - lo).length()
}

fn fill_one(
    vs: &[[f32; 3]],
    fs: &[[u32; 3]],
    vf: &VertexFaces,
    l: &BoundaryLoop,
    opts: &FillOptions,
) -> (HoleReport, Option<Fill>) {
    let p: Vec<DVec3> = l.vertices.iter().map(|&v| dv(vs[v as usize])).collect();
    let n = p.len();
    let closed_edges = if l.manifold { n } else { n.saturating_sub(1) };
    let perimeter: f64 = (0..closed_edges)
        .map(|i| p[i].distance(p[(i + 1) % n]))
        .sum();
    let mut rep = HoleReport {
        edges: closed_edges,
        first_vertex: l.vertices[0],
        perimeter,
        diameter: 0.0,
        status: HoleStatus::NonManifold,
        projection: None,
        new_vertices: 0,
        triangles: 0,
        area: 0.0,
        residual: f64::NAN,
    };
    rep.diameter = diameter(&p);
    if opts.max_edges.is_some_and(|m| n > m)
        || opts
            .max_diameter
            .is_some_and(|d| rep.diameter.is_nan() || rep.diameter > d)
    {
        rep.status = HoleStatus::TooLarge;
        return (rep, None);
    }
    if !l.manifold {
        return (rep, None);
    }
    let s = surround(vs, fs, vf, &l.vertices);
    let ring = |g: u32| dv(vs[g as usize]);
    match fill_loop(&p, &l.vertices, &s, &ring, true, opts.fair, true) {
        Some((fill, projection, residual)) => {
            rep.status = HoleStatus::Filled;
            rep.projection = Some(projection);
            rep.new_vertices = fill.positions.len() - n;
            rep.triangles = fill.triangles.len();
            rep.area = fill
                .triangles
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|i| fill.positions[i as usize]);
                    0.5 * (b - a).cross(c - a).length()
                })
                .sum();
            rep.residual = residual;
            (rep, Some(fill))
        }
        None => {
            rep.status = HoleStatus::CannotParameterise;
            (rep, None)
        }
    }
}

/// The triangles closing the simple loop `l` (global vertex ids, in the direction the
/// faces traverse it) over the loop's own vertices only, or `None` when neither image
/// of the loop gives a triangulation without folds. Used to close a sensor patch's
/// dropouts before fusion ([`super::small_hole_fills`]).
pub(crate) fn close_loop_without_new_vertices(
    vs: &[[f32; 3]],
    fs: &[[u32; 3]],
    vf: &VertexFaces,
    l: &[u32],
) -> Option<Vec<[u32; 3]>> {
    let p: Vec<DVec3> = l.iter().map(|&v| dv(vs[v as usize])).collect();
    let s = surround(vs, fs, vf, l);
    let ring = |g: u32| dv(vs[g as usize]);
    // (a dropout of a range patch is where the surface turns away from the sensor:
    // the patch meets its fill steeply there by its own geometry; only folds within
    // the fill, the fan's failure, refuse it)
    let (fill, _, _) = fill_loop(&p, l, &s, &ring, false, false, false)?;
    Some(
        fill.triangles
            .iter()
            .map(|t| t.map(|i| l[i as usize]))
            .collect(),
    )
}

/// Fill the loop at positions `p` (global ids `ids`): on the plane image, else on the
/// circle; refined when `refine`; the interior placed by the bi-Laplacian when
/// `fair`, else by the harmonic map. The fill, its image and the
/// fairing residual.
fn fill_loop(
    p: &[DVec3],
    ids: &[u32],
    s: &Surround,
    ring: &dyn Fn(u32) -> DVec3,
    refine: bool,
    fair: bool,
    rim: bool,
) -> Option<(Fill, Projection, f64)> {
    let n = p.len();
    let max_area = (refine && s.mean_edge > 0.0).then(|| 3f64.sqrt() / 4.0 * s.mean_edge.powi(2));
    // the plane of the loop's vector area
    let centre = p.iter().sum::<DVec3>() / n as f64;
    let normal: DVec3 = (0..n)
        .map(|i| (p[i] - centre).cross(p[(i + 1) % n] - centre))
        .sum();
    if normal.length() > 0.0 {
        let w = normal.normalize();
        let u = w.any_orthonormal_vector();
        let v = w.cross(u);
        let image: Vec<[f64; 2]> = p
            .iter()
            .map(|&q| [(q - centre).dot(u), (q - centre).dot(v)])
            .collect();
        if let Some(t) = triangulate_polygon(&image, max_area, MAX_NEW_VERTICES) {
            let mut positions = p.to_vec();
            positions.extend(t.points[n..].iter().map(|q| centre + q[0] * u + q[1] * v));
            let mut fill = Fill {
                positions,
                triangles: wound(&t.triangles),
            };
            // unfaired, the interior is the membrane (harmonic) surface on the loop:
            // left on the plane, the triangles at a curved loop would stand steep
            let residual = fairing(&mut fill, ids, s, ring, !fair);
            let residual = if fair { residual } else { f64::NAN };
            if !folds(&fill, ids, s, rim) {
                return Some((fill, Projection::Plane, residual));
            }
        }
    }
    // the circle of the loop's perimeter, vertices at their arc length
    let perimeter: f64 = (0..n).map(|i| p[i].distance(p[(i + 1) % n])).sum();
    if perimeter.is_nan() || perimeter <= 0.0 {
        return None;
    }
    let r = perimeter / std::f64::consts::TAU;
    let mut arc = 0.0;
    let image: Vec<[f64; 2]> = (0..n)
        .map(|i| {
            let a = arc / r;
            arc += p[i].distance(p[(i + 1) % n]);
            [r * a.cos(), r * a.sin()]
        })
        .collect();
    let t = triangulate_polygon(&image, max_area, MAX_NEW_VERTICES)?;
    let mut positions = p.to_vec();
    positions.resize(t.points.len(), centre);
    let mut fill = Fill {
        positions,
        triangles: wound(&t.triangles),
    };
    // the harmonic map places the interior; fairing then bends it
    let residual = fairing(&mut fill, ids, s, ring, !fair);
    let residual = if fair { residual } else { f64::NAN };
    (!folds(&fill, ids, s, rim)).then_some((fill, Projection::Circle, residual))
}

/// Counter-clockwise image triangles wound against the loop (the loop runs the way
/// its faces traverse it, counter-clockwise about the image's normal; a fill face
/// must traverse each loop edge the other way).
fn wound(t: &[[u32; 3]]) -> Vec<[u32; 3]> {
    t.iter().map(|&[a, b, c]| [a, c, b]).collect()
}

/// Whether the fill is not acceptable: a degenerate triangle, two edge-adjacent
/// triangles (fill–fill, or fill–mesh across the loop) facing more than 90° apart,
/// (only when `rim`), or a new edge between two loop vertices that the mesh already
/// joins.
fn folds(fill: &Fill, ids: &[u32], s: &Surround, rim: bool) -> bool {
    let n = ids.len() as u32;
    let pos = &fill.positions;
    let normals: Vec<DVec3> = fill
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| pos[i as usize]);
            (b - a).cross(c - a)
        })
        .collect();
    let tiny = 1e-12 * s.mean_edge.max(f64::MIN_POSITIVE).powi(2);
    if normals
        .iter()
        .any(|m| m.length().is_nan() || m.length() <= tiny)
    {
        return true;
    }
    let mut edge: HashMap<(u32, u32), usize> = HashMap::with_capacity(3 * normals.len());
    for (k, t) in fill.triangles.iter().enumerate() {
        for j in 0..3 {
            if edge.insert((t[j], t[(j + 1) % 3]), k).is_some() {
                return true; // an edge twice in one direction
            }
        }
    }
    for (&(a, b), &k) in &edge {
        if let Some(&o) = edge.get(&(b, a)) {
            if normals[k].dot(normals[o]) < 0.0 {
                return true;
            }
        } else if rim && a < n && b < n {
            // on the loop: the fill runs loop edge b → a against the mesh's a → b …
            if (a + 1) % n == b || a == (b + 1) % n {
                let i = if (b + 1) % n == a { b } else { a };
                if normals[k].dot(s.edge_normals[i as usize]) < 0.0 {
                    return true;
                }
            }
        }
        // … and a chord between loop vertices must be new to the mesh
        if a < n
            && b < n
            && (a + 1) % n != b
            && (b + 1) % n != a
            && s.neighbours[a as usize]
                .binary_search(&ids[b as usize])
                .is_ok()
        {
            return true;
        }
    }
    false
}

/// Place the fill's interior vertices: the harmonic map of the loop (when
/// `harmonic_only`), or the bi-Laplacian fairing with the loop and its ring in the
/// mesh fixed, from the harmonic map (circle image) or the current positions. Returns
/// the final relative residual (0 with no interior vertex).
fn fairing(
    fill: &mut Fill,
    ids: &[u32],
    s: &Surround,
    ring: &dyn Fn(u32) -> DVec3,
    harmonic_only: bool,
) -> f64 {
    let n = ids.len();
    let m = fill.positions.len() - n;
    if m == 0 {
        return 0.0;
    }
    // local graph: 0..n the loop, n..n+m the interior, then the mesh ring
    let mut at: HashMap<u32, u32> = ids
        .iter()
        .enumerate()
        .map(|(i, &g)| (g, i as u32))
        .collect();
    let mut nb: Vec<Vec<u32>> = vec![Vec::new(); n + m];
    for t in &fill.triangles {
        for j in 0..3 {
            let (a, b) = (t[j], t[(j + 1) % 3]);
            nb[a as usize].push(b);
            nb[b as usize].push(a);
        }
    }
    let mut x: Vec<DVec3> = fill.positions.clone();
    for i in 0..n {
        for &g in &s.neighbours[i] {
            let k = *at.entry(g).or_insert_with(|| {
                x.push(ring(g));
                (x.len() - 1) as u32
            });
            nb[i].push(k);
        }
    }
    for l in &mut nb {
        l.sort_unstable();
        l.dedup();
    }
    let deg: Vec<f64> = nb.iter().map(|l| l.len() as f64).collect();
    let interior = n..n + m;
    let unk = |k: u32| interior.contains(&(k as usize));

    // the harmonic map first when the interior has no position yet
    let need_harmonic = harmonic_only || fill.positions[n..].iter().all(|&q| q == x[n]);
    let mut residual = 0.0;
    if need_harmonic {
        // (D − A)_II x_I = A_IB x_B
        let apply = |xi: &[DVec3], out: &mut [DVec3]| {
            for i in 0..m {
                let mut acc = deg[n + i] * xi[i];
                for &k in &nb[n + i] {
                    if unk(k) {
                        acc -= xi[k as usize - n];
                    }
                }
                out[i] = acc;
            }
        };
        let b: Vec<DVec3> = (0..m)
            .map(|i| {
                nb[n + i]
                    .iter()
                    .filter(|&&k| !unk(k))
                    .map(|&k| x[k as usize])
                    .sum()
            })
            .collect();
        let diag: Vec<f64> = (0..m).map(|i| deg[n + i]).collect();
        let mut xi = x[n..n + m].to_vec();
        residual = conjugate_gradients(&apply, &diag, &b, &mut xi);
        x[n..n + m].copy_from_slice(&xi);
    }
    if !harmonic_only {
        // minimise Σ_{j ∈ loop ∪ interior} |(L x)_j|² / d_j over the interior
        let rows = n + m;
        let w: Vec<f64> = deg[..rows].iter().map(|&d| 1.0 / d.max(1.0)).collect();
        let lap = |xs: &dyn Fn(u32) -> DVec3, j: usize| -> DVec3 {
            nb[j].iter().map(|&k| xs(k)).sum::<DVec3>() - deg[j] * xs(j as u32)
        };
        let lt = |y: &[DVec3], i: usize| -> DVec3 {
            let mut acc = -deg[i] * w[i] * y[i];
            for &k in &nb[i] {
                if (k as usize) < rows {
                    acc += w[k as usize] * y[k as usize];
                }
            }
            acc
        };
        let mut y = vec![DVec3::ZERO; rows];
        // right-hand side: −A applied to the fixed part (interior at 0)
        let fixed = |k: u32| if unk(k) { DVec3::ZERO } else { x[k as usize] };
        for j in 0..rows {
            y[j] = lap(&fixed, j);
        }
        let b: Vec<DVec3> = (0..m).map(|i| -lt(&y, n + i)).collect();
        let diag: Vec<f64> = (0..m)
            .map(|i| {
                let j = n + i;
                w[j] * deg[j] * deg[j]
                    + nb[j]
                        .iter()
                        .filter(|&&k| (k as usize) < rows)
                        .map(|&k| w[k as usize])
                        .sum::<f64>()
            })
            .collect();
        let y = std::cell::RefCell::new(y);
        let apply = |xi: &[DVec3], out: &mut [DVec3]| {
            let mut y = y.borrow_mut();
            let var = |k: u32| {
                if unk(k) {
                    xi[k as usize - n]
                } else {
                    DVec3::ZERO
                }
            };
            for j in 0..rows {
                y[j] = lap(&var, j);
            }
            for i in 0..m {
                out[i] = lt(&y, n + i);
            }
        };
        let mut xi = x[n..n + m].to_vec();
        residual = conjugate_gradients(&apply, &diag, &b, &mut xi);
        x[n..n + m].copy_from_slice(&xi);
    }
    fill.positions[n..].copy_from_slice(&x[n..n + m]);
    residual
}

/// Solve `A x = b` (A symmetric positive definite, applied by `apply`, its diagonal
/// `diag`) for three right-hand sides at once (the coordinates, each with its own
/// step), by Jacobi-preconditioned conjugate gradients from `x`. Returns the relative
/// residual `|b − A x| / |b|` at the end.
fn conjugate_gradients(
    apply: &dyn Fn(&[DVec3], &mut [DVec3]),
    diag: &[f64],
    b: &[DVec3],
    x: &mut [DVec3],
) -> f64 {
    let m = b.len();
    let dot = |a: &[DVec3], c: &[DVec3]| -> DVec3 { a.iter().zip(c).map(|(p, q)| *p * *q).sum() };
    let norm = |a: &[DVec3]| a.iter().map(|v| v.length_squared()).sum::<f64>().sqrt();
    let bn = norm(b).max(f64::MIN_POSITIVE);
    let mut ax = vec![DVec3::ZERO; m];
    apply(x, &mut ax);
    let mut r: Vec<DVec3> = b.iter().zip(&ax).map(|(p, q)| *p - *q).collect();
    let mut z: Vec<DVec3> = r.iter().zip(diag).map(|(v, d)| *v / *d).collect();
    let mut d = z.clone();
    let mut rz = dot(&r, &z);
    let mut q = vec![DVec3::ZERO; m];
    for _ in 0..MAX_ITERATIONS {
        if norm(&r) <= TOLERANCE * bn {
            break;
        }
        apply(&d, &mut q);
        let dq = dot(&d, &q);
        // a coordinate already solved has rz = 0: its step stays 0
        let alpha = DVec3::select(dq.cmpgt(DVec3::ZERO), rz / dq, DVec3::ZERO);
        for i in 0..m {
            x[i] += alpha * d[i];
            r[i] -= alpha * q[i];
            z[i] = r[i] / diag[i];
        }
        let rz_new = dot(&r, &z);
        let beta = DVec3::select(rz.cmpgt(DVec3::ZERO), rz_new / rz, DVec3::ZERO);
        rz = rz_new;
        for i in 0..m {
            d[i] = z[i] + beta * d[i];
        }
    }
    apply(x, &mut ax);
    norm(&b.iter().zip(&ax).map(|(p, q)| *p - *q).collect::<Vec<_>>()) / bn
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::point_to_surface::tests::icosphere;
    use crate::mesh::{face_normals, Topology};

    /// `mesh` without the faces whose centroid `cut` selects (vertices kept).
    fn cut(mesh: &TriMesh, cut: impl Fn(DVec3) -> bool) -> TriMesh {
        let vs = mesh.vertices();
        let faces = mesh
            .faces()
            .iter()
            .filter(|f| !cut(f.iter().map(|&v| dv(vs[v as usize])).sum::<DVec3>() / 3.0))
            .copied()
            .collect();
        TriMesh::new(vs.to_vec(), faces).unwrap()
    }

    /// Polar coordinates of `p` in the tangent plane of the unit sphere at `d` (`None`
    /// on the far side).
    fn tangent(p: DVec3, d: DVec3) -> Option<(f64, f64)> {
        let d = d.normalize();
        if p.dot(d) <= 0.0 {
            return None;
        }
        let u = d.any_orthonormal_vector();
        let v = d.cross(u);
        let q = p / p.dot(d);
        Some(((q - d).length(), (q - d).dot(v).atan2((q - d).dot(u))))
    }

    /// The smallest cosine between the normals of two edge-adjacent faces.
    fn worst_dihedral(m: &TriMesh, only: impl Fn(usize) -> bool) -> f64 {
        let nf = face_normals(m.vertices(), m.faces());
        let mut at: HashMap<(u32, u32), usize> = HashMap::new();
        for (k, f) in m.faces().iter().enumerate() {
            for j in 0..3 {
                at.insert((f[j], f[(j + 1) % 3]), k);
            }
        }
        let mut worst: f64 = 1.0;
        for (&(a, b), &k) in &at {
            if let Some(&o) = at.get(&(b, a)) {
                if only(k) || only(o) {
                    worst = worst.min(dv(nf[k]).dot(dv(nf[o])));
                }
            }
        }
        worst
    }

    #[test]
    fn holes_in_a_sphere_close_watertight_without_folds_near_the_sphere() {
        let sphere = icosphere(1.0, 4);
        let d = [
            DVec3::new(1.0, 0.2, 0.1),
            DVec3::new(-0.3, 1.0, 0.2),
            DVec3::new(0.1, -0.2, -1.0),
        ];
        let holed = cut(&sphere, |c| {
            // round, star-shaped, elongated
            let round = tangent(c, d[0]).is_some_and(|(r, _)| r < 0.35);
            let star =
                tangent(c, d[1]).is_some_and(|(r, a)| r < 0.22 * (1.0 + 0.55 * (5.0 * a).cos()));
            let long = tangent(c, d[2]).is_some_and(|(r, a)| {
                let (x, y) = (r * a.cos(), r * a.sin());
                (x / 0.7).powi(2) + (y / 0.1).powi(2) < 1.0
            });
            // (the star is in tests/test_fill_holes.py: in this tangent basis its tips
            // pinch off a loop through a non-manifold vertex, rightly left open)
            let _ = star;
            round || long
        });
        let before = Topology::new(holed.n_vertices(), holed.faces());
        assert!(before.boundary_loops.len() >= 2);
        let (filled, rep) = fill_holes(&holed, &FillOptions::default()).unwrap();
        assert_eq!(rep.len(), before.boundary_loops.len());
        assert!(
            rep.iter().all(|r| r.status == HoleStatus::Filled),
            "{rep:#?}"
        );
        assert!(rep.iter().all(|r| r.residual < 1e-6), "{rep:#?}");
        let t = Topology::new(filled.n_vertices(), filled.faces());
        assert!(t.is_watertight() && t.is_consistently_oriented());
        assert_eq!(t.euler_characteristic, 2);
        let nf0 = holed.n_faces();
        // every new face faces outwards; no two adjacent faces fold
        let nf = face_normals(filled.vertices(), filled.faces());
        for (k, f) in filled.faces().iter().enumerate().skip(nf0) {
            let c: DVec3 = f.iter().map(|&v| dv(filled.vertices()[v as usize])).sum();
            assert!(dv(nf[k]).dot(c) > 0.0, "face {k} inverted");
        }
        let worst = worst_dihedral(&filled, |k| k >= nf0);
        assert!(worst > 0.8, "worst cosine between adjacent normals {worst}");
        // new vertices near the true sphere; the density of the mesh around
        let dev = filled.vertices()[holed.n_vertices()..]
            .iter()
            .map(|&p| (dv(p).length() - 1.0).abs())
            .fold(0.0, f64::max);
        eprintln!("largest distance to the sphere: {dev:.4} ({rep:#?})");
        assert!(dev < 0.02, "{dev}");
        // the fill restores the area cut away (the icosphere's own area, a little
        // under 4π: its flat faces lie inside the sphere)
        let area: f64 = rep.iter().map(|r| r.area).sum();
        assert!(
            (filled.area() - sphere.area()).abs() < 0.01 * sphere.area(),
            "filled {} vs sphere {} (fills {area})",
            filled.area(),
            sphere.area()
        );
        let added: usize = rep.iter().map(|r| r.new_vertices).sum();
        // the sphere had 2562 vertices: the holes are re-filled at about that density
        let ratio = (holed.n_vertices() + added) as f64 / 2562.0;
        assert!((0.8..1.25).contains(&ratio), "{ratio}");
    }

    #[test]
    fn one_thread_and_two_give_the_same_fill() {
        let sphere = icosphere(1.0, 3);
        let holed = cut(&sphere, |c| c.x > 0.8 || c.y < -0.85 || c.z.abs() < 0.05);
        let run = |k| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(k)
                .build()
                .unwrap()
                .install(|| fill_holes(&holed, &FillOptions::default()).unwrap())
        };
        let (a, ra) = run(1);
        let (b, rb) = run(2);
        assert_eq!(a.vertices(), b.vertices());
        assert_eq!(a.faces(), b.faces());
        assert_eq!(format!("{ra:?}"), format!("{rb:?}"));
    }

    /// The saddle `z = (x² − y²)/2` over `[−1, 1]²` (`n × n` vertices).
    fn saddle(n: u32) -> TriMesh {
        let s = |i: u32| -1.0 + 2.0 * i as f32 / (n - 1) as f32;
        let v = (0..n * n)
            .map(|k| {
                let (x, y) = (s(k % n), s(k / n));
                [x, y, (x * x - y * y) / 2.0]
            })
            .collect();
        let mut f = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let a = j * n + i;
                f.push([a, a + 1, a + n + 1]);
                f.push([a, a + n + 1, a + n]);
            }
        }
        TriMesh::new(v, f).unwrap()
    }

    #[test]
    fn a_hole_on_a_saddle_follows_the_saddle_and_the_limits_keep_the_rim_open() {
        let holed = cut(&saddle(41), |c| {
            let (x, y) = (c.x - 0.1, c.y + 0.05);
            (x * x + y * y).sqrt() < 0.45 * (1.0 + 0.3 * (3.0 * y.atan2(x)).cos())
        });
        let opts = FillOptions {
            max_diameter: Some(1.5),
            ..FillOptions::default()
        };
        let (filled, rep) = fill_holes(&holed, &opts).unwrap();
        let status: Vec<_> = rep.iter().map(|r| r.status).collect();
        assert_eq!(status.len(), 2);
        assert!(status.contains(&HoleStatus::Filled) && status.contains(&HoleStatus::TooLarge));
        let t = Topology::new(filled.n_vertices(), filled.faces());
        assert_eq!(t.boundary_loops.len(), 1, "the rim");
        assert!(t.is_consistently_oriented() && t.non_manifold_edges.is_empty());
        let dev = filled.vertices()[holed.n_vertices()..]
            .iter()
            .map(|&p| {
                (p[2] as f64 - (p[0] as f64).powi(2) / 2.0 + (p[1] as f64).powi(2) / 2.0).abs()
            })
            .fold(0.0, f64::max);
        eprintln!("saddle: largest distance {dev:.5}");
        assert!(dev < 0.01, "{dev}");
        assert!(worst_dihedral(&filled, |k| k >= holed.n_faces()) > 0.9);
        // unfaired: the membrane on the loop, also without folds
        let (flat, rep) = fill_holes(
            &holed,
            &FillOptions {
                fair: false,
                ..opts
            },
        )
        .unwrap();
        assert!(rep.iter().any(|r| r.status == HoleStatus::Filled));
        assert!(worst_dihedral(&flat, |k| k >= holed.n_faces()) > 0.5);
        // the edge limit: the hole has more than 8 edges
        let (_, rep) = fill_holes(
            &holed,
            &FillOptions {
                max_edges: Some(8),
                ..opts
            },
        )
        .unwrap();
        assert!(rep.iter().all(|r| r.status == HoleStatus::TooLarge));
    }

    #[test]
    fn a_loop_through_a_non_manifold_vertex_is_left_open_and_counted() {
        // two holes of the saddle grid touching at one vertex: one pinched walk
        let holed = cut(&saddle(9), |c| {
            let cell = |x: f64, y: f64| (c.x - x).abs() < 0.25 && (c.y - y).abs() < 0.25;
            cell(-0.375, -0.375) || cell(-0.125, -0.125)
        });
        let (filled, rep) = fill_holes(
            &holed,
            &FillOptions {
                max_edges: Some(20),
                ..FillOptions::default()
            },
        )
        .unwrap();
        assert!(
            rep.iter().any(|r| r.status == HoleStatus::NonManifold),
            "{rep:#?}"
        );
        assert_eq!(filled.n_faces(), holed.n_faces());
    }
}
