//! Based on: SPEC §6 (paper §4.2, eqs. 5–6): point-to-line mapping of the control
//! model onto the skeleton — every control vertex is attached to one segment, between
//! that segment's two joint planes, with per-vertex parameters that reproduce it
//! exactly at rest.
//!
//! # Attachment
//!
//! A vertex `P` is *bracketed* by segment `p → c` when it lies on the child side of
//! the proximal plane (joint `p`, branch `c`) and on the parent side of every distal
//! plane (joint `c`: one per child branch, or its end-effector plane).
//!
//! 1. **Nearest visible bracketing segment.** Among the bracketing segments no more
//!    than twice as far as the nearest *visible* one — the straight line from `P` to
//!    its nearest point on the segment must not cross the control surface (this keeps
//!    the torso off a thin arm hanging beside it without manual constraint planes) —
//!    the nearest **in units of the segment's radius** wins (beyond the paper). Each
//!    segment's radius `r_k` is the median distance to it of the vertices whose nearest
//!    bracketing segment it is (a first pass without rays); ranking by `d / r_k` keeps
//!    the flank of a thick torso off a thin limb whose bone is nearer. A vertex
//!    bracketed by no visible segment within twice the distance of the nearest visible
//!    one is attached to that nearest visible segment (plain distance) with `α` clamped
//!    (a finger tip or the top of the head beyond its end joint stays on its segment);
//!    from which none is visible, to the nearest (bracketing if any); both fallbacks
//!    are counted in [`BindReport`].
//! 2. **Mesh regularisation** (beyond the paper). Two vertices joined by a mesh edge
//!    should be on the same segment or on segments that meet at a joint plane (one's
//!    child joint is the other's parent joint): only such an edge is seamless (§7).
//!    Iterated conditional modes in vertex order: each vertex takes, among its visible
//!    bracketing candidates of step 1, the one minimising
//!    `d/d_nearest + 0.2·depth + (neighbours on a segment sharing no joint with it)`
//!    (`depth`: levels below the root — between near-equal candidates an ambiguous
//!    vertex stays nearer the trunk). Counted in [`BindReport::regularised`].
//! 3. **Seam blending** (beyond the paper, [`super::seam_blend`]): around the edges that
//!    still join segments sharing no joint (the armpit, the inner thighs, the face bones
//!    of one hub) a vertex also carries the terms of the segments nearby on the surface,
//!    with weights ramping linearly from the seam mixture to zero over twice the distance
//!    to the nearest bone, then smoothed over a few sweeps of neighbour averaging, so those
//!    seams stretch instead of tearing ([`BindReport::seam_blended`]).
//!
//! Segments with both joints outside the mesh (face bones of a game rig, a tongue in an
//! open mouth) are never attached ([`BindReport::outside_segments`]). User
//! [`Constraint`] planes forbid segments on one side (also for the seam blend).
//! Zero-length segments (e.g. CMU `LHipJoint`) are never attached (reported).
//!
//! # Parameters (one [`Term`] per distal plane)
//!
//! With `s = normalize(J_c − J_p)` and planes `k ∈ {i = proximal, j = distal}`: the line
//! `P + t s` meets plane `k` at `t_k = y_k·(J_k − P)/(y_k·s)`; `α = t_j/(t_j − t_i)`;
//! `r_k = P + t_k s − J_k` stored in frame coordinates `(r·x_k, r·y_k, r·z_k)` (the `y`
//! part is zero for a plane point; clamped and oblique fallbacks put the residual there
//! so that `P = α(J_i + r_i) + (1 − α)(J_j + r_j)` holds exactly at rest in every case).
//! The radii `ρ_k = |r_k|` and angles `θ_k` of SPEC §6 are the polar form of the
//! `(x, z)` coordinates. Also stored: the rest distance `d0` to the segment and the rest
//! *plane distance factor* `f_k` used by the seamless thinning correction of
//! [`crate::deform`] (§7).
//!
//! **Branching joints** (a distal joint with several children, e.g. the chest with
//! neck and clavicles): one term per distal plane, blended with fixed weights
//! `w_g ∝ Π_{h≠g} side_h²` from the rest signed distances to those planes — a vertex on
//! plane `g` has `w_g = 1`, so it lands where the vertex of the next segment lands, and
//! the weights vary continuously in between. A hub's parent segment that the seam blend
//! brings into a vertex of another segment takes its branch weights from the blend
//! instead ([`hub_branch_weights`]): on CMU 05_06 the plane-distance weights switched
//! between the toe branches of two neighbouring foot vertices (whose five shin terms
//! land up to ≈ 10 cm apart with the foot bent hard) and tore an edge 7.9×; with the
//! blend's branch weights the clip's worst edge is 5.2×.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::math::{dv, DVec3};
use crate::mesh::TriMesh;
use crate::skeleton::{rest_world, skeleton_size, Frame, JointPlanes, Skeleton};
use crate::spatial::AabbTree;

use super::seam_blend::seam_weights;
use crate::mesh::EdgeGraph;

/// A user constraint plane: vertices on its positive side (`normal·(P − point) > 0`)
/// may not attach to the `forbidden` segments (the paper's manual shoulder planes).
#[derive(Debug, Clone, PartialEq)]
pub struct Constraint {
    /// a point of the plane
    pub point: [f64; 3],
    /// the plane normal (need not be unit; must be non-zero)
    pub normal: [f64; 3],
    /// forbidden segments, each named by its child joint index
    pub forbidden: Vec<usize>,
}

/// One (segment, distal plane) combination: the frames a [`Term`] interpolates between.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pair {
    /// the segment's child joint `c`
    pub segment: usize,
    /// the segment's parent joint `p`
    pub parent: usize,
    /// proximal frame index (joint `p`, branch `c`) into [`JointPlanes::keys`]
    pub prox: usize,
    /// distal frame index (joint `c`, one of its branches or its end frame)
    pub dist: usize,
    /// rest twist angle (radians) from the proximal to the distal frame about the segment
    pub twist0: f64,
}

/// The per-vertex parameters for one distal plane of the attached segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Term {
    /// index into [`SkeletonBinding::pairs`]
    pub pair: u32,
    /// blend weight of this term (the terms of a vertex sum to 1)
    pub weight: f64,
    /// `α`: 1 on the proximal plane, 0 on the distal plane
    pub alpha: f64,
    /// `r_i` in the proximal frame: `(r·x, r·y, r·z)`; `(ρ_i cos θ_i, ·, ρ_i sin θ_i)`
    pub prox: [f64; 3],
    /// `r_j` in the distal frame
    pub dist: [f64; 3],
    /// rest plane distance factor at the proximal plane (see [`plane_factor`])
    pub f_prox: f64,
    /// rest plane distance factor at the distal plane
    pub f_dist: f64,
    /// rest Euclidean distance from the vertex to its segment
    pub d0: f64,
}

/// What binding found (every fallback counted).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BindReport {
    /// number of control vertices
    pub vertices: usize,
    /// vertices bracketed by the planes of the segment they are attached to
    pub bracketed: usize,
    /// vertices bracketed by no allowed segment: nearest segment, `α` clamped
    pub clamped: usize,
    /// vertices from which no allowed segment is visible (its nearest point hidden
    /// behind the surface): the nearest (bracketing if any) was taken anyway
    pub occluded: usize,
    /// vertices for which a constraint plane forbade at least one segment
    pub constrained: usize,
    /// vertices for which the constraints forbade every segment (constraints ignored)
    pub unconstrained: usize,
    /// terms whose plane was nearly parallel to the segment (mapped by the foot
    /// parameter instead of the plane intersection; still exact at rest)
    pub oblique: usize,
    /// vertices blended over several distal planes (branching joints)
    pub branch_blended: usize,
    /// zero-length segments (child joint indices): never attached
    pub skipped_segments: Vec<usize>,
    /// joints that are not inside the control mesh (ray-parity test)
    pub joints_outside: Vec<usize>,
    /// segments (child joint indices) with both joints outside the mesh: never attached
    pub outside_segments: Vec<usize>,
    /// vertices blending the segments of a nearby seam (see [`BindReport::seam_edges`])
    pub seam_blended: usize,
    /// vertices moved to another segment by the mesh regularisation (a vertex whose
    /// segment shares no joint with its neighbours' segments takes a candidate that does)
    pub regularised: usize,
    /// mesh edges whose two vertices are attached to segments sharing no joint (after
    /// the regularisation): the seams the deformation blends across
    pub seam_edges: usize,
    /// #J: number of vertices attached to the segment ending at each joint (0 for the root)
    pub per_segment: Vec<usize>,
}

/// The point-to-line binding of a control model to a skeleton (SPEC §6).
/// Build with [`SkeletonBinding::bind`]; deform with [`crate::deform`].
#[derive(Debug, Clone)]
pub struct SkeletonBinding {
    pub(crate) skeleton: Skeleton,
    pub(crate) planes: JointPlanes,
    pub(crate) rest: Vec<[f32; 3]>,
    pub(crate) pairs: Vec<Pair>,
    pub(crate) offsets: Vec<u32>,
    pub(crate) terms: Vec<Term>,
    pub(crate) segment: Vec<u32>,
    pub(crate) report: BindReport,
    pub(crate) size: f64,
}

/// Plane distance factor `f(c)`: the distance from a point `J + ρ u` of a joint plane to
/// the two segments meeting at the joint is `ρ f(c)`, with `c = u·a` the cosine between
/// the in-plane direction and either segment direction (equal for a bisecting plane):
/// `f = 1` when `c ≤ 0` (the point is behind both segments, nearest to the joint),
/// else `sqrt(1 − c²)`.
#[inline]
pub fn plane_factor(c: f64) -> f64 {
    if c <= 0.0 {
        1.0
    } else {
        (1.0 - c * c).max(0.0).sqrt()
    }
}

#[inline]
pub(crate) fn v3(a: [f64; 3]) -> DVec3 {
    DVec3::new(a[0], a[1], a[2])
}

/// Twist angle (radians, in `(−π, π]`) that turns frame `a`'s in-plane axes onto frame
/// `b`'s about the unit axis `s` (least-squares over `x` and `z`).
pub(crate) fn twist_angle(a: &Frame, b: &Frame, s: DVec3) -> f64 {
    let mut num = 0.0;
    let mut den = 0.0;
    for (u, v) in [(a.x, b.x), (a.z, b.z)] {
        let (u, v) = (v3(u), v3(v));
        num += u.cross(v).dot(s);
        den += u.dot(v) - u.dot(s) * v.dot(s);
    }
    num.atan2(den)
}

/// Distance from `p` to the segment `a + λ s`, `λ ∈ [0, len]` (`s` unit).
#[inline]
fn segment_distance(p: DVec3, a: DVec3, s: DVec3, len: f64) -> (f64, DVec3) {
    let l = (p - a).dot(s).clamp(0.0, len);
    let foot = a + l * s;
    ((p - foot).length(), foot)
}

struct Segment {
    child: usize,
    parent: usize,
    prox: usize,
    dist: std::ops::Range<usize>,
    a: DVec3,
    b: DVec3,
    s: DVec3,
    len: f64,
    depth: usize,
}

/// The segment chosen for a vertex.
#[derive(Clone, Copy, Default)]
struct Choice {
    /// index into the bind's segment list
    seg: usize,
    bracketed: bool,
    occluded: bool,
    constrained: bool,
    unconstrained: bool,
}

/// A segment a vertex may take in the regularisation, with its unary cost.
#[derive(Clone, Copy)]
struct Cand {
    seg: usize,
    cost: f64,
    bracketed: bool,
}

/// At most this many alternatives per vertex enter the regularisation.
const MAX_ALTERNATIVES: usize = 8;
/// Cost of one mesh edge joining two segments that share no joint (regularisation).
const CONFLICT_COST: f64 = 1.0;
/// Regularisation cost per level of the skeleton hierarchy (segment depth): between
/// near-equal candidates an ambiguous vertex stays with the segment nearer the root.
const TRUNK_BIAS: f64 = 0.2;
/// Terms of the seam blend (other segments than the vertex's own) lighter than this are
/// dropped and the rest renormalised (each term is exact at rest, so the rest pose stays
/// exact). Dropping makes a small jump in the weights: with the earlier blend profile at
/// 3% the MakeHuman walk's worst edge was 2.25×, at 1% 2.08×, at 0 2.07×.
const MIN_SEAM_TERM: f64 = 0.01;
/// Blend radius around seams in units of the vertex's distance to the nearest segment.
/// Measured on the MakeHuman body with the linear ramp and smoothing of
/// [`super::seam_blend`] (worst edge stretch over CMU 02_01 / 01_01 / 05_06, smallest walk
/// volume; CesiumMan, 40 random poses ≤ 45°): 1.5 → 1.68 / 3.9 / 8.9, 0.968, 2.52;
/// 2 → 1.59 / 3.4 / 7.9, 0.960, 2.10; 2.5 → 1.67 / 3.4 / 7.4, 0.952, 1.68 (wider costs
/// volume: the blend of positions cuts the corner between two segments). With the earlier
/// blend profile and a 3% threshold: 1 → 2.68 / 6.3 / 8.0; 1.5 → 2.28 / 5.8 / 6.8;
/// 2 → 2.25 / 4.8 / 5.9.
const SEAM_WIDTH: f64 = 2.0;
/// Sweeps of the regularisation at most (it stops when nothing changes).
const MAX_SWEEPS: usize = 50;

impl SkeletonBinding {
    /// Bind the control mesh `control` (#V vertices) to `skeleton` at its rest pose.
    ///
    /// Errors: an empty mesh; a skeleton without a segment of non-zero length; a
    /// skeleton of which no joint lies inside the mesh; a constraint with a zero or
    /// non-finite normal or a forbidden index that is not a segment (names the row).
    pub fn bind(
        control: &TriMesh,
        skeleton: &Skeleton,
        constraints: &[Constraint],
    ) -> Result<SkeletonBinding> {
        let verts = control.vertices();
        if verts.is_empty() {
            return Err(Error::Empty {
                what: "control mesh (no vertices)".into(),
            });
        }
        let nj = skeleton.len();
        for (i, c) in constraints.iter().enumerate() {
            let n = v3(c.normal);
            if !(v3(c.point).is_finite() && n.is_finite()) || n.length() == 0.0 {
                return Err(Error::invalid(format!(
                    "constraints[{i}]: point {:?} and normal {:?} must be finite and the \
                     normal non-zero",
                    c.point, c.normal
                )));
            }
            for &f in &c.forbidden {
                if f >= nj || skeleton.parent(f).is_none() {
                    return Err(Error::invalid(format!(
                        "constraints[{i}]: forbidden segment {f} is not a segment; name a \
                         segment by its child joint (0..{nj}, not the root {})",
                        skeleton.root()
                    )));
                }
            }
        }
        let planes = JointPlanes::new(skeleton);
        let world = rest_world(skeleton);
        let size = skeleton_size(skeleton).max(control.diagonal());
        let eps = 1e-9 * size.max(f64::MIN_POSITIVE);
        let mut report = BindReport {
            vertices: verts.len(),
            per_segment: vec![0; nj],
            ..Default::default()
        };
        let mut segments = Vec::new();
        for (p, c) in skeleton.segments() {
            let a = v3(world.positions[p]);
            let d = v3(world.positions[c]) - a;
            let len = d.length();
            if len <= eps {
                report.skipped_segments.push(c);
                continue;
            }
            let Some((prox, dist)) = planes.segment_frames(c) else {
                continue;
            };
            segments.push(Segment {
                child: c,
                parent: p,
                prox,
                dist,
                a,
                b: a + d,
                s: d / len,
                len,
                depth: {
                    let mut k = 0;
                    let mut j = c;
                    while let Some(q) = skeleton.parent(j) {
                        k += 1;
                        j = q;
                    }
                    k
                },
            });
        }
        if segments.is_empty() {
            return Err(Error::invalid(format!(
                "skeleton has no segment of non-zero length ({nj} joints, all at the same \
                 place): nothing to attach the control model to"
            )));
        }
        // Pairs: every segment × distal frame, in segment order.
        let rest = planes.rest();
        let mut pairs = Vec::new();
        let mut first_pair = vec![0usize; nj];
        for seg in &segments {
            first_pair[seg.child] = pairs.len();
            for kd in seg.dist.clone() {
                pairs.push(Pair {
                    segment: seg.child,
                    parent: seg.parent,
                    prox: seg.prox,
                    dist: kd,
                    twist0: twist_angle(&rest.frames[seg.prox], &rest.frames[kd], seg.s),
                });
            }
        }
        let tree = if control.faces().is_empty() {
            None
        } else {
            Some(AabbTree::build(verts, control.faces())?)
        };
        // Joints inside the mesh (ray parity by the nearest hit's side, 3 directions).
        if let Some(tree) = &tree {
            let dirs = [
                DVec3::new(0.5773, 0.5774, 0.5775),
                DVec3::new(-0.6, 0.48, -0.64),
                DVec3::new(0.36, -0.8, 0.48),
            ];
            for (j, p) in world.positions.iter().enumerate() {
                let inside = dirs
                    .iter()
                    .filter(|d| {
                        tree.ray(v3(*p), **d, f64::INFINITY)
                            .is_some_and(|h| !h.front)
                    })
                    .count();
                if inside < 2 {
                    report.joints_outside.push(j);
                }
            }
            if report.joints_outside.len() == nj {
                return Err(Error::invalid(format!(
                    "the skeleton lies outside the control mesh (none of its {nj} joints is \
                     inside the closed surface); fit the skeleton into the model first"
                )));
            }
            let outside = |j: usize| report.joints_outside.binary_search(&j).is_ok();
            let before: Vec<usize> = segments.iter().map(|s| s.child).collect();
            segments.retain(|s| !(outside(s.parent) && outside(s.child)));
            report.outside_segments = before
                .into_iter()
                .filter(|c| !segments.iter().any(|s| s.child == *c))
                .collect();
            if segments.is_empty() {
                return Err(Error::invalid(format!(
                    "every segment of the skeleton lies outside the control mesh ({nj} \
                     joints); fit the skeleton into the model first"
                )));
            }
        }

        #[derive(Default)]
        struct Out {
            terms: Vec<Term>,
            segment: u32,
            bracketed: bool,
            occluded: bool,
            constrained: bool,
            unconstrained: bool,
            oblique: usize,
            branch_blended: bool,
            seam_blended: bool,
        }
        let frames = &rest.frames;
        // `scale[k]`: the factor segment `k`'s distances are ranked by (1 / its radius)
        let choose = |v: usize, scale: &[f64], collect: bool| -> (Choice, Vec<Cand>) {
            let p = dv(verts[v]);
            let mut out = Choice::default();
            let mut alts = Vec::new();
            let allowed = |seg: &Segment| {
                constraints.iter().all(|c| {
                    v3(c.normal).dot(p - v3(c.point)) <= 0.0 || !c.forbidden.contains(&seg.child)
                })
            };
            let mut cands: Vec<(bool, f64, usize)> = Vec::with_capacity(segments.len());
            let mut any_allowed = false;
            for (k, seg) in segments.iter().enumerate() {
                if !allowed(seg) {
                    out.constrained = true;
                    continue;
                }
                any_allowed = true;
                let br = frames[seg.prox].side(p.to_array()) >= -eps
                    && seg
                        .dist
                        .clone()
                        .all(|kd| frames[kd].side(p.to_array()) <= eps);
                let (d, _) = segment_distance(p, seg.a, seg.s, seg.len);
                cands.push((br, d, k));
            }
            if !any_allowed {
                out.unconstrained = true;
                for (k, seg) in segments.iter().enumerate() {
                    let (d, _) = segment_distance(p, seg.a, seg.s, seg.len);
                    cands.push((false, d, k));
                }
            }
            cands.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.2.cmp(&b.2)));
            // visible: the straight line from P to its nearest point on the segment stays
            // inside (crosses no part of the surface)
            let visible = |k: usize| -> bool {
                let Some(tree) = tree.as_ref().filter(|_| collect) else {
                    return true;
                };
                let seg = &segments[k];
                let (_, foot) = segment_distance(p, seg.a, seg.s, seg.len);
                let d = (foot - p).length();
                if d <= 1e-6 * size {
                    return true;
                }
                let dir = foot - p;
                tree.ray(p + 1e-3 * dir, dir, 1.0 - 2e-3).is_none()
            };
            // among the visible bracketing segments no more than twice as far as the
            // nearest visible one, the nearest in units of the segment's radius; none:
            // that nearest visible one (α clamped); none visible: the nearest bracketing
            // (else nearest) segment, counted as occluded
            let mut nearest_visible: Option<(bool, f64, usize)> = None;
            let mut pick: Option<(bool, f64, usize)> = None;
            for &c in &cands {
                if let Some(nv) = nearest_visible {
                    if c.1 > 2.0 * nv.1 + eps {
                        break;
                    }
                }
                if !visible(c.2) {
                    continue;
                }
                if nearest_visible.is_none() {
                    nearest_visible = Some(c);
                }
                if !c.0 {
                    continue;
                }
                if collect && alts.len() < MAX_ALTERNATIVES {
                    // unary cost of the regularisation: distance over the nearest visible
                    // one, plus the trunk bias
                    let near = nearest_visible.map_or(c.1, |n| n.1).max(eps);
                    alts.push(Cand {
                        seg: c.2,
                        cost: c.1 / near + TRUNK_BIAS * segments[c.2].depth as f64,
                        bracketed: true,
                    });
                }
                if pick.is_none_or(|q| c.1 * scale[c.2] < q.1 * scale[q.2]) {
                    pick = Some(c);
                }
                if !collect {
                    // pass 1 ranks by plain distance: the first is the nearest
                    break;
                }
            }
            let (chosen, bracketed, occluded) = match (pick, nearest_visible) {
                (Some(c), _) => (c.2, true, false),
                (None, Some(c)) => (c.2, false, false),
                (None, None) => {
                    let c = cands.iter().find(|c| c.0).unwrap_or(&cands[0]);
                    (c.2, c.0, true)
                }
            };
            out.seg = chosen;
            out.bracketed = bracketed;
            out.occluded = occluded;
            if collect && !alts.iter().any(|a| a.seg == chosen) {
                // a fallback (nothing visible brackets the vertex): no alternative
                alts.push(Cand {
                    seg: chosen,
                    cost: 2.0,
                    bracketed,
                });
            }
            (out, alts)
        };
        let choose_all = |scale: &[f64], collect: bool| -> Vec<(Choice, Vec<Cand>)> {
            (0..verts.len())
                .into_par_iter()
                .with_min_len(64)
                .map(|v| choose(v, scale, collect))
                .collect()
        };
        // Pass 1 (no visibility rays): nearest bracketing segment by plain distance, for
        // the segment radii; pass 2: distances in units of each segment's radius (the
        // median distance of its pass-1 vertices), so that a thick torso keeps its flank
        // against a thin limb whose bone is nearer, with visibility and the candidates
        // of the regularisation.
        let first = choose_all(&vec![1.0; segments.len()], false);
        let scale = segment_scales(
            &segments,
            &first
                .iter()
                .map(|(c, _)| (c.seg, c.bracketed && !c.occluded))
                .collect::<Vec<_>>(),
            verts,
        );
        drop(first);
        let (mut choices, alts): (Vec<Choice>, Vec<Vec<Cand>>) =
            choose_all(&scale, true).into_iter().unzip();
        let nb = EdgeGraph::new(verts.len(), control.faces());
        let compat = compatibility(&segments, 1e-6 * size);
        let ns = segments.len();
        report.regularised = regularise(&nb, &compat, &alts, &mut choices);
        // seam blending: around edges between segments that share no joint
        let labels: Vec<usize> = choices.iter().map(|c| c.seg).collect();
        // blend radius: a continuous function of the position (the distance to the
        // nearest segment), so that neighbours on either side of a seam agree on it
        let radius: Vec<f64> = (0..verts.len())
            .into_par_iter()
            .with_min_len(256)
            .map(|v| {
                let p = dv(verts[v]);
                SEAM_WIDTH
                    * segments
                        .iter()
                        .map(|seg| segment_distance(p, seg.a, seg.s, seg.len).0)
                        .fold(f64::INFINITY, f64::min)
            })
            .collect();
        let blend = seam_weights(verts, &nb, &labels, |a, b| compat[a * ns + b], &radius);
        report.seam_edges = blend.seam_edges;
        let attach = |v: usize| -> Out {
            let p = dv(verts[v]);
            let ch = choices[v];
            let mut out = Out {
                bracketed: ch.bracketed,
                occluded: ch.occluded,
                constrained: ch.constrained,
                unconstrained: ch.unconstrained,
                ..Default::default()
            };
            out.segment = segments[ch.seg].child as u32;
            // the own segment first, then the seam blend's others that no constraint
            // plane forbids here
            let mut mix: Vec<(usize, f64)> = if blend.weights[v].is_empty() {
                vec![(ch.seg, 1.0)]
            } else {
                blend.weights[v]
                    .iter()
                    .copied()
                    .filter(|&(k, _)| {
                        k == ch.seg
                            || constraints.iter().all(|c| {
                                v3(c.normal).dot(p - v3(c.point)) <= 0.0
                                    || !c.forbidden.contains(&segments[k].child)
                            })
                    })
                    .collect()
            };
            let total: f64 = mix.iter().map(|m| m.1).sum();
            for m in &mut mix {
                m.1 /= total;
            }
            out.seam_blended = mix.len() > 1;
            for &(k, wk) in &mix {
                let seg = &segments[k];
                let d0 = segment_distance(p, seg.a, seg.s, seg.len).0;
                let dist: Vec<usize> = seg.dist.clone().collect();
                let sides: Vec<f64> = dist
                    .iter()
                    .map(|&kd| frames[kd].side(p.to_array()))
                    .collect();
                let weights = if k != ch.seg && dist.len() > 1 {
                    hub_branch_weights(&mix, k, &dist, &segments, planes.keys(), skeleton)
                        .unwrap_or_else(|| branch_weights(&sides))
                } else {
                    branch_weights(&sides)
                };
                for (g, &kd) in dist.iter().enumerate() {
                    let (mut t, oblique) =
                        map_term(p, &frames[seg.prox], &frames[kd], seg.s, seg.len);
                    if k == ch.seg {
                        out.oblique += oblique as usize;
                        out.branch_blended |= dist.len() > 1;
                    }
                    t.pair = (first_pair[seg.child] + g) as u32;
                    t.weight = wk * weights[g];
                    t.d0 = d0;
                    // the seam blend's small contributions are dropped (speed)
                    if k == ch.seg || t.weight >= MIN_SEAM_TERM {
                        out.terms.push(t);
                    }
                }
            }
            if out.seam_blended {
                let total: f64 = out.terms.iter().map(|t| t.weight).sum();
                for t in &mut out.terms {
                    t.weight /= total;
                }
            }
            out
        };
        let outs: Vec<Out> = (0..verts.len())
            .into_par_iter()
            .with_min_len(64)
            .map(attach)
            .collect();
        let mut offsets = Vec::with_capacity(verts.len() + 1);
        let mut terms = Vec::with_capacity(verts.len());
        let mut segment = Vec::with_capacity(verts.len());
        offsets.push(0u32);
        for o in outs {
            report.bracketed += o.bracketed as usize;
            report.clamped += (!o.bracketed) as usize;
            report.occluded += o.occluded as usize;
            report.constrained += o.constrained as usize;
            report.unconstrained += o.unconstrained as usize;
            report.oblique += o.oblique;
            report.branch_blended += o.branch_blended as usize;
            report.seam_blended += o.seam_blended as usize;
            report.per_segment[o.segment as usize] += 1;
            segment.push(o.segment);
            terms.extend(o.terms);
            offsets.push(terms.len() as u32);
        }
        Ok(SkeletonBinding {
            skeleton: skeleton.clone(),
            planes,
            rest: verts.to_vec(),
            pairs,
            offsets,
            terms,
            segment,
            report,
            size,
        })
    }

    /// What binding found.
    pub fn report(&self) -> &BindReport {
        &self.report
    }

    /// The skeleton bound to.
    pub fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }

    /// The joint-plane layout used (frames of [`crate::skeleton::JointPlanes`]).
    pub fn planes(&self) -> &JointPlanes {
        &self.planes
    }

    /// Rest positions of the control vertices, #V×3.
    pub fn rest_positions(&self) -> &[[f32; 3]] {
        &self.rest
    }

    /// Number of control vertices #V.
    pub fn len(&self) -> usize {
        self.rest.len()
    }

    /// True when there are no control vertices (never, for a successful bind).
    pub fn is_empty(&self) -> bool {
        self.rest.is_empty()
    }

    /// The segment each vertex is attached to, #V (its child joint index).
    pub fn segments(&self) -> &[u32] {
        &self.segment
    }

    /// The (segment, distal frame) pairs terms refer to.
    pub fn pairs(&self) -> &[Pair] {
        &self.pairs
    }

    /// The terms of vertex `v` (one per distal plane of its segment).
    pub fn terms_of(&self, v: usize) -> &[Term] {
        &self.terms[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }

    /// Size used for tolerances: the larger of the skeleton's and the mesh's diagonal.
    pub fn size(&self) -> f64 {
        self.size
    }
}

/// #S×#S: whether two segments meet at a joint plane (one's child joint is the other's
/// parent joint), are the same segment, or coincide (both ends within `tol`).
fn compatibility(segments: &[Segment], tol: f64) -> Vec<bool> {
    let ns = segments.len();
    let close = |a: DVec3, b: DVec3| (a - b).length() <= tol;
    let mut compat = vec![false; ns * ns];
    for (k, sk) in segments.iter().enumerate() {
        for (l, sl) in segments.iter().enumerate() {
            compat[k * ns + l] = k == l
                || sk.child == sl.parent
                || sl.child == sk.parent
                || (close(sk.a, sl.a) && close(sk.b, sl.b));
        }
    }
    compat
}

/// Mesh regularisation of the attachment (beyond the paper). Two vertices joined by a
/// mesh edge should be attached to the same segment or to segments that meet at a joint
/// (one's child joint is the other's parent joint; coincident joints count as one):
/// only then does the edge cross a joint plane the deformation is seamless across.
/// Iterated conditional modes over the vertices in index order (deterministic): each
/// vertex takes, among its visible candidates `alts`, the one minimising
/// `cost + CONFLICT_COST · (neighbours on segments sharing no joint with it)`; the total
/// energy decreases strictly, so the sweeps end. Returns the number of vertices moved.
fn regularise(
    nb: &EdgeGraph,
    compat: &[bool],
    alts: &[Vec<Cand>],
    choices: &mut [Choice],
) -> usize {
    let n = choices.len();
    let ns = (compat.len() as f64).sqrt().round() as usize;
    let nbr = |v: usize| nb.neighbours(v).iter().map(|&w| w as usize);
    let initial: Vec<usize> = choices.iter().map(|c| c.seg).collect();
    for _ in 0..MAX_SWEEPS {
        let mut changed = 0;
        for v in 0..n {
            if alts[v].len() < 2 {
                continue;
            }
            let energy = |k: usize| {
                nbr(v).filter(|&w| !compat[k * ns + choices[w].seg]).count() as f64 * CONFLICT_COST
            };
            let cur = choices[v].seg;
            let cur_cost = alts[v]
                .iter()
                .find(|c| c.seg == cur)
                .map_or(2.0, |c| c.cost);
            let mut best = (cur_cost + energy(cur), cur, choices[v].bracketed);
            for c in &alts[v] {
                if c.seg == cur {
                    continue;
                }
                let e = c.cost + energy(c.seg);
                if e < best.0 - 1e-9 {
                    best = (e, c.seg, c.bracketed);
                }
            }
            if best.1 != cur {
                choices[v].seg = best.1;
                choices[v].bracketed = best.2;
                changed += 1;
            }
        }
        if changed == 0 {
            break;
        }
    }
    (0..n).filter(|&v| choices[v].seg != initial[v]).count()
}

/// Ranking factor per segment (#segments): `1 / r_k` with `r_k` the median distance to
/// segment `k` of the vertices `first` attached to it cleanly (`(segment index, clean)`
/// per vertex); segments with fewer than [`MIN_RADIUS_SAMPLES`] clean vertices take the
/// median radius of all segments. All factors are scaled so that the median is 1.
fn segment_scales(segments: &[Segment], first: &[(usize, bool)], verts: &[[f32; 3]]) -> Vec<f64> {
    let mut samples: Vec<Vec<f64>> = vec![Vec::new(); segments.len()];
    for (v, &(k, clean)) in first.iter().enumerate() {
        if clean {
            let seg = &segments[k];
            samples[k].push(segment_distance(dv(verts[v]), seg.a, seg.s, seg.len).0);
        }
    }
    let median = |x: &mut Vec<f64>| -> f64 {
        x.sort_by(f64::total_cmp);
        x[x.len() / 2]
    };
    let radius: Vec<Option<f64>> = samples
        .iter_mut()
        .map(|x| {
            (x.len() >= MIN_RADIUS_SAMPLES)
                .then(|| median(x))
                .filter(|r| *r > 0.0)
        })
        .collect();
    let mut known: Vec<f64> = radius.iter().flatten().copied().collect();
    if known.is_empty() {
        return vec![1.0; segments.len()];
    }
    let typical = median(&mut known);
    radius
        .iter()
        .map(|r| typical / r.unwrap_or(typical))
        .collect()
}

/// Segments with fewer cleanly attached vertices than this take the typical radius.
const MIN_RADIUS_SAMPLES: usize = 8;

/// Weights over the distal planes from the rest signed distances `sides` (#G):
/// `w_g ∝ Π_{h≠g} side_h²`, so a vertex on plane `g` takes `w_g = 1`.
fn branch_weights(sides: &[f64]) -> Vec<f64> {
    if sides.len() == 1 {
        return vec![1.0];
    }
    let raw: Vec<f64> = (0..sides.len())
        .map(|g| {
            sides
                .iter()
                .enumerate()
                .filter(|(h, _)| *h != g)
                .map(|(_, s)| s * s)
                .product::<f64>()
        })
        .collect();
    let sum: f64 = raw.iter().sum();
    if sum > 0.0 && sum.is_finite() {
        raw.iter().map(|w| w / sum).collect()
    } else {
        vec![1.0 / sides.len() as f64; sides.len()]
    }
}

/// Branch weights of a segment `k` blended in by the seam blend whose distal joint is a
/// hub: the blend's weights of the segments in each branch (the child segment starting
/// at distal frame `g` and everything below it), normalised; `None` when no branch of
/// the hub is in the mixture.
fn hub_branch_weights(
    mix: &[(usize, f64)],
    k: usize,
    dist: &[usize],
    segments: &[Segment],
    keys: &[crate::skeleton::FrameKey],
    skeleton: &Skeleton,
) -> Option<Vec<f64>> {
    let mut w = vec![0.0; dist.len()];
    for &(l, wl) in mix {
        if l == k {
            continue;
        }
        let mut j = segments[l].child;
        loop {
            if let Some(g) = dist.iter().position(|&kd| keys[kd].child == Some(j)) {
                w[g] += wl;
                break;
            }
            match skeleton.parent(j) {
                Some(q) if q != segments[k].child => j = q,
                _ => break,
            }
        }
    }
    let sum: f64 = w.iter().sum();
    (sum > 0.0).then(|| w.iter().map(|x| x / sum).collect())
}

/// The mapping of `p` between the proximal frame `fi` and distal frame `fj` of a
/// segment with unit direction `s` and length `len`. Returns the term (pair, weight and
/// `d0` left for the caller) and whether the oblique fallback was used.
fn map_term(p: DVec3, fi: &Frame, fj: &Frame, s: DVec3, len: f64) -> (Term, bool) {
    let (ji, jj) = (v3(fi.origin), v3(fj.origin));
    let (yi, yj) = (v3(fi.y), v3(fj.y));
    let (ci, cj) = (yi.dot(s), yj.dot(s));
    const MIN_COS: f64 = 0.1;
    let mut oblique = ci < MIN_COS || cj < MIN_COS;
    let (mut alpha, mut ri, mut rj) = (0.0, DVec3::ZERO, DVec3::ZERO);
    if !oblique {
        let ti = yi.dot(ji - p) / ci;
        let tj = yj.dot(jj - p) / cj;
        let gap = tj - ti;
        if gap > 1e-12 * len {
            let a = tj / gap;
            let ac = a.clamp(0.0, 1.0);
            // residual shared by both plane points when α is clamped
            let e = (ac * ti + (1.0 - ac) * tj) * s;
            alpha = ac;
            ri = p + ti * s - ji - e;
            rj = p + tj * s - jj - e;
        } else {
            oblique = true;
        }
    }
    if oblique {
        alpha = (1.0 - (p - ji).dot(s) / len).clamp(0.0, 1.0);
        ri = p - ji;
        rj = p - jj;
    }
    let coords = |f: &Frame, r: DVec3| [r.dot(v3(f.x)), r.dot(v3(f.y)), r.dot(v3(f.z))];
    let prox = coords(fi, ri);
    let dist = coords(fj, rj);
    let factor = |f: &Frame, c: [f64; 3], sign: f64| {
        let u = c[0] * v3(f.x) + c[2] * v3(f.z);
        let l = u.length();
        if l > 0.0 {
            plane_factor(sign * u.dot(s) / l)
        } else {
            1.0
        }
    };
    (
        Term {
            pair: 0,
            weight: 1.0,
            alpha,
            prox,
            dist,
            f_prox: factor(fi, prox, 1.0),
            f_dist: factor(fj, dist, -1.0),
            d0: 0.0,
        },
        oblique,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::deform::testkit::{cylinder_chain, dist};
    use crate::deform::Deformer;
    use crate::math::DQuat;
    use crate::skeleton::Pose;

    /// root(0) → 1 → {2 (left-up), 3 (right-up)}: a branching joint at 1.
    fn y_skeleton() -> Skeleton {
        Skeleton::new(
            vec!["root".into(), "hub".into(), "l".into(), "r".into()],
            vec![None, Some(0), Some(1), Some(1)],
            vec![[0.0; 3], [0.0, 1.0, 0.0], [-0.6, 0.8, 0.0], [0.6, 0.8, 0.0]],
            None,
        )
        .unwrap()
    }

    #[test]
    fn a_hub_blended_in_by_the_seam_blend_follows_the_blend_of_its_branches() {
        // root(0) → hub(1) → {l(2) → l2(4), r(3)}: the hub's parent segment blended into a
        // vertex whose mixture holds the left branch (its child segment and the one below)
        // and the right one takes its branch weights from that mixture, not from the
        // distances to the planes
        let s = Skeleton::new(
            vec![
                "root".into(),
                "hub".into(),
                "l".into(),
                "r".into(),
                "l2".into(),
            ],
            vec![None, Some(0), Some(1), Some(1), Some(2)],
            vec![
                [0.0; 3],
                [0.0, 1.0, 0.0],
                [-0.6, 0.8, 0.0],
                [0.6, 0.8, 0.0],
                [0.0, 1.0, 0.0],
            ],
            None,
        )
        .unwrap();
        let planes = JointPlanes::new(&s);
        let seg = |parent: usize, child: usize| Segment {
            child,
            parent,
            prox: 0,
            dist: planes.frames_of(child),
            a: DVec3::ZERO,
            b: DVec3::Y,
            s: DVec3::Y,
            len: 1.0,
            depth: 0,
        };
        let segments = [seg(0, 1), seg(1, 2), seg(1, 3), seg(2, 4)];
        let dist: Vec<usize> = segments[0].dist.clone().collect();
        assert_eq!(dist.len(), 2);
        let branch = |c: usize| {
            dist.iter()
                .position(|&kd| planes.keys()[kd].child == Some(c))
                .unwrap()
        };
        let (l, r) = (branch(2), branch(3));
        let mix = [(3, 0.4), (0, 0.3), (1, 0.1), (2, 0.2)];
        let w = hub_branch_weights(&mix, 0, &dist, &segments, planes.keys(), &s).unwrap();
        // left: segments 1 → 2 and 2 → 4 (0.1 + 0.4); right: 1 → 3 (0.2); the hub's own
        // parent segment does not count
        assert!(
            (w[l] - 5.0 / 7.0).abs() < 1e-12 && (w[r] - 2.0 / 7.0).abs() < 1e-12,
            "{w:?}"
        );
        let w = hub_branch_weights(
            &[(0, 0.5), (3, 0.5)],
            0,
            &dist,
            &segments,
            planes.keys(),
            &s,
        )
        .unwrap();
        assert!((w[l] - 1.0).abs() < 1e-12 && w[r] == 0.0, "{w:?}");
        // no branch of the hub in the mixture: the caller keeps the plane weights
        assert!(hub_branch_weights(&[(0, 1.0)], 0, &dist, &segments, planes.keys(), &s).is_none());
    }

    #[test]
    fn branching_joint_blends_its_distal_planes_and_meets_each_branch() {
        let s = y_skeleton();
        let planes = JointPlanes::new(&s);
        let kl = planes.index(1, Some(2)).unwrap();
        let fl = planes.rest().frames[kl];
        // points: below the hub (blended), and exactly on the left branch plane
        let on_plane = {
            let o = v3(fl.origin);
            (o + 0.1 * v3(fl.x) + 0.05 * v3(fl.z)).to_array()
        };
        let pts = [[0.05, 0.5, 0.02], [0.0, 0.9, 0.05], on_plane];
        let verts: Vec<[f32; 3]> = pts
            .iter()
            .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
            .collect();
        let mesh = TriMesh::new(verts, vec![]).unwrap();
        let everywhere = |seg: usize| Constraint {
            point: [0.0, -100.0, 0.0],
            normal: [0.0, 1.0, 0.0],
            forbidden: vec![seg],
        };
        let b = SkeletonBinding::bind(&mesh, &s, &[everywhere(2), everywhere(3)]).unwrap();
        for v in 0..3 {
            assert_eq!(b.segments()[v], 1);
            let t = b.terms_of(v);
            assert_eq!(t.len(), 2, "one term per distal plane");
            assert!((t.iter().map(|t| t.weight).sum::<f64>() - 1.0).abs() < 1e-12);
        }
        assert_eq!(b.report().branch_blended, 3);
        let t = b.terms_of(2);
        let wl = t
            .iter()
            .find(|t| b.pairs()[t.pair as usize].dist == kl)
            .unwrap()
            .weight;
        assert!((wl - 1.0).abs() < 1e-9, "on the left plane: weight {wl}");
        // the on-plane vertex lands on the same point from the left branch's segment
        let left = SkeletonBinding::bind(&mesh, &s, &[everywhere(1), everywhere(3)]).unwrap();
        assert_eq!(left.segments()[2], 2);
        let mut rots = Pose::rest(&s).rotations().to_vec();
        rots[0] = DQuat::from_rotation_x(0.3).to_array();
        rots[1] = DQuat::from_rotation_z(0.7).to_array();
        rots[2] = DQuat::from_rotation_y(0.9).to_array();
        let pose = Pose::new(rots, [0.0; 3], None).unwrap();
        let (a, c) = (b.deform(&pose).unwrap(), left.deform(&pose).unwrap());
        assert!(dist(a[2], c[2]) < 1e-6, "{:?} vs {:?}", a[2], c[2]);
        // exact at rest, including the blended vertices
        let r = b.deform(&Pose::rest(&s)).unwrap();
        for (p, q) in r.iter().zip(mesh.vertices()) {
            assert!(dist(*p, *q) < 1e-6);
        }
    }

    #[test]
    fn fallbacks_are_counted_and_exact_at_rest() {
        // vertices beyond the end effector and behind the root are bracketed by nothing
        let s = y_skeleton();
        let verts = vec![[0.0, -0.3, 0.1], [-0.8, 3.2, 0.0], [0.02, 0.4, 0.0]];
        let mesh = TriMesh::new(verts.clone(), vec![]).unwrap();
        let b = SkeletonBinding::bind(&mesh, &s, &[]).unwrap();
        assert_eq!(b.report().clamped, 2, "{:?}", b.report());
        assert_eq!(b.report().bracketed, 1);
        let out = b.deform(&Pose::rest(&s)).unwrap();
        for (p, q) in out.iter().zip(&verts) {
            assert!(dist(*p, *q) < 1e-6, "{p:?} vs {q:?}");
        }
        let t = b.terms_of(0)[0];
        assert!(t.alpha == 1.0, "clamped α");
    }

    /// A capped tube around the y axis moved to `x = cx`, from `y0` to `y1`.
    fn tube(cx: f64, r: f64, y0: f64, y1: f64, v: &mut Vec<[f32; 3]>, f: &mut Vec<[u32; 3]>) {
        let (around, along) = (24u32, 30u32);
        let base = v.len() as u32;
        for k in 0..=along {
            let y = y0 + (y1 - y0) * k as f64 / along as f64;
            for j in 0..around {
                let t = std::f64::consts::TAU * j as f64 / around as f64;
                v.push([(cx + r * t.cos()) as f32, y as f32, (-r * t.sin()) as f32]);
            }
        }
        for k in 0..along {
            for j in 0..around {
                let a = base + k * around + j;
                let b = base + k * around + (j + 1) % around;
                f.push([a, b, b + around]);
                f.push([a, b + around, a + around]);
            }
        }
        let c0 = v.len() as u32;
        v.push([cx as f32, y0 as f32, 0.0]);
        v.push([cx as f32, y1 as f32, 0.0]);
        let top = base + along * around;
        for j in 0..around {
            let jn = (j + 1) % around;
            f.push([c0, base + jn, base + j]);
            f.push([c0 + 1, top + j, top + jn]);
        }
    }

    #[test]
    fn visibility_keeps_torso_vertices_off_a_nearby_arm() {
        // a wide torso (r = 0.5) and a thin arm beside it (r = 0.1, bone at x = 0.7): the
        // torso's side vertices are nearer to the arm bone (0.2) than to their own (0.5)
        // and bracketed by the arm's planes, but the arm's surface is in between
        let (mut v, mut f) = (Vec::new(), Vec::new());
        tube(0.0, 0.5, -0.2, 2.2, &mut v, &mut f);
        let n_torso = v.len();
        tube(0.7, 0.1, 0.2, 1.8, &mut v, &mut f);
        let mesh = TriMesh::new(v, f).unwrap();
        let s = Skeleton::new(
            vec![
                "root".into(),
                "neck".into(),
                "shoulder".into(),
                "hand".into(),
            ],
            vec![None, Some(0), Some(0), Some(2)],
            vec![[0.0; 3], [0.0, 2.0, 0.0], [0.7, 0.3, 0.0], [0.0, 1.4, 0.0]],
            None,
        )
        .unwrap();
        let b = SkeletonBinding::bind(&mesh, &s, &[]).unwrap();
        let on_arm = (0..n_torso).filter(|&v| b.segments()[v] == 3).count();
        assert_eq!(on_arm, 0, "torso vertices attached to the arm");
        let arm = (n_torso..b.len()).filter(|&v| b.segments()[v] == 3).count();
        assert!(
            arm > (b.len() - n_torso) / 2,
            "the arm's own vertices are on the arm"
        );
        assert!(b.report().occluded == 0, "{:?}", b.report());
    }

    /// A torso (radius 0.5 about the y axis) with an arm fused along its side: a smooth
    /// ridge of the surface around the arm bone at `x = 0.58`, between `y = 0.3` and
    /// `1.8`, one closed surface with no wall between torso and arm (so every straight
    /// line from the torso's flank to the arm bone stays inside). Returns the mesh and,
    /// per vertex, its angle from the arm's side.
    fn fused_torso_and_arm() -> (TriMesh, Vec<f64>) {
        let (around, along) = (64u32, 48u32);
        let (y0, y1) = (-0.2, 2.2);
        let ridge = |y: f64| {
            let t = ((y - 0.3) / 1.5).clamp(0.0, 1.0);
            0.22 * (std::f64::consts::PI * t).sin().powf(0.3)
        };
        let mut v = Vec::new();
        let mut angle = Vec::new();
        for k in 0..=along {
            let y = y0 + (y1 - y0) * k as f64 / along as f64;
            for j in 0..around {
                let t = std::f64::consts::TAU * j as f64 / around as f64;
                let a = if t > std::f64::consts::PI {
                    t - std::f64::consts::TAU
                } else {
                    t
                };
                let r = 0.5 + ridge(y) * (-(a / 0.3).powi(2)).exp();
                v.push([(r * t.cos()) as f32, y as f32, (-r * t.sin()) as f32]);
                angle.push(a.abs());
            }
        }
        let mut f = Vec::new();
        for k in 0..along {
            for j in 0..around {
                let a = k * around + j;
                let b = k * around + (j + 1) % around;
                f.push([a, b, b + around]);
                f.push([a, b + around, a + around]);
            }
        }
        let c0 = v.len() as u32;
        v.push([0.0, y0 as f32, 0.0]);
        v.push([0.0, y1 as f32, 0.0]);
        angle.extend([std::f64::consts::PI; 2]);
        let top = along * around;
        for j in 0..around {
            let jn = (j + 1) % around;
            f.push([c0, jn, j]);
            f.push([c0 + 1, top + j, top + jn]);
        }
        (TriMesh::new(v, f).unwrap(), angle)
    }

    #[test]
    fn a_thick_torso_keeps_its_flank_against_an_arm_fused_beside_it() {
        // root → spine (the hub, at shoulder height) → neck, spine → shoulder → elbow →
        // hand (the arm hangs straight down inside the ridge). The torso's flank is nearer the arm bone (≈0.3) than its
        // own (0.5), bracketed by the arm's planes and visible from it through the fused
        // interior: nearest-visible alone puts it on the arm.
        let (mesh, angle) = fused_torso_and_arm();
        let s = Skeleton::new(
            ["root", "spine", "neck", "shoulder", "elbow", "hand"]
                .map(String::from)
                .to_vec(),
            vec![None, Some(0), Some(1), Some(1), Some(3), Some(4)],
            vec![
                [0.0, -0.1, 0.0],
                [0.0, 1.7, 0.0],
                [0.0, 0.5, 0.0],
                [0.58, 0.0, 0.0],
                [0.0, -0.7, 0.0],
                [0.0, -0.7, 0.0],
            ],
            None,
        )
        .unwrap();
        let b = SkeletonBinding::bind(&mesh, &s, &[]).unwrap();
        let arm = |v: usize| matches!(b.segments()[v], 4 | 5);
        let n = mesh.n_vertices();
        // the torso: beyond 40° from the ridge (the ridge is down to 0.1% of its height),
        // below y = 1.1 — higher up, beside the upper arm, the flank lies on the arm's side
        // of the hub's 45° branch plane and only the arm brackets it (a known limit)
        let torso: Vec<usize> = (0..n)
            .filter(|&v| angle[v] > 0.7 && mesh.vertices()[v][1] < 1.1)
            .collect();
        let near_bone = |v: usize| {
            let p = dv(mesh.vertices()[v]);
            (p.y > 0.35 && p.y < 1.65).then(|| (p - DVec3::new(0.58, p.y, 0.0)).length())
        };
        let fooled = torso
            .iter()
            .filter(|&&v| near_bone(v).is_some_and(|d| d < 0.45))
            .count();
        assert!(
            fooled > 20,
            "the test needs torso vertices nearer the arm bone: {fooled}"
        );
        let on_arm: Vec<usize> = torso.iter().copied().filter(|&v| arm(v)).collect();
        assert!(on_arm.is_empty(), "torso vertices on the arm: {on_arm:?}");
        // the ridge's crest below the shoulder's (oblique) joint plane is the arm's
        let crest = (0..n)
            .filter(|&v| angle[v] < 0.05 && mesh.vertices()[v][1] < 1.3 && near_bone(v).is_some())
            .collect::<Vec<_>>();
        assert!(
            !crest.is_empty() && crest.iter().all(|&v| arm(v)),
            "{:?} crest on {:?}",
            b.report(),
            crest.iter().map(|&v| b.segments()[v]).collect::<Vec<_>>()
        );
        // the seam between torso and arm (segments that share no joint) is blended
        let r = b.report();
        assert!(r.seam_edges > 0 && r.seam_blended > 0, "{r:?}");
        // exact at rest, and no tear when the arm swings 6° forward (an arm fused along
        // its whole length cannot swing far; without the seam blend this stretches an
        // edge to ≈3.9×)
        let rest = b.deform(&Pose::rest(&s)).unwrap();
        for (p, q) in rest.iter().zip(mesh.vertices()) {
            assert!(dist(*p, *q) <= 1e-6 * mesh.diagonal());
        }
        let mut rots = Pose::rest(&s).rotations().to_vec();
        rots[3] = DQuat::from_rotation_x(0.1).to_array();
        let out = b.deform(&Pose::new(rots, [0.0; 3], None).unwrap()).unwrap();
        let mut worst: f64 = 1.0;
        for f in mesh.faces() {
            for e in 0..3 {
                let (i, j) = (f[e] as usize, f[(e + 1) % 3] as usize);
                let l0 = dist(mesh.vertices()[i], mesh.vertices()[j]);
                worst = worst.max(dist(out[i], out[j]) / l0);
            }
        }
        assert!(worst < 2.0, "edge stretch {worst}");
    }

    #[test]
    fn bad_input() {
        let (mesh, s) = cylinder_chain();
        let far = Skeleton::new(
            vec!["a".into(), "b".into()],
            vec![None, Some(0)],
            vec![[5.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            None,
        )
        .unwrap();
        let e = SkeletonBinding::bind(&mesh, &far, &[]).unwrap_err();
        assert!(e.to_string().contains("outside the control mesh"), "{e}");
        let flat = Skeleton::new(
            vec!["a".into(), "b".into()],
            vec![None, Some(0)],
            vec![[0.0; 3]; 2],
            None,
        )
        .unwrap();
        let e = SkeletonBinding::bind(&mesh, &flat, &[]).unwrap_err();
        assert!(e.to_string().contains("non-zero length"), "{e}");
        let bad = |normal: [f64; 3], forbidden: Vec<usize>| {
            SkeletonBinding::bind(
                &mesh,
                &s,
                &[Constraint {
                    point: [0.0; 3],
                    normal,
                    forbidden,
                }],
            )
            .unwrap_err()
            .to_string()
        };
        assert!(bad([0.0; 3], vec![1]).contains("constraints[0]"));
        assert!(bad([0.0, 1.0, 0.0], vec![0]).contains("not a segment"));
        assert!(bad([0.0, 1.0, 0.0], vec![9]).contains("not a segment"));
        let empty = TriMesh::new(vec![], vec![]).unwrap();
        assert!(SkeletonBinding::bind(&empty, &s, &[]).is_err());
    }
}
