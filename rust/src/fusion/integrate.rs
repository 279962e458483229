//! Integration of one mesh patch into the sparse grid through the normal volumes of
//! its triangles, with the overlap tests and weighting of geometric fusion.
//!
//! Based on: SPEC §3 steps 1–2 (Sun et al. 2001 §3.3, Hilton et al. 1996 "Reliable
//! surface reconstruction from multiple range images"); the per-triangle mapping is
//! SPEC §2.1 ([`NvTriangle::map`]).
//!
//! 1. Vertex normals of the patch by eq. 1; per-vertex weight `w = conf / σ²`
//!    multiplied by a taper that falls linearly from 1 to 0 over `taper` (a few voxel
//!    lengths) of edge-path distance towards the patch's boundary edges.
//! 2. Each triangle's normal volume `NV(T)` (`|d| ≤ d_max`) lies in the bounding box
//!    of its six offset corners `V_k ± d_max N_k`; the triangle is binned (counting
//!    sort) to every region of 16³ voxels (2×2×2 blocks) that box touches.
//! 3. Parallel over regions (each block is written by one task only): the region's
//!    triangles are visited in ascending order; the voxel centres in a conservative
//!    prism around `NV(T)` (see [`Prep`]) are mapped by §2.1 — first those inside
//!    the triangle seen along its prism axis, then, deferred, those in the margins,
//!    each skipped when an exact distance bound shows it cannot beat the voxel's
//!    best — and the voxel keeps the candidate `(d, n̂, w)` of smallest `|d|` (first
//!    found on ties): one candidate per voxel and patch.
//! 4. The candidate is fused with the voxel's state: when it agrees (proximity
//!    `|d − d_s| ≤ d_max` and orientation `n̂·n̂_s ≥ cos θ_max`) by weighted average of
//!    `d` and of the normal; when it disagrees the surface nearer the voxel (smaller
//!    `|d|`) wins, so the two sides of a thin part stay apart.
//!
//! The result depends only on the order of the patches, never on the thread count.

use rayon::prelude::*;

use super::sparse_grid::{
    block_key, check_range, decode_normal, encode_normal, SparseGrid, Voxel, BLOCK, BLOCK_VOXELS,
};
use crate::error::{Error, Result};
use crate::geometry::normal_volume::NvTriangle;
use crate::math::{dv, DVec3};
use crate::mesh::{
    small_hole_fills, surface_distances, vertex_normals_into, EdgeGraph, VertexFaces,
};
use glam::Vec3A;

/// Fusion parameters (SPEC §3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionParams {
    /// voxel size `h`
    pub voxel_size: f64,
    /// envelope `d_max`: the normal volumes reach `|d| ≤ d_max`
    pub d_max: f64,
    /// orientation threshold `cos θ_max`
    pub cos_max: f64,
    /// length over which weights taper to zero towards a patch boundary
    pub taper: f64,
    /// holes of a patch with a perimeter up to this are closed first (0: none)
    pub max_hole: f64,
}

/// One patch to integrate.
#[derive(Debug, Clone, Copy)]
pub struct Patch<'a> {
    /// positions: `#V × 3`, in the grid's world frame
    pub vertices: &'a [[f32; 3]],
    /// triangles: `#F × 3`, counter-clockwise seen from outside (from the sensor)
    pub faces: &'a [[u32; 3]],
    /// patch weight, `1/σ²` (1 when σ is unknown)
    pub weight: f64,
    /// optional per-vertex confidence: `#V` (multiplies the weight)
    pub confidence: Option<&'a [f32]>,
}

/// What one integration did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct IntegrateReport {
    /// triangles of the patch
    pub triangles: usize,
    /// triangles skipped (degenerate, a zero vertex normal, or zero weight)
    pub skipped_triangles: usize,
    /// voxel candidates produced (after the per-patch smallest-|d| selection)
    pub candidates: usize,
    /// blocks allocated by this patch
    pub new_blocks: usize,
    /// voxel visits (centres tested against a triangle's prism)
    pub visits: usize,
    /// §2.1 solves (a visit that survived the distance bound)
    pub solves: usize,
    /// triangles added to close the patch's small holes
    pub hole_triangles: usize,
    /// faces left out as copies of an earlier face of the patch (same three vertices)
    pub duplicate_faces: usize,
}

/// Per-vertex taper `#V`: 0 on boundary vertices (those of an edge with one face, or
/// of a non-manifold edge), rising linearly to 1 at edge-path distance `length`.
pub fn boundary_taper(vertices: &[[f32; 3]], faces: &[[u32; 3]], length: f64) -> Vec<f32> {
    let g = EdgeGraph::new(vertices.len(), faces);
    taper_from(&g, vertices, length)
}

/// Smooth unit normals `#V × 3` by `iterations` Jacobi steps of 1-ring averaging
/// (deterministic: each vertex sums its neighbours in CSR order).
fn smooth_normals(g: &EdgeGraph, normals: &[[f32; 3]], iterations: usize) -> Vec<[f32; 3]> {
    // in f32 (the normals are f32 in and out), 4-wide, between two buffers
    let mut cur: Vec<Vec3A> = normals.iter().map(|&n| Vec3A::from_array(n)).collect();
    let mut next = vec![Vec3A::ZERO; cur.len()];
    for _ in 0..iterations {
        next.par_iter_mut()
            .enumerate()
            .with_min_len(4096)
            .for_each(|(v, out)| {
                let c = cur[v];
                *out = if c == Vec3A::ZERO {
                    Vec3A::ZERO
                } else {
                    let mut s = c;
                    for &u in g.neighbours(v) {
                        s += cur[u as usize];
                    }
                    s.normalize_or(c)
                };
            });
        std::mem::swap(&mut cur, &mut next);
    }
    cur.iter().map(|n| n.to_array()).collect()
}

fn taper_from(g: &EdgeGraph, vertices: &[[f32; 3]], length: f64) -> Vec<f32> {
    let nv = vertices.len();
    if length.is_nan() || length <= 0.0 {
        return vec![1.0; nv];
    }
    let mut dist = vec![f64::INFINITY; nv];
    let boundary = (0..nv as u32).filter(|&v| g.is_boundary(v as usize));
    surface_distances(
        vertices,
        |v| g.neighbours(v),
        boundary,
        length,
        |_| true,
        &mut dist,
    );
    dist.iter().map(|&d| (d / length).min(1.0) as f32).collect()
}

/// A triangle prepared for the voxel loop.
///
/// The voxels visited are those of a conservative prism around `NV(T)` along a prism
/// axis `u`, the mean of the (smoothed) vertex normals. With `N = λu + N⊥` (`λ ≤ 1`,
/// `|N⊥| ≤ tilt = max_k |N_k⊥|` on the triangle, a convex combination), a point
/// `P = S + dN` of `NV(T)` satisfies
/// - `u·(P − V_a) ∈ [min_k u·(V_k − V_a) − d_max, max_k … + d_max]` (the u-slab);
/// - seen along `u`, `P` lies within `reach = d_max·tilt` of the projected triangle:
///   `m̂_e·(P − E) ≤ reach` for the outward in-plane normal `m̂_e` of every edge `e`;
/// - when the face is not steep to `u`, the height `t = (P − V_a)·n₀/(u·n₀)` over the
///   plane along `u` is `d (λ + N⊥·n̂₀/cos θ)`, so `|t| ≤ d_max (1 + tilt·tan θ)`.
///
/// No bound divides by the projected area, so noisy patches whose faces scatter
/// (even fold over) at the voxel scale keep tight prisms.
struct Prep {
    nv: NvTriangle,
    /// the prism as linear constraints over voxel indices (see [`Rows`])
    rows: Rows,
    /// how far the edge constraints reach out beyond the triangle seen along `u`
    reach: f64,
    w: [f64; 3],
    /// outward edge normals seen along `u` (zero: no constraint) and their offsets
    /// from `V_a`: a point `P = S + dN` of `NV(T)` has `m̂_e·(P − V_a) ≤ mc_e + |d|·tilt`
    m: [DVec3; 3],
    mc: [f64; 3],
    tilt: f64,
    /// the height along `u` over the plane is `t = tn·(P − V_a)`, with
    /// `|t| ≤ |d|·hfac` (`hfac` = ∞ when the face is steep to `u`)
    tn: DVec3,
    hfac: f64,
}

/// A prism as linear constraints over voxel indices `x` (centres `x·h`), iterated in
/// columns along axis `k = ijk[2]`: row `[r0, ri, rj, rs]` has the value
/// `v = r0 + ri·x_i + rj·x_j + rs·slack` and bounds `x_k ≤ v` (`up`), `x_k ≥ v`
/// (`low`), or requires `v ≥ 0` (`free`, constraints without an `x_k` term). `slack`
/// widens the edge constraints (`rs ≠ 0`). Unused `up`/`low` rows are neutral
/// (`±BIG`), so the column loop runs a fixed count. A constraint that finds its kind
/// full is left out: that only widens the prism, which stays conservative.
struct Rows {
    ijk: [usize; 3],
    up: [[f64; 4]; ROWS],
    low: [[f64; 4]; ROWS],
    free: [[f64; 4]; ROWS],
    nf: u8,
}

/// Rows per kind. The u-slab and the height bound give one upper and one lower row
/// each; the three edge normals positively span the plane across `u`, so at most two
/// of them bound `x_k` from one side.
const ROWS: usize = 4;
/// The value of a neutral row.
const BIG: f64 = 1e300;

impl Rows {
    /// The constraints `g·(q − V_a) ≤ c0 + ms·slack` for `(g, c0, ms)` in `cons`,
    /// iterated over `x_i` (outer), `x_j`, then columns along `x_k`.
    fn new([i, j, k]: [usize; 3], va: DVec3, h: f64, cons: &[(DVec3, f64, f64)]) -> Self {
        let mut rows = Rows {
            ijk: [i, j, k],
            up: [[BIG, 0.0, 0.0, 0.0]; ROWS],
            low: [[-BIG, 0.0, 0.0, 0.0]; ROWS],
            free: [[0.0; 4]; ROWS],
            nf: 0,
        };
        let (mut nu, mut nl) = (0, 0);
        for &(g, c0, ms) in cons {
            let c = c0 + g.dot(va);
            let gk = g[k] * h;
            if gk == 0.0 {
                if (rows.nf as usize) < ROWS {
                    rows.free[rows.nf as usize] = [c, -g[i] * h, -g[j] * h, ms];
                    rows.nf += 1;
                }
                continue;
            }
            let inv = 1.0 / gk;
            let row = [c * inv, -g[i] * h * inv, -g[j] * h * inv, ms * inv];
            if gk > 0.0 && nu < ROWS {
                rows.up[nu] = row;
                nu += 1;
            } else if gk < 0.0 && nl < ROWS {
                rows.low[nl] = row;
                nl += 1;
            }
        }
        rows
    }
}

/// Tasks work on regions of `REGION³` voxels (2×2×2 blocks): fewer triangles are cut
/// by region boundaries than by block boundaries, so fewer are set up twice.
const REGION: i64 = 2 * BLOCK;
const REGION_SHIFT: u32 = 4;
const REGION_VOXELS: usize = (REGION * REGION * REGION) as usize;

/// Per task: the candidates of the region's blocks that received any — `(block key,
/// [(local voxel index in the block, candidate)])` in key order — visits, solves.
type TaskOut = (Vec<(u64, Vec<(u16, Cand)>)>, usize, usize);

#[derive(Clone, Copy)]
struct Cand {
    d: f64,
    w: f64,
    n: DVec3,
}

/// Integrate one patch into `grid` (SPEC §3 steps 1–2). Deterministic for any
/// thread count.
fn validate(params: &FusionParams, patch: &Patch<'_>) -> Result<()> {
    let (vs, fs) = (patch.vertices, patch.faces);
    let h = params.voxel_size;
    let dmax = params.d_max;
    if !(h > 0.0 && h.is_finite() && dmax > 0.0 && dmax.is_finite()) {
        return Err(Error::invalid(format!(
            "voxel size and d_max must be positive and finite, got {h} and {dmax}"
        )));
    }
    if !(patch.weight > 0.0 && patch.weight.is_finite()) {
        return Err(Error::invalid(format!(
            "patch weight (1/σ²) must be positive and finite, got {}",
            patch.weight
        )));
    }
    for (row, f) in fs.iter().enumerate() {
        for &i in f {
            if i as usize >= vs.len() {
                return Err(Error::IndexOutOfRange {
                    what: "faces".into(),
                    row,
                    index: i as u64,
                    len: vs.len(),
                });
            }
        }
    }
    if let Some(c) = patch.confidence {
        if c.len() != vs.len() {
            return Err(Error::Shape {
                what: "confidence".into(),
                expected: format!("{} values (one per vertex)", vs.len()),
                got: format!("{}", c.len()),
            });
        }
        if let Some(row) = c.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
            return Err(Error::invalid(format!(
                "confidence[{row}] = {} must be finite and ≥ 0",
                c[row]
            )));
        }
    }
    if let Some(row) = vs.iter().position(|v| !v.iter().all(|x| x.is_finite())) {
        return Err(Error::NonFinite {
            what: "vertices".into(),
            row,
        });
    }
    Ok(())
}

/// A patch's faces with its holes closed, its vertex normals and weights.
type ClosedPatch<'a> = (std::borrow::Cow<'a, [[u32; 3]]>, Vec<[f32; 3]>, Vec<f64>);

/// The patch's faces without duplicates and with its small holes closed, and their
/// vertex normals and weights (see [`duplicate_faces`], [`closed_faces`],
/// [`normals_and_weights`]); and how many duplicate faces were left out.
fn closed_patch<'a>(params: &FusionParams, patch: &Patch<'a>) -> (ClosedPatch<'a>, usize) {
    let (vs, fs) = (patch.vertices, patch.faces);
    let vf = VertexFaces::new(vs.len(), fs);
    let (closed, non_manifold) = closed_from(params, patch, fs.into(), &vf);
    if !non_manifold {
        return (closed, 0);
    }
    // duplicate faces make their edges non-manifold: only then look for them
    let dup = duplicate_faces(fs, &vf);
    if dup.is_empty() {
        return (closed, 0);
    }
    let mut keep = vec![true; fs.len()];
    for &d in &dup {
        keep[d] = false;
    }
    let kept: Vec<[u32; 3]> = fs
        .iter()
        .zip(&keep)
        .filter(|f| *f.1)
        .map(|f| *f.0)
        .collect();
    let vf = VertexFaces::new(vs.len(), &kept);
    (closed_from(params, patch, kept.into(), &vf).0, dup.len())
}

/// [`closed_patch`] of `patch` with faces `fs` (vertex→corner table `vf`), and
/// whether some edge of the closed faces has more than two faces.
fn closed_from<'a>(
    params: &FusionParams,
    patch: &Patch<'a>,
    fs: std::borrow::Cow<'a, [[u32; 3]]>,
    vf: &VertexFaces,
) -> (ClosedPatch<'a>, bool) {
    let (faces, filled) = closed_faces(params, patch.vertices, fs, vf);
    let closed = Patch {
        faces: &faces,
        ..*patch
    };
    // (the table is of the faces before the holes were closed)
    let vf = if filled { None } else { Some(vf) };
    let (normals, vw, non_manifold) = normals_and_weights(params, &closed, vf);
    ((faces, normals, vw), non_manifold)
}

/// The faces (ascending) that repeat an earlier face's three vertices, in either
/// orientation. Exported meshes and merged soups sometimes hold such copies; kept,
/// every edge of a copied face has three or more faces, is taken for a boundary,
/// and its weight tapers away. `vf`: the faces' vertex→corner table.
fn duplicate_faces(fs: &[[u32; 3]], vf: &VertexFaces) -> Vec<usize> {
    fs.par_iter()
        .enumerate()
        .with_min_len(4096)
        .filter_map(|(i, &[a, b, c])| {
            if a == b || b == c || a == c {
                return None; // degenerate: skipped anyway
            }
            // the earlier faces at the smallest vertex (corners ascend by face)
            for &corner in vf.corners(a.min(b).min(c) as usize) {
                let g = corner as usize / 3;
                if g >= i {
                    return None;
                }
                let h = &fs[g];
                if h.contains(&a) && h.contains(&b) && h.contains(&c) {
                    return Some(i);
                }
            }
            None
        })
        .collect()
}

/// `fs` with the patch's small holes closed (see [`small_hole_fills`]; `vf` is
/// their vertex→corner table), and whether any were.
fn closed_faces<'a>(
    params: &FusionParams,
    vs: &[[f32; 3]],
    fs: std::borrow::Cow<'a, [[u32; 3]]>,
    vf: &VertexFaces,
) -> (std::borrow::Cow<'a, [[u32; 3]]>, bool) {
    if params.max_hole.is_nan() || params.max_hole <= 0.0 {
        return (fs, false);
    }
    let fills = small_hole_fills(vs, &fs, vf, params.max_hole);
    if fills.is_empty() {
        return (fs, false);
    }
    let mut all = fs.into_owned();
    all.extend(fills);
    (all.into(), true)
}

/// The patch's vertex normals at the voxel scale `#V × 3` and vertex weights `#V`
/// (`1/σ²` × confidence × boundary taper), and whether some edge has more than two
/// faces. `vf`: the patch's vertex→corner table when already built.
fn normals_and_weights(
    params: &FusionParams,
    patch: &Patch<'_>,
    vf: Option<&VertexFaces>,
) -> (Vec<[f32; 3]>, Vec<f64>, bool) {
    let (vs, fs) = (patch.vertices, patch.faces);
    let h = params.voxel_size;
    // independent steps run side by side (the graph and the taper are partly serial),
    // from one vertex→corner table
    let own;
    let vf = match vf {
        Some(vf) => vf,
        None => {
            own = VertexFaces::new(vs.len(), fs);
            &own
        }
    };
    let (normals, graph) = rayon::join(
        || {
            let mut n = vec![[0.0f32; 3]; vs.len()];
            vertex_normals_into(vs, fs, vf, &mut n);
            n
        },
        || EdgeGraph::with_median_edge(vs, fs, vf),
    );
    // Beyond the paper: normals at the voxel scale. Eq. 1 normals of a patch sampled
    // much finer than the voxels are as noisy as its samples, and their normal
    // volumes fold; Jacobi-smoothing them over a few voxel lengths ((4h/edge)² steps)
    // keeps the mapping valid, and makes the three normals of a triangle agree so its
    // prism (see Prep) stays tight. The zero level (d = 0 on the triangles) does not
    // depend on the normals.
    let iterations = if graph.median_edge() > 0.0 {
        ((4.0 * h / graph.median_edge()).powi(2).round() as usize).min(64)
    } else {
        0
    };
    let (normals, taper) = rayon::join(
        || smooth_normals(&graph, &normals, iterations),
        || taper_from(&graph, vs, params.taper),
    );
    let vw: Vec<f64> = (0..vs.len())
        .into_par_iter()
        .with_min_len(4096)
        .map(|v| patch.weight * taper[v] as f64 * patch.confidence.map_or(1.0, |c| c[v] as f64))
        .collect();
    (normals, vw, graph.has_non_manifold_edges())
}

/// Buffers kept from one patch to the next (for their capacity: a patch's prepared
/// triangles are tens of MB, and fresh pages cost more than filling them).
#[derive(Default)]
pub struct Scratch {
    preps: Vec<Option<Prep>>,
    boxes: Vec<VoxelBox>,
}

/// A triangle's voxel box `[lo, hi]` (inclusive; empty when some `lo > hi`), or
/// `None` when it is skipped.
type VoxelBox = Option<[[i64; 3]; 2]>;

impl std::fmt::Debug for Scratch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Scratch({} triangles)", self.preps.capacity())
    }
}

impl Clone for Scratch {
    /// A fresh, empty scratch (only capacity is ever kept).
    fn clone(&self) -> Self {
        Scratch::default()
    }
}

/// Integrate one patch into `grid` (SPEC §3 steps 1–2). Deterministic for any
/// thread count.
pub fn integrate_patch(
    grid: &mut SparseGrid,
    params: &FusionParams,
    patch: &Patch<'_>,
) -> Result<IntegrateReport> {
    integrate_patch_with(grid, params, patch, &mut Scratch::default())
}

/// [`integrate_patch`] reusing `scratch`'s buffers.
pub fn integrate_patch_with(
    grid: &mut SparseGrid,
    params: &FusionParams,
    patch: &Patch<'_>,
    scratch: &mut Scratch,
) -> Result<IntegrateReport> {
    let c = patch_candidates(params, patch, scratch)?;
    Ok(fuse_candidates(grid, params, c))
}

/// One patch's candidates (SPEC §3 step 1), computed without the grid: patches can
/// be prepared side by side and then fused in order ([`fuse_candidates`]) with the
/// same result as integrating them one after the other.
pub struct PatchCandidates {
    report: IntegrateReport,
    /// per region task: its blocks' candidates (see [`TaskOut`])
    tasks: Vec<TaskOut>,
}

impl std::fmt::Debug for PatchCandidates {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PatchCandidates({:?})", self.report)
    }
}

/// Validate `patch` and compute its candidates (SPEC §3 step 1) with `scratch`'s
/// buffers. Deterministic for any thread count.
pub fn patch_candidates(
    params: &FusionParams,
    patch: &Patch<'_>,
    scratch: &mut Scratch,
) -> Result<PatchCandidates> {
    patch_candidates_in_runs(params, patch, scratch, RUN_TRIANGLES)
}

/// [`patch_candidates`] preparing at most `run_triangles` triangles at a time.
fn patch_candidates_in_runs(
    params: &FusionParams,
    patch: &Patch<'_>,
    scratch: &mut Scratch,
    run_triangles: usize,
) -> Result<PatchCandidates> {
    let h = params.voxel_size;
    let dmax = params.d_max;
    validate(params, patch)?;
    let mut report = IntegrateReport {
        triangles: patch.faces.len(),
        ..Default::default()
    };
    if patch.faces.is_empty() {
        return Ok(PatchCandidates {
            report,
            tasks: Vec::new(),
        });
    }
    let ((closed, normals, vw), duplicates) = closed_patch(params, patch);
    report.duplicate_faces = duplicates;
    report.hole_triangles = closed.len() + duplicates - patch.faces.len();
    let (vs, fs) = (patch.vertices, &closed[..]);
    // a large patch is prepared in runs of triangles, whose candidates are merged
    let run_triangles = run_triangles.max(1);
    let keep_zero = fs.len() > run_triangles;
    let at = (h, dmax, keep_zero);
    let runs: Vec<Vec<TaskOut>> = fs
        .chunks(run_triangles)
        .map(|part| run_candidates(part, vs, &normals, &vw, at, scratch, &mut report))
        .collect::<Result<_>>()?;
    report.visits = runs.iter().flatten().map(|c| c.1).sum();
    report.solves = runs.iter().flatten().map(|c| c.2).sum();
    let tasks = if runs.len() == 1 {
        runs.into_iter().next().expect("one run")
    } else {
        merge_runs(runs)
    };
    report.candidates = tasks.iter().flat_map(|c| &c.0).map(|b| b.1.len()).sum();
    Ok(PatchCandidates { report, tasks })
}

/// Triangles prepared at a time: a patch with more is integrated in runs of this
/// many faces (a prepared prism takes about 0.85 kB), and the runs' candidates are
/// merged as one run would have chosen them.
pub const RUN_TRIANGLES: usize = 1 << 20;

/// The candidates of the triangles `fs` of a patch (the tasks of its regions in key
/// order), with `scratch`'s buffers; counts the skipped triangles into `report`.
/// `(h, d_max, keep_zero)`: candidates of zero weight are kept when `keep_zero`
/// (for [`merge_runs`]).
fn run_candidates(
    fs: &[[u32; 3]],
    vs: &[[f32; 3]],
    normals: &[[f32; 3]],
    vw: &[f64],
    (h, dmax, keep_zero): (f64, f64, bool),
    scratch: &mut Scratch,
    report: &mut IntegrateReport,
) -> Result<Vec<TaskOut>> {
    // 1. prepare triangles (None = skipped)
    // and their voxel boxes apart (compact, for the passes over all triangles)
    let Scratch { preps, boxes } = scratch;
    preps.clear();
    boxes.clear();
    boxes.resize(fs.len(), None);
    preps.resize_with(fs.len(), || None);
    fs.par_iter()
        .zip(boxes.par_iter_mut())
        .zip(preps.par_iter_mut())
        .with_min_len(1024)
        .for_each(|((f, b), p)| *b = prepare(f, vs, normals, vw, h, dmax, p));
    let (preps, boxes): (&[Option<Prep>], &[VoxelBox]) = (preps, boxes);
    report.skipped_triangles += boxes.iter().filter(|b| b.is_none()).count();
    let (mut glo, mut ghi) = ([i64::MAX; 3], [i64::MIN; 3]);
    for [lo, hi] in boxes.iter().flatten() {
        for k in 0..3 {
            glo[k] = glo[k].min(lo[k]);
            ghi[k] = ghi[k].max(hi[k]);
        }
    }
    if glo[0] == i64::MAX {
        return Ok(Vec::new());
    }
    check_range(glo, ghi, h)?;

    // 2. bin triangles to regions; 3. one task per region, in key order
    let (tasks, tri_of) = bin_to_regions(boxes, glo, ghi);
    Ok(tasks
        .par_iter()
        .map_init(
            || (vec![None; REGION_VOXELS], Vec::new()),
            |(best, deferred): &mut (Vec<Option<Cand>>, Vec<(u32, u16)>), &(key, s, e)| {
                let tris = &tri_of[s..e];
                region_candidates(
                    key,
                    tris,
                    preps,
                    boxes,
                    (h, dmax, keep_zero),
                    best,
                    deferred,
                )
            },
        )
        .collect())
}

/// The candidates of consecutive runs of a patch's triangles merged: per voxel the
/// smallest `|d|`, the earlier run's on a tie (as within a run, where a later
/// triangle replaces a candidate only with a smaller `|d|`); then those of zero
/// weight are dropped. Blocks in key order, a task per at most 8 of them (the
/// blocks of a region).
fn merge_runs(runs: Vec<Vec<TaskOut>>) -> Vec<TaskOut> {
    // (block key, run, the block's candidates in that run)
    type RunList = (u64, usize, Vec<(u16, Cand)>);
    let mut lists: Vec<RunList> = Vec::new();
    for (r, tasks) in runs.into_iter().enumerate() {
        for (list, _, _) in tasks {
            lists.extend(list.into_iter().map(|(key, c)| (key, r, c)));
        }
    }
    // (stable: equal keys stay in run order)
    lists.sort_by_key(|l| (l.0, l.1));
    let mut groups: Vec<&[RunList]> = Vec::new();
    let mut i = 0;
    while i < lists.len() {
        let n = lists[i..].iter().take_while(|l| l.0 == lists[i].0).count();
        groups.push(&lists[i..i + n]);
        i += n;
    }
    let merged: Vec<(u64, Vec<(u16, Cand)>)> = groups
        .par_iter()
        .map(|g| {
            let mut best: Vec<Option<Cand>> = vec![None; BLOCK_VOXELS];
            for (_, _, cands) in g.iter() {
                for &(li, c) in cands {
                    let slot = &mut best[li as usize];
                    if slot.is_none_or(|b| c.d.abs() < b.d.abs()) {
                        *slot = Some(c);
                    }
                }
            }
            let cands = (0..BLOCK_VOXELS)
                .filter_map(|li| best[li].filter(|c| c.w > 0.0).map(|c| (li as u16, c)))
                .collect();
            (g[0].0, cands)
        })
        .filter(|(_, c): &(u64, Vec<(u16, Cand)>)| !c.is_empty())
        .collect();
    let mut tasks = Vec::new();
    let mut it = merged.into_iter().peekable();
    while it.peek().is_some() {
        tasks.push((it.by_ref().take(8).collect(), 0, 0));
    }
    tasks
}

/// What integrating one patch takes in memory, estimated before any of it is
/// allocated (see [`memory_estimate`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemoryEstimate {
    /// the patch's surface area (its valid triangles; sampled on large patches)
    pub area: f64,
    /// voxels within `d_max` of the patch: `area · 2 d_max / h³`
    pub voxels: f64,
    /// bytes for the prepared triangles, the candidates and the grid's growth
    pub bytes: f64,
    /// of `bytes`, those of the prepared triangles (which the voxel size does not
    /// change)
    pub triangle_bytes: f64,
}

/// Bytes per prepared triangle (its prism, its voxel box and its region bins).
const TRIANGLE_BYTES: usize =
    std::mem::size_of::<Option<Prep>>() + std::mem::size_of::<VoxelBox>() + 16;
/// Bytes per voxel of a patch's envelope: its candidate, and the grid's growth
/// (blocks are allocated whole around a curved shell, so more than 12 B per voxel).
const VOXEL_BYTES: usize = std::mem::size_of::<(u16, Cand)>() + 24;

/// Estimate the memory [`patch_candidates`] and [`fuse_candidates`] take for `patch`
/// (nothing allocated; the area of a large patch from a sample of 16k faces): the
/// patch's envelope holds about `area · 2 d_max / h³` voxels. Faces with invalid
/// indices or non-finite corners are left out (validation reports them).
pub fn memory_estimate(params: &FusionParams, patch: &Patch<'_>) -> MemoryEstimate {
    let vs = patch.vertices;
    let tri_area = |f: &[u32; 3]| {
        let (Some(a), Some(b), Some(c)) = (
            vs.get(f[0] as usize),
            vs.get(f[1] as usize),
            vs.get(f[2] as usize),
        ) else {
            return 0.0;
        };
        let (a, b, c) = (dv(*a), dv(*b), dv(*c));
        let x = 0.5 * (b - a).cross(c - a).length();
        if x.is_finite() {
            x
        } else {
            0.0
        }
    };
    // from every k-th face of a large patch (at least 16k of them): an estimate for
    // a memory check need not cost a pass over every face
    let fs = patch.faces;
    let step = (fs.len() / 16384).max(1);
    let sampled = fs.len().div_ceil(step);
    let area = if sampled == 0 {
        0.0
    } else {
        fs.iter().step_by(step).map(tri_area).sum::<f64>() * (fs.len() as f64 / sampled as f64)
    };
    let h = params.voxel_size;
    let voxels = area * 2.0 * params.d_max / (h * h * h);
    // (in runs, the prepared triangles of one run at a time, and the runs'
    // candidates beside their merge)
    let (prepared, copies) = if fs.len() > RUN_TRIANGLES {
        (RUN_TRIANGLES, 2.0)
    } else {
        (fs.len(), 1.0)
    };
    let triangle_bytes = prepared as f64 * TRIANGLE_BYTES as f64;
    MemoryEstimate {
        area,
        voxels,
        bytes: triangle_bytes + copies * voxels * VOXEL_BYTES as f64,
        triangle_bytes,
    }
}

/// Fuse a patch's candidates into `grid` (SPEC §3 step 2); `params` as for
/// [`patch_candidates`].
pub fn fuse_candidates(
    grid: &mut SparseGrid,
    params: &FusionParams,
    c: PatchCandidates,
) -> IntegrateReport {
    let PatchCandidates {
        mut report,
        tasks: cands,
    } = c;
    let before = grid.len();
    // A block is kept only if some voxel of it receives a candidate: blocks that
    // received one are inserted in task order, then key order.
    let mut inserted = Vec::new();
    for (ti, c) in cands.iter().enumerate() {
        for (si, (key, _)) in c.0.iter().enumerate() {
            inserted.push((grid.get_or_insert(*key), ti as u32, si as u8));
        }
    }
    report.new_blocks = grid.len() - before;
    let mut list_of_block = vec![(u32::MAX, 0u8); grid.len()];
    for (b, ti, si) in inserted {
        list_of_block[b as usize] = (ti, si);
    }

    // 4. fuse candidates into the voxels, parallel over blocks
    let (dmax, cos_max) = (params.d_max, params.cos_max);
    grid.blocks_mut()
        .par_iter_mut()
        .enumerate()
        .for_each(|(bi, block)| {
            let (ti, si) = list_of_block[bi];
            if ti == u32::MAX {
                return;
            }
            for &(li, c) in &cands[ti as usize].0[si as usize].1 {
                fuse_voxel(&mut block[li as usize], c, dmax, cos_max);
            }
        });
    report
}

/// Prepare face `f` for the voxel loop into `slot`, and return its voxel box
/// `[lo, hi]` (`None`: skipped — a short normal, no weight, or degenerate; `slot`
/// is then not written). `normals`, `vw`: the patch's smoothed vertex normals and
/// weights.
fn prepare(
    f: &[u32; 3],
    vs: &[[f32; 3]],
    normals: &[[f32; 3]],
    vw: &[f64],
    h: f64,
    dmax: f64,
    slot: &mut Option<Prep>,
) -> VoxelBox {
    let p = [
        dv(vs[f[0] as usize]),
        dv(vs[f[1] as usize]),
        dv(vs[f[2] as usize]),
    ];
    let n = [
        dv(normals[f[0] as usize]),
        dv(normals[f[1] as usize]),
        dv(normals[f[2] as usize]),
    ];
    let w = [vw[f[0] as usize], vw[f[1] as usize], vw[f[2] as usize]];
    if n.iter().any(|n| n.length_squared() < 0.25) || w.iter().all(|&w| w <= 0.0) {
        return None;
    }
    let nv = NvTriangle::new(p[0], p[1], p[2], n[0], n[1], n[2]);
    let l = nv.n0.length();
    if !(l > 0.0 && l.is_finite()) {
        return None;
    }
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for k in 0..3 {
        for s in [-dmax, dmax] {
            let q = p[k] + n[k] * s;
            lo = lo.min(q);
            hi = hi.max(q);
        }
    }
    let unit_n = nv.n0 / l;
    let mean = n[0] + n[1] + n[2];
    let u = if mean.length_squared() > 1e-12 {
        mean.normalize()
    } else {
        unit_n
    };
    let tilt = n
        .iter()
        .map(|n| (n.length_squared() - n.dot(u).powi(2)).max(0.0).sqrt())
        .fold(0.0, f64::max);
    let reach = dmax * tilt * (1.0 + 1e-9) + 1e-9 * h;
    let cos = u.dot(unit_n);
    let (tn, hfac) = if cos >= 0.5 {
        let tan = (1.0 - cos * cos).max(0.0).sqrt() / cos;
        (nv.n0 / u.dot(nv.n0), (1.0 + tilt * tan) * (1.0 + 1e-9))
    } else {
        (DVec3::ZERO, f64::INFINITY)
    };
    let height = dmax * hfac + 1e-9 * h;
    let ud = [0.0, u.dot(nv.e1), u.dot(nv.e2)];
    let uslab = [
        ud.iter().copied().fold(f64::INFINITY, f64::min) - dmax * (1.0 + 1e-9) - 1e-9 * h,
        ud.iter().copied().fold(f64::NEG_INFINITY, f64::max) + dmax * (1.0 + 1e-9) + 1e-9 * h,
    ];
    // outward edge normals of the triangle seen along u
    let side = u.dot(nv.n0);
    let mut m = [DVec3::ZERO; 3];
    let mut mc = [0.0; 3];
    if side.abs() > 1e-9 * l {
        let sgn = side.signum();
        for (e, (from, dir)) in [
            (DVec3::ZERO, nv.e1),
            (nv.e1, nv.e2 - nv.e1),
            (nv.e2, -nv.e2),
        ]
        .into_iter()
        .enumerate()
        {
            let mm = dir.cross(u) * sgn;
            let ml = mm.length();
            if ml > 1e-12 * dir.length() && ml > 0.0 {
                m[e] = mm / ml;
                mc[e] = m[e].dot(from);
            }
        }
    }
    // bounding box of the (clipped) normal volume: the 6-point box ∩ the prism
    let tlo = p[0].min(p[1]).min(p[2]);
    let thi = p[0].max(p[1]).max(p[2]);
    let slab = u.abs() * dmax + DVec3::splat(reach);
    // voxel index ranges (out-of-range values saturate and are rejected by check_range)
    let idx = |x: f64| x.clamp(-1e18, 1e18);
    let lo = (lo.max(tlo - slab) / h)
        .to_array()
        .map(|x| ceil_i64(idx(x)));
    let hi = (hi.min(thi + slab) / h)
        .to_array()
        .map(|x| floor_i64(idx(x)));
    let abs_n = u.abs();
    let axis = if abs_n.x >= abs_n.y && abs_n.x >= abs_n.z {
        0
    } else if abs_n.y >= abs_n.z {
        1
    } else {
        2
    };
    // the outer loop runs along the shorter of the other two extents (fewer rows)
    let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
    let ijk = if hi[a] - lo[a] <= hi[b] - lo[b] {
        [a, b, axis]
    } else {
        [b, a, axis]
    };
    let mut cons = [(DVec3::ZERO, 0.0, 0.0); 7];
    cons[0] = (u, uslab[1], 0.0);
    cons[1] = (-u, -uslab[0], 0.0);
    let mut nc = 2;
    if tn != DVec3::ZERO {
        cons[2] = (tn, height, 0.0);
        cons[3] = (-tn, height, 0.0);
        nc = 4;
    }
    for e in 0..3 {
        if m[e] != DVec3::ZERO {
            cons[nc] = (m[e], mc[e], 1.0);
            nc += 1;
        }
    }
    *slot = Some(Prep {
        nv,
        rows: Rows::new(ijk, nv.va, h, &cons[..nc]),
        reach,
        w,
        m,
        mc,
        tilt: tilt * (1.0 + 1e-9),
        tn,
        hfac,
    });
    Some([lo, hi])
}

/// One region's candidates (SPEC §3 step 1, §2.1): its triangles `tris` (ascending) map
/// the voxel centres in their prisms; each voxel keeps the candidate of smallest `|d|`.
/// `best` (all `None`, `REGION_VOXELS`) and `deferred` (empty) are the worker's
/// buffers, left so. `(h, d_max, keep_zero)`: candidates of zero weight are dropped
/// unless `keep_zero`.
fn region_candidates(
    key: u64,
    tris: &[u32],
    preps: &[Option<Prep>],
    boxes: &[VoxelBox],
    (h, dmax, keep_zero): (f64, f64, bool),
    best: &mut [Option<Cand>],
    deferred: &mut Vec<(u32, u16)>,
) -> TaskOut {
    let r = super::sparse_grid::key_block(key);
    let base = [r[0] * REGION, r[1] * REGION, r[2] * REGION];
    let (mut visits, mut solves) = (0usize, 0usize);
    // Two phases: first every triangle maps the voxels that lie inside its
    // prism seen along its axis (that root is usually the nearest and makes the
    // bound tight); the voxels in the margins are deferred, in order, and
    // mapped after.
    let solve = |t: usize, li: usize, best: &mut [Option<Cand>], solves: &mut usize| {
        let p = preps[t].as_ref().expect("binned triangles exist");
        let x = region_coords(li);
        let c = [0, 1, 2].map(|a| base[a] + x[a]);
        let q = DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) * h;
        let r = q - p.nv.va;
        let bound = match best[li] {
            None => dmax,
            Some(c) => {
                let bound = c.d.abs();
                // exact, for a root with |d| ≤ bound: seen along u, P lies within
                // |d|·tilt of the triangle, and its height over the plane along u
                // is at most |d|·hfac
                if (0..3).any(|e| p.m[e].dot(r) - p.mc[e] > bound * p.tilt + 1e-9 * h)
                    || p.tn.dot(r).abs() > bound * p.hfac + 1e-9 * h
                {
                    return;
                }
                bound
            }
        };
        *solves += 1;
        let Some(c) = p.nv.map(q, bound, 1e-7) else {
            return;
        };
        if best[li].is_some_and(|b| c.d.abs() >= b.d.abs()) {
            return;
        }
        let g = c.gamma();
        let w = c.alpha * p.w[0] + c.beta * p.w[1] + g * p.w[2];
        let n = p.nv.na + p.nv.f1 * c.beta + p.nv.f2 * g;
        let nl = n.length();
        if nl.is_nan() || nl <= 0.0 {
            return;
        }
        best[li] = Some(Cand {
            d: c.d,
            w: w.max(0.0),
            n: n * (1.0 / nl),
        });
    };
    for &t in tris {
        let p = preps[t as usize].as_ref().expect("binned triangles exist");
        let [tlo, thi] = boxes[t as usize].expect("binned triangles exist");
        let lo = [0, 1, 2].map(|a| tlo[a].max(base[a]));
        let hi = [0, 1, 2].map(|a| thi[a].min(base[a] + REGION - 1));
        let rows = &p.rows;
        let [i, j, k] = rows.ijk;
        let nf = rows.nf as usize;
        let (s0, s1) = (1e-9 * h, p.reach);
        let (kl0, kh0) = (lo[k] as f64, hi[k] as f64);
        // (exclusive ranges below: RangeInclusive's iterator is slower in hot loops)
        let hj1 = hi[j] + 1;
        // each row at x_i (and x_j = 0), for the inside (slack s0) and the margins (s1)
        let at = |r: &[f64; 4], xif: f64| {
            let v = r[0] + r[1] * xif;
            [v + r[3] * s0, v + r[3] * s1]
        };
        for xi in lo[i]..hi[i] + 1 {
            let xif = xi as f64;
            let up: [[f64; 2]; ROWS] = std::array::from_fn(|c| at(&rows.up[c], xif));
            let low: [[f64; 2]; ROWS] = std::array::from_fn(|c| at(&rows.low[c], xif));
            let mut free = [[0.0; 2]; ROWS];
            for c in 0..nf {
                free[c] = at(&rows.free[c], xif);
            }
            let mut seen = false;
            for xj in lo[j]..hj1 {
                let xjf = xj as f64;
                // the prism along this column as x_k ranges: [a0, b0] inside,
                // [a1, b1] with the margins (min/max without NaN handling: finite)
                let (mut a0, mut b0, mut a1, mut b1) = (kl0, kh0, kl0, kh0);
                for c in 0..ROWS {
                    let d = rows.up[c][2] * xjf;
                    let (v0, v1) = (up[c][0] + d, up[c][1] + d);
                    b0 = if v0 < b0 { v0 } else { b0 };
                    b1 = if v1 < b1 { v1 } else { b1 };
                    let d = rows.low[c][2] * xjf;
                    let (v0, v1) = (low[c][0] + d, low[c][1] + d);
                    a0 = if v0 > a0 { v0 } else { a0 };
                    a1 = if v1 > a1 { v1 } else { a1 };
                }
                for c in 0..nf {
                    let d = rows.free[c][2] * xjf;
                    if free[c][0] + d < 0.0 {
                        b0 = f64::NEG_INFINITY;
                    }
                    if free[c][1] + d < 0.0 {
                        b1 = f64::NEG_INFINITY;
                    }
                }
                // (not a1 ≤ b1: empty, or NaN)
                #[allow(clippy::neg_cmp_op_on_partial_ord)]
                if !(a1 <= b1) {
                    // the column ranges of a convex prism: past its far side
                    if seen && nf == 0 && b1 < a1 - 1.0 {
                        break;
                    }
                    continue;
                }
                seen = true;
                let (kl, kh) = (ceil_i64(a1), floor_i64(b1));
                visits += (kh - kl + 1).max(0) as usize;
                let mut x = [0i64; 3];
                x[i] = xi - base[i];
                x[j] = xj - base[j];
                for xk in kl..kh + 1 {
                    x[k] = xk - base[k];
                    let li = region_index(x[0], x[1], x[2]);
                    let xkf = xk as f64;
                    if xkf >= a0 && xkf <= b0 {
                        solve(t as usize, li, best, &mut solves);
                    } else {
                        deferred.push((t, li as u16));
                    }
                }
            }
        }
    }
    for &(t, li) in deferred.iter() {
        solve(t as usize, li as usize, best, &mut solves);
    }
    // the region's blocks in key order (x, then y, then z)
    let mut list = Vec::new();
    const PER: i64 = REGION / BLOCK;
    for o in 0..PER * PER * PER {
        let ob = [o / (PER * PER), (o / PER) % PER, o % PER];
        let mut cands = Vec::new();
        // local index order: x fastest, then y, then z
        let mut li = 0u16;
        for z in 0..BLOCK {
            for y in 0..BLOCK {
                let row = region_index(ob[0] * BLOCK, y + ob[1] * BLOCK, z + ob[2] * BLOCK);
                for slot in &mut best[row..row + BLOCK as usize] {
                    if let Some(c) = *slot {
                        *slot = None;
                        if c.w > 0.0 || keep_zero {
                            cands.push((li, c));
                        }
                    }
                    li += 1;
                }
            }
        }
        if !cands.is_empty() {
            let k = block_key([0, 1, 2].map(|a| PER * r[a] + ob[a]));
            list.push((k, cands));
        }
    }
    deferred.clear();

    (list, visits, solves)
}

/// Index of voxel `(x, y, z)` (each in `0..REGION`) in its region.
#[inline]
fn region_index(x: i64, y: i64, z: i64) -> usize {
    (x + REGION * (y + REGION * z)) as usize
}

/// Inverse of [`region_index`].
#[inline]
fn region_coords(i: usize) -> [i64; 3] {
    const M: usize = REGION as usize - 1;
    [
        (i & M) as i64,
        ((i >> REGION_SHIFT) & M) as i64,
        (i >> (2 * REGION_SHIFT)) as i64,
    ]
}

/// The regions each prepared triangle's box touches: the tasks `(region key, start,
/// end)` ascending by key (regions are keyed like blocks, by [`block_key`] of their
/// coordinates), and the triangles of task `i` in `tri_of[start..end]`, ascending.
/// `glo`/`ghi`: the voxel range of all boxes. A counting sort over the patch's region
/// range when that is not much larger than the triangle count (the usual case), else
/// a sort of `(key, triangle)` pairs; both give the same lists.
fn bin_to_regions(
    boxes: &[VoxelBox],
    glo: [i64; 3],
    ghi: [i64; 3],
) -> (Vec<(u64, usize, usize)>, Vec<u32>) {
    let (blo, bhi) = (
        glo.map(|x| x >> REGION_SHIFT),
        ghi.map(|x| x >> REGION_SHIFT),
    );
    let dim = [0, 1, 2].map(|a| (bhi[a] - blo[a] + 1) as u64);
    let cells = dim[0].saturating_mul(dim[1]).saturating_mul(dim[2]);
    if cells <= (8 * boxes.len() as u64).max(1 << 16) {
        bin_counting(boxes, blo, dim)
    } else {
        bin_sorted(boxes)
    }
}

/// The region range of a triangle's voxel box (`None` when it is empty or skipped).
fn region_range(b: &VoxelBox) -> Option<([i64; 3], [i64; 3])> {
    match b {
        Some([lo, hi]) if lo.iter().zip(hi).all(|(l, h)| l <= h) => {
            Some((lo.map(|x| x >> REGION_SHIFT), hi.map(|x| x >> REGION_SHIFT)))
        }
        _ => None,
    }
}

/// [`bin_to_regions`] by a counting sort over the `dim` regions from `blo`.
fn bin_counting(
    boxes: &[VoxelBox],
    blo: [i64; 3],
    dim: [u64; 3],
) -> (Vec<(u64, usize, usize)>, Vec<u32>) {
    let cells = (dim[0] * dim[1] * dim[2]) as usize;
    let cell = |b: [i64; 3]| {
        (((b[0] - blo[0]) as u64 * dim[1] + (b[1] - blo[1]) as u64) * dim[2]
            + (b[2] - blo[2]) as u64) as usize
    };
    let mut start = vec![0usize; cells + 1];
    for_each_cell(boxes, cell, |c, _| start[c + 1] += 1);
    for c in 0..cells {
        start[c + 1] += start[c];
    }
    let mut fill = start.clone();
    let mut tri_of = vec![0u32; start[cells]];
    for_each_cell(boxes, cell, |c, t| {
        tri_of[fill[c]] = t;
        fill[c] += 1;
    });
    let (d1, d2) = (dim[1] as usize, dim[2] as usize);
    let tasks = (0..cells)
        .filter(|&c| start[c + 1] > start[c])
        .map(|c| {
            let b = [
                blo[0] + (c / (d1 * d2)) as i64,
                blo[1] + ((c / d2) % d1) as i64,
                blo[2] + (c % d2) as i64,
            ];
            (block_key(b), start[c], start[c + 1])
        })
        .collect();
    (tasks, tri_of)
}

/// `f(cell, triangle)` for every region cell of every triangle's box, in triangle order.
#[inline]
fn for_each_cell(
    boxes: &[VoxelBox],
    cell: impl Fn([i64; 3]) -> usize,
    mut f: impl FnMut(usize, u32),
) {
    for (t, b) in boxes.iter().enumerate() {
        if let Some((bl, bh)) = region_range(b) {
            for bx in bl[0]..=bh[0] {
                for by in bl[1]..=bh[1] {
                    for bz in bl[2]..=bh[2] {
                        f(cell([bx, by, bz]), t as u32);
                    }
                }
            }
        }
    }
}

/// [`bin_to_regions`] by sorting `(region key, triangle)` pairs.
fn bin_sorted(boxes: &[VoxelBox]) -> (Vec<(u64, usize, usize)>, Vec<u32>) {
    let mut pairs: Vec<(u64, u32)> = boxes
        .par_iter()
        .enumerate()
        .with_min_len(1024)
        .flat_map_iter(|(t, p)| {
            let (bl, bh) = region_range(p).unwrap_or(([0; 3], [-1; 3]));
            (bl[2]..=bh[2]).flat_map(move |bz| {
                (bl[1]..=bh[1]).flat_map(move |by| {
                    (bl[0]..=bh[0]).map(move |bx| (block_key([bx, by, bz]), t as u32))
                })
            })
        })
        .collect();
    pairs.par_sort_unstable();
    let mut tasks = Vec::new();
    let mut i = 0;
    while i < pairs.len() {
        let j = i + pairs[i..].iter().take_while(|e| e.0 == pairs[i].0).count();
        tasks.push((pairs[i].0, i, j));
        i = j;
    }
    (tasks, pairs.into_iter().map(|e| e.1).collect())
}

/// `⌈x⌉` for finite `|x| < 2⁶³` (inline: `f64::ceil` is a libm call on baseline x86-64).
#[inline]
fn ceil_i64(x: f64) -> i64 {
    let t = x as i64;
    t + ((t as f64) < x) as i64
}

/// `⌊x⌋` for finite `|x| < 2⁶³`.
#[inline]
fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    t - ((t as f64) > x) as i64
}

#[inline]
fn fuse_voxel(v: &mut Voxel, c: Cand, dmax: f64, cos_max: f64) {
    if v.w <= 0.0 {
        *v = Voxel {
            d: c.d as f32,
            w: c.w as f32,
            n: encode_normal(c.n),
        };
        return;
    }
    let (sd, sw) = (v.d as f64, v.w as f64);
    let sn = decode_normal(v.n);
    if (sd - c.d).abs() <= dmax && sn.dot(c.n) >= cos_max {
        let w = sw + c.w;
        v.d = ((sd * sw + c.d * c.w) / w) as f32;
        v.w = w as f32;
        v.n = encode_normal(sn * sw + c.n * c.w);
    } else if c.d.abs() < sd.abs() {
        *v = Voxel {
            d: c.d as f32,
            w: c.w as f32,
            n: encode_normal(c.n),
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every voxel's candidate by brute force: all triangles, every voxel centre of
    /// the 6-point box, no culling — what the prisms and bounds must reproduce.
    fn brute_force(params: &FusionParams, patch: &Patch<'_>) -> Vec<([i64; 3], f64)> {
        let (h, dmax) = (params.voxel_size, params.d_max);
        let ((closed, normals, vw), _) = closed_patch(params, patch);
        let patch = &Patch {
            faces: &closed,
            ..*patch
        };
        let mut best: std::collections::BTreeMap<[i64; 3], (f64, f64)> = Default::default();
        for f in patch.faces {
            let p = f.map(|i| dv(patch.vertices[i as usize]));
            let n = f.map(|i| dv(normals[i as usize]));
            let w = f.map(|i| vw[i as usize]);
            if n.iter().any(|n| n.length_squared() < 0.25) || w.iter().all(|&w| w <= 0.0) {
                continue;
            }
            let nv = NvTriangle::new(p[0], p[1], p[2], n[0], n[1], n[2]);
            if nv.n0.length() <= 0.0 || nv.n0.length().is_nan() {
                continue;
            }
            let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
            for k in 0..3 {
                for s in [-dmax, dmax] {
                    lo = lo.min(p[k] + n[k] * s);
                    hi = hi.max(p[k] + n[k] * s);
                }
            }
            let (lo, hi) = ((lo / h).ceil(), (hi / h).floor());
            for z in lo.z as i64..=hi.z as i64 {
                for y in lo.y as i64..=hi.y as i64 {
                    for x in lo.x as i64..=hi.x as i64 {
                        let q = DVec3::new(x as f64, y as f64, z as f64) * h;
                        let Some(c) = nv.map(q, dmax, 1e-7) else {
                            continue;
                        };
                        let g = c.gamma();
                        let wt = c.alpha * w[0] + c.beta * w[1] + g * w[2];
                        let e = best.entry([x, y, z]).or_insert((f64::INFINITY, 0.0));
                        if c.d.abs() < e.0.abs() {
                            *e = (c.d, wt);
                        }
                    }
                }
            }
        }
        best.into_iter()
            .filter(|(_, (_, w))| *w > 0.0)
            .map(|(k, (d, _))| (k, d))
            .collect()
    }

    #[test]
    fn culled_prisms_find_exactly_the_brute_force_candidates() {
        // noisy, curved, finely sampled patches (faces scatter, some fold over) at
        // two voxel sizes, with dropouts (closed first, as by integration); one patch
        // into an empty grid stores its candidates as-is
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for (n, noise, h) in [(24usize, 0.02, 0.05), (30, 0.06, 0.04), (16, 0.0, 0.1)] {
            let mut v = Vec::new();
            for j in 0..n {
                for i in 0..n {
                    let (x, y) = (
                        i as f64 / (n - 1) as f64 - 0.5,
                        j as f64 / (n - 1) as f64 - 0.5,
                    );
                    let z = 0.6 * (x * x + y * y) + 0.3 * x * y + noise * rnd();
                    v.push([x as f32, y as f32, z as f32]);
                }
            }
            let mut f = Vec::new();
            for j in 0..n as u32 - 1 {
                for i in 0..n as u32 - 1 {
                    let a = j * n as u32 + i;
                    f.push([a, a + 1, a + n as u32 + 1]);
                    f.push([a, a + n as u32 + 1, a + n as u32]);
                }
            }
            // dropouts: cells (two triangles) away from the rim
            let k = n as u32;
            f.retain(|t| {
                let (i, j) = (t[0] % k, t[0] / k);
                !(i > 2 && j > 2 && i < k - 3 && j < k - 3 && (i * 7 + j * 3) % 23 == 0)
            });
            let params = FusionParams {
                voxel_size: h,
                d_max: 4.0 * h,
                cos_max: 0.5,
                taper: 2.0 * h,
                max_hole: 16.0 * h,
            };
            let patch = Patch {
                vertices: &v,
                faces: &f,
                weight: 1.0,
                confidence: None,
            };
            let want = brute_force(&params, &patch);
            let mut grid = SparseGrid::new();
            let rep = integrate_patch(&mut grid, &params, &patch).unwrap();
            assert!(rep.hole_triangles > 0, "n {n}: the dropouts are closed");
            let got: Vec<([i64; 3], f64)> = voxels_of(&grid)
                .into_iter()
                .map(|(c, d, _)| (c, d as f64))
                .collect();
            assert!(want.len() > 500, "{}", want.len());
            assert_eq!(got.len(), want.len(), "n {n} noise {noise}");
            for ((ka, da), (kb, db)) in got.iter().zip(&want) {
                assert_eq!(ka, kb);
                assert!((da - db).abs() <= 1e-6 * h, "{ka:?}: {da} vs {db}");
            }
        }
    }

    /// Every stored voxel as (coordinates, d, w), sorted.
    fn voxels_of(grid: &SparseGrid) -> Vec<([i64; 3], f32, f32)> {
        let mut out: Vec<_> = grid
            .observed(0.0)
            .into_iter()
            .map(|(c, v)| (c, v.d, v.w))
            .collect();
        out.sort_by_key(|a| a.0);
        out
    }

    #[test]
    fn a_patch_prepared_in_runs_gives_what_one_run_gives() {
        // a noisy view with boundary (zero-weight) voxels, prepared all at once and in
        // runs of triangles that cut its regions (uneven run lengths included)
        let (v, f) = crate::fusion::tests::sphere_view([0.3, -0.2, 1.0], 60, 0.004);
        let params = FusionParams {
            voxel_size: 0.02,
            d_max: 0.08,
            cos_max: 0.5,
            taper: 0.06,
            max_hole: 0.0,
        };
        let patch = Patch {
            vertices: &v,
            faces: &f,
            weight: 1.0,
            confidence: None,
        };
        let fused = |run: usize| {
            let c = patch_candidates_in_runs(&params, &patch, &mut Scratch::default(), run);
            let mut grid = SparseGrid::new();
            let rep = fuse_candidates(&mut grid, &params, c.unwrap());
            let mut vox: Vec<_> = grid.observed(0.0);
            vox.sort_by_key(|a| a.0);
            (rep, vox)
        };
        let (one, all) = fused(f.len());
        assert!(all.len() > 1000, "{}", all.len());
        for run in [997, 2048, f.len() - 1] {
            let (rep, vox) = fused(run);
            assert_eq!(
                (rep.candidates, rep.visits, rep.skipped_triangles),
                (one.candidates, one.visits, one.skipped_triangles),
                "runs of {run}"
            );
            assert_eq!(vox, all, "runs of {run}");
        }
    }

    #[test]
    fn far_apart_pieces_bin_by_sorting_and_give_what_each_gives_alone() {
        // two bumpy sheets 5000 voxels apart: the patch's block range is far larger
        // than its triangle count, so binning takes the sorting path
        let (n, h) = (12u32, 0.1);
        let sheet = |off: f32| -> Vec<[f32; 3]> {
            (0..n * n)
                .map(|i| {
                    let (x, y) = ((i % n) as f32 * 0.1, (i / n) as f32 * 0.1);
                    [x + off, y + off, 0.05 * (3.0 * x).sin() * (2.0 * y).cos()]
                })
                .collect()
        };
        let faces: Vec<[u32; 3]> = (0..n - 1)
            .flat_map(|j| {
                (0..n - 1).flat_map(move |i| {
                    let a = j * n + i;
                    [[a, a + 1, a + n + 1], [a, a + n + 1, a + n]]
                })
            })
            .collect();
        let params = FusionParams {
            voxel_size: h,
            d_max: 3.0 * h,
            cos_max: 0.5,
            taper: 2.0 * h,
            max_hole: 0.0,
        };
        let (a, b) = (sheet(0.0), sheet(500.0));
        let mut both_v = a.clone();
        both_v.extend_from_slice(&b);
        let mut both_f = faces.clone();
        both_f.extend(faces.iter().map(|f| f.map(|i| i + n * n)));
        let integrate = |grid: &mut SparseGrid, vertices: &[[f32; 3]], faces: &[[u32; 3]]| {
            let patch = Patch {
                vertices,
                faces,
                weight: 1.0,
                confidence: None,
            };
            integrate_patch(grid, &params, &patch).unwrap();
        };
        let mut together = SparseGrid::new();
        integrate(&mut together, &both_v, &both_f);
        let mut apart = SparseGrid::new();
        integrate(&mut apart, &a, &faces);
        integrate(&mut apart, &b, &faces);
        let (t, s) = (voxels_of(&together), voxels_of(&apart));
        assert!(t.len() > 400, "{}", t.len());
        assert_eq!(t, s);
    }

    #[test]
    fn taper_is_zero_on_the_boundary_and_one_inside() {
        // a 5×5 vertex grid of unit spacing
        let mut v = Vec::new();
        for y in 0..5 {
            for x in 0..5 {
                v.push([x as f32, y as f32, 0.0]);
            }
        }
        let mut f = Vec::new();
        for y in 0..4u32 {
            for x in 0..4u32 {
                let a = y * 5 + x;
                f.push([a, a + 1, a + 6]);
                f.push([a, a + 6, a + 5]);
            }
        }
        let t = boundary_taper(&v, &f, 2.0);
        assert_eq!(t[0], 0.0);
        assert_eq!(t[6], 0.5);
        assert_eq!(t[12], 1.0);
    }

    #[test]
    fn nearer_disagreeing_surface_wins_and_agreeing_ones_average() {
        let mut v = Voxel::default();
        let up = DVec3::Z;
        fuse_voxel(
            &mut v,
            Cand {
                d: 0.2,
                w: 1.0,
                n: up,
            },
            1.0,
            0.5,
        );
        fuse_voxel(
            &mut v,
            Cand {
                d: 0.4,
                w: 1.0,
                n: up,
            },
            1.0,
            0.5,
        );
        assert!((v.d - 0.3).abs() < 1e-6 && v.w == 2.0);
        // the other side of a thin plate: opposite normal, farther → ignored
        fuse_voxel(
            &mut v,
            Cand {
                d: -0.5,
                w: 5.0,
                n: -up,
            },
            1.0,
            0.5,
        );
        assert!((v.d - 0.3).abs() < 1e-6 && v.w == 2.0);
        // nearer and disagreeing → replaces
        fuse_voxel(
            &mut v,
            Cand {
                d: -0.1,
                w: 1.0,
                n: -up,
            },
            1.0,
            0.5,
        );
        assert!((v.d + 0.1).abs() < 1e-6 && v.w == 1.0);
    }
}
