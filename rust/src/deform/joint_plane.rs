//! Based on: SPEC §7 (paper §5.1, eq. 10): animating the control model by the
//! point-to-line mapping — `P' = α(J'_i + ρ_i u'_i) + (1 − α)(J'_j + ρ_j u'_j)` — with a
//! thinning correction that is continuous across joint planes, and twist.
//!
//! For each vertex term (segment `i → j`, frames from
//! [`crate::skeleton::JointPlanes::pose_into`], `s' = normalize(J'_j − J'_i)`):
//!
//! 1. **Plane points, corrected on the plane.** `r'_k = g_k (a_k x'_k + b_k z'_k) + c_k y'_k`
//!    from the stored frame coordinates `(a, c, b)` (§6). A point `J + ρ u` of a joint
//!    plane is at distance `ρ f(u·a)` from the two segments meeting there
//!    ([`crate::mapping::point_to_line::plane_factor`]: 1 behind both segments, `sin` of
//!    the angle otherwise); `g_k = f_rest / f_posed` keeps that distance at its rest
//!    value. The inner side of a bend becomes the exact mitre of two tubes (no volume
//!    lost), the outer side stays at the rest distance from the joint (no bulge). `g`
//!    depends only on the plane's own frame and the vertex's plane coordinates, so both
//!    segments meeting at the plane compute the same point.
//! 2. **Twist without collapse.** Split `r'_k = h_k s' + w_k` (`w ⊥ s'`). With `Δ` the
//!    twist of the distal frame relative to the proximal one about `s'` (minus its rest
//!    value), the perpendicular part is
//!    `w = α R((1−α)Δ) w_i + (1−α) R(−αΔ) w_j` (rotations about `s'`): the cross-section
//!    turns linearly along the segment and keeps its radius (linear blending of two
//!    turned-apart vectors would shrink it to `cos(Δ/2)` — the candy wrapper).
//!    `P' = α J'_i + (1−α) J'_j + (α h_i + (1−α) h_j) s' + w`; `α ∈ {0, 1}` gives the
//!    plane points exactly, so the deformation is seamless.
//! 3. **Thinning correction** (the paper's): move `P'` along the line from its nearest
//!    point `N` on the segment so that `|P' − N|` is the rest distance `d0` (times
//!    `α λ_i + (1 − α) λ_j`, the fractions of the rest distance the two planes reached:
//!    1 unless the on-plane stretch hit [`MAX_PLANE_STRETCH`]). After
//!    step 1 a vertex on a joint plane is already at its rest distance from both
//!    segments, so the correction is the identity there and stays continuous across
//!    the plane; between planes it removes what blending two oblique planes shrank.
//!
//! Terms of one vertex (several distal planes at a branching joint) are blended with
//! their fixed weights. Exact at rest (every step is the identity there).

use rayon::prelude::*;

use super::{check_io, Deformer};
use crate::error::Result;
use crate::mapping::point_to_line::{plane_factor, twist_angle, v3};
use crate::mapping::{SkeletonBinding, Term};
use crate::math::DVec3;
use crate::skeleton::{JointFrames, Skeleton, WorldPose};

/// Upper bound of the on-plane stretch `g` (reached only near a fully folded joint).
pub const MAX_PLANE_STRETCH: f64 = 2.0;

/// The posed frames of one (segment, distal plane) pair.
#[derive(Clone, Copy)]
struct PairPose {
    ji: DVec3,
    jj: DVec3,
    xi: DVec3,
    yi: DVec3,
    zi: DVec3,
    xj: DVec3,
    yj: DVec3,
    zj: DVec3,
    s: DVec3,
    len: f64,
    delta: f64,
    cos_d: f64,
    sin_d: f64,
}

fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let mut a = a % TAU;
    if a > PI {
        a -= TAU;
    } else if a <= -PI {
        a += TAU;
    }
    a
}

impl SkeletonBinding {
    fn pair_poses(&self, frames: &JointFrames) -> Vec<PairPose> {
        self.pairs
            .iter()
            .map(|p| {
                let fi = &frames.frames[p.prox];
                let fj = &frames.frames[p.dist];
                let (ji, jj) = (v3(fi.origin), v3(fj.origin));
                let d = jj - ji;
                let len = d.length();
                let s = if len > 0.0 { d / len } else { v3(fi.y) };
                let delta = wrap(twist_angle(fi, fj, s) - p.twist0);
                let (sin_d, cos_d) = delta.sin_cos();
                PairPose {
                    ji,
                    jj,
                    xi: v3(fi.x),
                    yi: v3(fi.y),
                    zi: v3(fi.z),
                    xj: v3(fj.x),
                    yj: v3(fj.y),
                    zj: v3(fj.z),
                    s,
                    len,
                    delta,
                    cos_d,
                    sin_d,
                }
            })
            .collect()
    }
}

/// Plane offset with the on-plane distance correction (step 1), and the fraction of
/// the rest distance it reaches (1 unless the stretch was capped).
#[inline(always)]
fn plane_offset(
    x: DVec3,
    y: DVec3,
    z: DVec3,
    c: [f64; 3],
    f0: f64,
    s: DVec3,
    sign: f64,
) -> (DVec3, f64) {
    let u = c[0] * x + c[2] * z;
    let rho2 = c[0] * c[0] + c[2] * c[2];
    let (g, lam) = if rho2 > 0.0 {
        let cc = sign * u.dot(s) / rho2.sqrt();
        let f = plane_factor(cc);
        if f * MAX_PLANE_STRETCH >= f0 {
            (f0 / f, 1.0)
        } else {
            (MAX_PLANE_STRETCH, MAX_PLANE_STRETCH * f / f0)
        }
    } else {
        (1.0, 1.0)
    };
    (g * u + c[1] * y, lam)
}

#[inline(always)]
fn deform_term(t: &Term, pp: &PairPose) -> DVec3 {
    let s = pp.s;
    let (ri, lam_i) = plane_offset(pp.xi, pp.yi, pp.zi, t.prox, t.f_prox, s, 1.0);
    let (rj, lam_j) = plane_offset(pp.xj, pp.yj, pp.zj, t.dist, t.f_dist, s, -1.0);
    let (hi, hj) = (ri.dot(s), rj.dot(s));
    let (wi, wj) = (ri - hi * s, rj - hj * s);
    let a = t.alpha;
    let b = 1.0 - a;
    let w = if pp.delta == 0.0 {
        a * wi + b * wj
    } else {
        let (sn, cs) = (b * pp.delta).sin_cos();
        // R(−αΔ) = R((1−α)Δ − Δ)
        let c2 = cs * pp.cos_d + sn * pp.sin_d;
        let s2 = sn * pp.cos_d - cs * pp.sin_d;
        let d1 = cs * wi + sn * s.cross(wi);
        let d2 = c2 * wj + s2 * s.cross(wj);
        a * d1 + b * d2
    };
    let p = a * pp.ji + b * pp.jj + (a * hi + b * hj) * s + w;
    // thinning correction: restore the rest distance to the segment (times the fraction
    // the planes reached, so that it stays the identity on a plane whose stretch was
    // capped)
    let foot = (p - pp.ji).dot(s).clamp(0.0, pp.len);
    let n = pp.ji + foot * s;
    let d = p - n;
    let dl = d.length();
    let target = t.d0 * (a * lam_i + b * lam_j);
    if dl > 1e-12 && target > 0.0 {
        n + d * (target / dl)
    } else {
        p
    }
}

impl SkeletonBinding {
    /// Deform for precomputed joint frames of a pose (from the binding's
    /// [`SkeletonBinding::planes`]) into `out` (#V×3). Parallel over vertices;
    /// thread-count independent.
    pub fn deform_frames_into(&self, frames: &JointFrames, out: &mut [[f32; 3]]) -> Result<()> {
        if frames.frames.len() != self.planes.len() || out.len() != self.len() {
            return Err(crate::Error::Shape {
                what: "frames / out".into(),
                expected: format!(
                    "{} frames and {} output rows",
                    self.planes.len(),
                    self.len()
                ),
                got: format!("{} frames, {} rows", frames.frames.len(), out.len()),
            });
        }
        let pp = self.pair_poses(frames);
        const CHUNK: usize = 512;
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, o) in chunk.iter_mut().enumerate() {
                    let v = c * CHUNK + k;
                    let terms = self.terms_of(v);
                    let p = if terms.len() == 1 {
                        deform_term(&terms[0], &pp[terms[0].pair as usize])
                    } else {
                        terms.iter().fold(DVec3::ZERO, |acc, t| {
                            acc + t.weight * deform_term(t, &pp[t.pair as usize])
                        })
                    };
                    *o = [p.x as f32, p.y as f32, p.z as f32];
                }
            });
        Ok(())
    }
}

impl Deformer for SkeletonBinding {
    fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }

    fn rest_positions(&self) -> &[[f32; 3]] {
        &self.rest
    }

    fn deform_world_into(&self, world: &WorldPose, out: &mut [[f32; 3]]) -> Result<()> {
        check_io(&self.skeleton, world, self.len(), out)?;
        let frames = self.planes.pose(world)?;
        self.deform_frames_into(&frames, out)
    }
}

#[cfg(test)]
mod tests {
    use super::super::testkit::*;
    use super::*;
    use crate::mapping::Constraint;
    use crate::skeleton::{fk, Pose};
    use std::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn exact_at_rest_and_thread_independent() {
        let (mesh, s) = cylinder_chain();
        let b = SkeletonBinding::bind(&mesh, &s, &[]).unwrap();
        let r = b.report();
        assert_eq!(r.bracketed, mesh.n_vertices(), "{r:?}");
        assert_eq!(r.clamped + r.occluded + r.oblique, 0);
        let out = b.deform(&Pose::rest(&s)).unwrap();
        let diag = mesh.diagonal();
        for (a, c) in out.iter().zip(mesh.vertices()) {
            assert!(dist(*a, *c) <= 1e-6 * diag, "{a:?} vs {c:?}");
        }
        let pose = bend_twist_pose(&s, 1.1, 0.7);
        let many = b.deform(&pose).unwrap();
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| b.deform(&pose).unwrap());
        assert_eq!(many, one);
    }

    #[test]
    fn bend_keeps_volume_and_distance_and_is_seamless() {
        let (mesh, s) = cylinder_chain();
        let b = SkeletonBinding::bind(&mesh, &s, &[]).unwrap();
        let v0 = mesh.signed_volume();
        for (deg, vol_tol, bulge_max) in
            [(45.0, 0.01, 1.01), (90.0, 0.01, 1.01), (135.0, 0.07, 1.02)]
        {
            let pose = bend_pose(&s, f64::to_radians(deg));
            let out = b.deform(&pose).unwrap();
            let q = quality(&mesh, &s, &pose, &out);
            let vr = mesh.with_vertices(out.clone()).unwrap().signed_volume() / v0;
            eprintln!(
                "{deg}: vol {vr:.4} bulge {:.4} stretch {:.3}",
                q.bulge, q.stretch
            );
            assert!((vr - 1.0).abs() < vol_tol, "{deg}°: volume ratio {vr}");
            assert!(q.bulge <= bulge_max, "{deg}°: bulge {}", q.bulge);
            // the outer side of a 135° bend spreads few vertices over a wide arc
            let stretch_max = if deg > 100.0 { 3.0 } else { 2.0 };
            assert!(
                q.stretch < stretch_max,
                "{deg}°: edge stretch {}",
                q.stretch
            );
            assert!(out.iter().all(|p| p.iter().all(|x| x.is_finite())));
        }
    }

    #[test]
    fn a_vertex_on_a_joint_plane_lands_on_the_same_point_from_either_side() {
        // the same rest point, forced onto either segment by constraint planes
        let (mesh, s) = cylinder_chain();
        let ring: Vec<usize> = (0..mesh.n_vertices())
            .filter(|&v| (mesh.vertices()[v][1] - 1.0).abs() < 1e-6)
            .collect();
        assert!(!ring.is_empty());
        let everywhere = |seg: usize| Constraint {
            point: [0.0, -100.0, 0.0],
            normal: [0.0, 1.0, 0.0],
            forbidden: vec![seg],
        };
        let lower = SkeletonBinding::bind(&mesh, &s, &[everywhere(2)]).unwrap();
        let upper = SkeletonBinding::bind(&mesh, &s, &[everywhere(1)]).unwrap();
        for &v in &ring {
            assert_eq!(lower.segments()[v], 1);
            assert_eq!(upper.segments()[v], 2);
        }
        for pose in [
            bend_pose(&s, FRAC_PI_2),
            bend_pose(&s, 2.3),
            bend_twist_pose(&s, 1.0, 1.5),
            bend_twist_pose(&s, 2.27, 1.05),
            twist_pose(&s, 1.2),
        ] {
            let a = lower.deform(&pose).unwrap();
            let c = upper.deform(&pose).unwrap();
            for &v in &ring {
                assert!(
                    dist(a[v], c[v]) < 1e-5,
                    "vertex {v}: {:?} vs {:?}",
                    a[v],
                    c[v]
                );
            }
        }
    }

    #[test]
    fn twist_keeps_cross_sections_and_turns_them_linearly() {
        let (mesh, s) = cylinder_chain();
        let b = SkeletonBinding::bind(&mesh, &s, &[]).unwrap();
        let v0 = mesh.signed_volume();
        for phi in [FRAC_PI_2, PI * 0.999, -2.0] {
            let pose = twist_pose(&s, phi);
            let out = b.deform(&pose).unwrap();
            let q = quality(&mesh, &s, &pose, &out);
            let vr = mesh.with_vertices(out.clone()).unwrap().signed_volume() / v0;
            assert!((vr - 1.0).abs() < 0.01, "{phi}: volume {vr}");
            assert!(
                q.min_ring_radius > 0.98,
                "{phi}: ring {}",
                q.min_ring_radius
            );
            assert!(
                (q.min_area - 1.0).abs() < 0.02 && (q.max_area - 1.0).abs() < 0.02,
                "{phi}: areas {} {}",
                q.min_area,
                q.max_area
            );
            assert!(
                q.twist_error < 0.02 * phi.abs(),
                "{phi}: twist error {}",
                q.twist_error
            );
        }
    }

    #[test]
    fn beats_linear_blend_and_dual_quaternion_skinning() {
        use crate::deform::{DualQuaternionSkinning, LinearBlendSkinning, SkinWeights};
        let (mesh, s) = cylinder_chain();
        let b = SkeletonBinding::bind(&mesh, &s, &[]).unwrap();
        let w = SkinWeights::from_binding(&b);
        let lbs = LinearBlendSkinning::new(mesh.vertices(), &s, w.clone()).unwrap();
        let dqs = DualQuaternionSkinning::new(mesh.vertices(), &s, w).unwrap();
        let v0 = mesh.signed_volume();
        let deformers: [(&str, &dyn Deformer); 3] =
            [("joint-plane", &b), ("lbs", &lbs), ("dqs", &dqs)];
        let mut table = Vec::new();
        for (name, d) in deformers {
            let mut row = vec![];
            for pose in [bend_pose(&s, FRAC_PI_2), twist_pose(&s, PI)] {
                let out = d.deform(&pose).unwrap();
                let q = quality(&mesh, &s, &pose, &out);
                let vr = mesh.with_vertices(out).unwrap().signed_volume() / v0;
                row.push((vr, q));
            }
            eprintln!("{name}: bend90 vol {:.4} bulge {:.4} stretch {:.3} | twist180 vol {:.4} ring {:.4} area {:.4}..{:.4} twist err {:.4}",
                row[0].0, row[0].1.bulge, row[0].1.stretch, row[1].0, row[1].1.min_ring_radius,
                row[1].1.min_area, row[1].1.max_area, row[1].1.twist_error);
            table.push(row);
        }
        let jp = &table[0];
        assert!((jp[0].0 - 1.0).abs() < 0.01 && jp[0].1.bulge <= 1.01);
        assert!(jp[1].0 >= 0.99 && jp[1].1.min_ring_radius >= 0.98);
        // the skinning methods show the known artefacts on the same mesh and weights
        assert!(
            table[1][0].0 < jp[0].0 && table[1][1].1.min_ring_radius < 0.5,
            "LBS thins"
        );
        assert!(table[2][0].1.bulge > jp[0].1.bulge, "DQS bulges");
    }

    #[test]
    fn rigid_motion_of_the_root_moves_the_model_rigidly() {
        let (mesh, s) = cylinder_chain();
        let b = SkeletonBinding::bind(&mesh, &s, &[]).unwrap();
        let rot = crate::math::DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 0.5).normalize(), 0.9);
        let mut rots = Pose::rest(&s).rotations().to_vec();
        rots[0] = rot.to_array();
        let t = [0.3, -1.0, 2.0];
        let out = b.deform(&Pose::new(rots, t, None).unwrap()).unwrap();
        for (p, r) in out.iter().zip(mesh.vertices()) {
            let want = rot * crate::math::dv(*r) + v3(t);
            assert!((crate::math::dv(*p) - want).length() < 1e-5);
        }
    }

    #[test]
    fn bad_input_is_an_error() {
        let (mesh, s) = cylinder_chain();
        let b = SkeletonBinding::bind(&mesh, &s, &[]).unwrap();
        let short = Pose::new(vec![[0.0, 0.0, 0.0, 1.0]; 2], [0.0; 3], None).unwrap();
        assert!(b.deform(&short).is_err());
        let mut out = vec![[0.0; 3]; 3];
        assert!(b.deform_into(&Pose::rest(&s), &mut out).is_err());
        let w = fk(&s, &Pose::rest(&s)).unwrap();
        assert!(b
            .deform_world_into(&WorldPose::default(), &mut out)
            .is_err());
        let mut full = vec![[0.0; 3]; mesh.n_vertices()];
        assert!(b.deform_world_into(&w, &mut full).is_ok());
    }
}
