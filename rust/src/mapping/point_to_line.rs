//! Based on: SPEC §6 (paper §4.2, eqs. 5–6): point-to-line mapping of the control
//! model onto the skeleton — every control vertex is attached to one segment, between
//! that segment's two joint planes, with per-vertex parameters that reproduce it
//! exactly at rest.
//!
//! # Attachment
//!
//! A vertex `P` is *bracketed* by segment `p → c` when it lies on the child side of
//! the proximal plane (joint `p`, branch `c`) and on the parent side of every distal
//! plane (joint `c`: one per child branch, or its end-effector plane). Among the
//! bracketing segments the nearest (distance to the segment) that is *visible* from
//! `P` wins — the straight line from `P` to its nearest point on the segment must not
//! cross the control surface (beyond the paper: this keeps torso vertices off an arm
//! bone that happens to be close, with no manual constraint planes). A vertex bracketed
//! by none is attached to the nearest segment with `α` clamped; both fallbacks are
//! counted in [`BindReport`]. User [`Constraint`] planes forbid segments on one side.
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
//! the weights vary continuously in between.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::math::{dv, DVec3};
use crate::mesh::TriMesh;
use crate::skeleton::{rest_world, skeleton_size, Frame, JointPlanes, Skeleton};
use crate::spatial::AabbTree;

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
    /// vertices whose bracketing segments were all hidden behind the surface (the
    /// nearest was taken anyway)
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
    s: DVec3,
    len: f64,
}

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
                s: d / len,
                len,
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
        }
        let frames = &rest.frames;
        let attach = |v: usize| -> Out {
            let p = dv(verts[v]);
            let mut out = Out::default();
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
            let bracketed = cands.iter().any(|c| c.0);
            if bracketed {
                cands.retain(|c| c.0);
            }
            cands.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.2.cmp(&b.2)));
            let visible = |k: usize| -> bool {
                let Some(tree) = &tree else { return true };
                let seg = &segments[k];
                let (d, foot) = segment_distance(p, seg.a, seg.s, seg.len);
                if d <= 1e-6 * size {
                    return true;
                }
                let dir = foot - p;
                let o = p + 1e-3 * dir;
                tree.ray(o, dir, 1.0 - 2e-3).is_none()
            };
            let chosen = cands
                .iter()
                .find(|c| visible(c.2))
                .map(|c| c.2)
                .unwrap_or_else(|| {
                    out.occluded = bracketed;
                    cands[0].2
                });
            out.bracketed = bracketed;
            let seg = &segments[chosen];
            out.segment = seg.child as u32;
            let d0 = segment_distance(p, seg.a, seg.s, seg.len).0;
            let dist: Vec<usize> = seg.dist.clone().collect();
            let sides: Vec<f64> = dist
                .iter()
                .map(|&kd| frames[kd].side(p.to_array()))
                .collect();
            let weights = branch_weights(&sides);
            for (g, &kd) in dist.iter().enumerate() {
                let (mut t, oblique) = map_term(p, &frames[seg.prox], &frames[kd], seg.s, seg.len);
                out.oblique += oblique as usize;
                t.pair = (first_pair[seg.child] + g) as u32;
                t.weight = weights[g];
                t.d0 = d0;
                out.terms.push(t);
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
            report.branch_blended += (o.terms.len() > 1) as usize;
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
