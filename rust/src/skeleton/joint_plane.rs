//! Based on: SPEC §5 (paper §4.1–4.2, eqs. 3–4): joint planes bisecting the joint
//! angle, with the two "beyond the paper" parts — twist-carrying frames (rest `x`
//! carried by the half-way rotation of the two segments meeting at the joint,
//! re-orthogonalised against the new `y`) and one plane per child branch.
//!
//! For a chain frame at joint `i` (parent side `p`, child side `c`), with
//! `a = normalize(J_c − J_i)`, `b = normalize(J_p − J_i)`:
//! `y = normalize(a − b)` (plane normal, parent side → child side), at rest
//! `x = normalize(a × b)` (bend axis) or, for a straight limb, a fixed perpendicular;
//! `z = x × y` (= `normalize(a + b)` at a bent rest joint, the bisector). `{x, y, z}`
//! is right-handed and orthonormal. Zero-length segments are skipped: `J_c` is the
//! first joint down the branch (first children) that does not coincide with `J_i`, `J_p`
//! the first such ancestor.

use rayon::prelude::*;

use super::pose::{q, rest_world, skeleton_size, v3, ClipWorld, WorldPose};
use super::skeleton::Skeleton;
use crate::error::{Error, Result};
use crate::math::{DQuat, DVec3};

/// What kind of joint a frame belongs to (decides how `y` and the carrying rotation
/// are found).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameKind {
    /// A joint with a parent, for one child branch: bisecting plane; carried by the
    /// half-way rotation `slerp(D_parent, D_joint, ½)`.
    Chain,
    /// The root, for one child branch: `y` along the child segment; carried by `D_root`.
    Root,
    /// An end effector (no children): `y = normalize(J_i − J_p)`, rest `x` from the
    /// parent's frame; carried by the joint's own rotation `D_i`.
    End,
    /// A skeleton of a single joint: the world axes carried by `D_root`.
    Single,
}

/// Which joint and branch a frame belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameKey {
    /// the joint `i` (the frame's origin is `J_i`)
    pub joint: usize,
    /// the child starting the branch (`None` for end effectors and a lone root)
    pub child: Option<usize>,
    /// how the frame is defined
    pub kind: FrameKind,
}

/// One joint frame: origin `J_i` and right-handed orthonormal axes. The joint plane is
/// `y·(X − origin) = 0`; points on the child side have `y·(X − origin) > 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// joint position `J_i`
    pub origin: [f64; 3],
    /// in-plane axis (the bend axis at a bent rest joint; carries twist)
    pub x: [f64; 3],
    /// plane normal, from the parent side to the child side
    pub y: [f64; 3],
    /// in-plane axis `x × y` (the bisector of the joint angle at a bent rest joint)
    pub z: [f64; 3],
}

impl Frame {
    /// Signed distance-like value `y·(p − origin)`: > 0 on the child side.
    pub fn side(&self, p: [f64; 3]) -> f64 {
        v3(self.y).dot(v3(p) - v3(self.origin))
    }
}

/// The frames of one pose, one per [`FrameKey`] of the [`JointPlanes`] that made it
/// (same order: [`JointPlanes::keys`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointFrames {
    /// #K frames
    pub frames: Vec<Frame>,
}

/// The frame layout of a skeleton plus its rest frames; computes the frames of any
/// pose. Build once per skeleton (cheap), then call [`JointPlanes::pose`] per frame.
#[derive(Debug, Clone)]
pub struct JointPlanes {
    n_joints: usize,
    parents: Vec<Option<usize>>,
    keys: Vec<FrameKey>,
    first: Vec<usize>,
    prox: Vec<Option<usize>>,
    dist: Vec<Option<usize>>,
    rest: JointFrames,
    rest_inv: Vec<DQuat>,
    eps: f64,
}

/// Rest `sin` of the joint angle below which a limb counts as straight (or folded).
const STRAIGHT_SIN: f64 = 1e-6;

/// `slerp(a, b, ½)` by the shortest path: the normalised sum (exact for unit
/// quaternions, and much cheaper than a general slerp).
fn halfway(a: DQuat, b: DQuat) -> DQuat {
    let b = if a.dot(b) < 0.0 { -b } else { b };
    let s = a + b;
    let n = s.length();
    if n > 1e-12 {
        s / n
    } else {
        a
    }
}

fn unit(v: DVec3) -> DVec3 {
    v / v.length()
}

/// The fixed perpendicular to `y` used where the bend axis is undefined: the world
/// axis (in the order X, Z, Y) least aligned with `y`, made orthogonal to `y`.
pub fn fixed_perpendicular(y: [f64; 3]) -> [f64; 3] {
    let y = v3(y);
    let mut best = DVec3::X;
    for e in [DVec3::Z, DVec3::Y] {
        if e.dot(y).abs() < best.dot(y).abs() - 1e-12 {
            best = e;
        }
    }
    unit(best - best.dot(y) * y).to_array()
}

impl JointPlanes {
    /// Frame layout and rest frames of `skeleton`. Frames are ordered by joint index,
    /// then by child index: a joint with `n ≥ 1` children has `n` frames (one per child
    /// branch), a joint without children one (`End`, or `Single` for a lone root).
    pub fn new(skeleton: &Skeleton) -> JointPlanes {
        let n = skeleton.len();
        let world = rest_world(skeleton);
        let eps = 1e-9 * skeleton_size(skeleton);
        let pos = &world.positions;
        let far = |i: usize, j: usize| (v3(pos[j]) - v3(pos[i])).length() > eps;
        let mut keys = Vec::new();
        let mut first = Vec::with_capacity(n + 1);
        let mut prox = Vec::new();
        let mut dist = Vec::new();
        for i in 0..n {
            first.push(keys.len());
            let parent = skeleton.parent(i);
            let mut p_star = parent;
            while let Some(p) = p_star {
                if far(i, p) {
                    break;
                }
                p_star = skeleton.parent(p);
            }
            let children = skeleton.children(i);
            if children.is_empty() {
                let kind = if parent.is_some() {
                    FrameKind::End
                } else {
                    FrameKind::Single
                };
                keys.push(FrameKey {
                    joint: i,
                    child: None,
                    kind,
                });
                prox.push(p_star);
                dist.push(None);
            }
            for &c in children {
                let mut c_star = Some(c);
                while let Some(k) = c_star {
                    if far(i, k) {
                        break;
                    }
                    c_star = skeleton.children(k).first().copied();
                }
                keys.push(FrameKey {
                    joint: i,
                    child: Some(c),
                    kind: if parent.is_some() {
                        FrameKind::Chain
                    } else {
                        FrameKind::Root
                    },
                });
                prox.push(p_star);
                dist.push(c_star);
            }
        }
        first.push(keys.len());
        let mut planes = JointPlanes {
            n_joints: n,
            parents: skeleton.parents().to_vec(),
            keys,
            first,
            prox,
            dist,
            rest: JointFrames::default(),
            rest_inv: world.rotations.iter().map(|r| q(*r).inverse()).collect(),
            eps,
        };
        planes.rest = planes.rest_frames(&world);
        planes
    }

    /// Rest frames: the paper's definition, straight-limb fallback, end effectors
    /// taking `x` from the parent's frame.
    fn rest_frames(&self, world: &WorldPose) -> JointFrames {
        let mut frames: Vec<Frame> = Vec::with_capacity(self.keys.len());
        // End frames need their parent's frame: joints are visited in index order, so
        // compute non-End frames first, then End frames.
        let mut slots: Vec<Option<Frame>> = vec![None; self.keys.len()];
        for pass in 0..2 {
            for (k, key) in self.keys.iter().enumerate() {
                if (key.kind == FrameKind::End) != (pass == 1) {
                    continue;
                }
                let i = key.joint;
                let o = v3(world.positions[i]);
                let a = self.dir(world, i, self.dist[k]);
                let b = self.dir(world, i, self.prox[k]);
                let (x, y) = match (a, b) {
                    (Some(a), Some(b)) if key.kind == FrameKind::Chain => {
                        let cross = a.cross(b);
                        if cross.length() > STRAIGHT_SIN {
                            (unit(cross), unit(a - b))
                        } else if a.dot(b) < 0.0 {
                            let y = unit(a - b);
                            (v3(fixed_perpendicular(y.to_array())), y)
                        } else {
                            // folded back on itself: no plane; treat like a root
                            (v3(fixed_perpendicular(a.to_array())), a)
                        }
                    }
                    (Some(a), _) => (v3(fixed_perpendicular(a.to_array())), a),
                    (None, Some(b)) => {
                        let y = -b;
                        let from_parent = self.parents[i]
                            .and_then(|p| self.index(p, Some(i)))
                            .and_then(|pk| slots[pk])
                            .map(|f| v3(f.x) - v3(f.x).dot(y) * y)
                            .filter(|x| x.length() > 1e-6);
                        let x = from_parent
                            .map(unit)
                            .unwrap_or_else(|| v3(fixed_perpendicular(y.to_array())));
                        (x, y)
                    }
                    (None, None) => (DVec3::X, DVec3::Y),
                };
                slots[k] = Some(Frame {
                    origin: o.to_array(),
                    x: x.to_array(),
                    y: y.to_array(),
                    z: x.cross(y).to_array(),
                });
            }
        }
        frames.extend(slots.into_iter().map(|f| f.expect("every slot filled")));
        JointFrames { frames }
    }

    fn dir(&self, world: &WorldPose, i: usize, to: Option<usize>) -> Option<DVec3> {
        let to = to?;
        let d = v3(world.positions[to]) - v3(world.positions[i]);
        let l = d.length();
        (l > self.eps && l > 0.0).then(|| d / l)
    }

    /// Number of frames #K.
    pub fn len(&self) -> usize {
        self.keys.len()
    }

    /// True when there are no frames (never, for a valid skeleton).
    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }

    /// Number of joints of the skeleton this layout is for.
    pub fn n_joints(&self) -> usize {
        self.n_joints
    }

    /// What each frame is, #K (joint index order, then child index order).
    pub fn keys(&self) -> &[FrameKey] {
        &self.keys
    }

    /// Indices (into [`JointPlanes::keys`] and [`JointFrames::frames`]) of joint
    /// `joint`'s frames: one per child branch, or one for an end effector.
    pub fn frames_of(&self, joint: usize) -> std::ops::Range<usize> {
        self.first[joint]..self.first[joint + 1]
    }

    /// Index of the frame of `joint` for the branch starting at child `child`
    /// (`None` for an end effector / lone root). `None` when there is no such frame.
    pub fn index(&self, joint: usize, child: Option<usize>) -> Option<usize> {
        if joint >= self.n_joints {
            return None;
        }
        // A joint's frames are in child index order (`None` only for a joint without
        // children): a binary search, so a star of n joints costs n log n, not n².
        let r = self.frames_of(joint);
        self.keys[r.clone()]
            .binary_search_by_key(&child, |k| k.child)
            .ok()
            .map(|o| r.start + o)
    }

    /// For the segment `parent → child`: the proximal frame (at the parent, for this
    /// branch) and the distal frames (at the child: one per child of `child`, or its
    /// end-effector frame). `None` when `child` is the root or out of range.
    pub fn segment_frames(&self, child: usize) -> Option<(usize, std::ops::Range<usize>)> {
        let p = (*self.parents.get(child)?)?;
        Some((self.index(p, Some(child))?, self.frames_of(child)))
    }

    /// The rest frames.
    pub fn rest(&self) -> &JointFrames {
        &self.rest
    }

    /// Frames of a posed skeleton (world transforms from [`super::fk`]).
    pub fn pose(&self, world: &WorldPose) -> Result<JointFrames> {
        let mut out = JointFrames::default();
        self.pose_into(world, &mut out)?;
        Ok(out)
    }

    /// [`JointPlanes::pose`] into caller-owned frames (no allocation when sized).
    pub fn pose_into(&self, world: &WorldPose, out: &mut JointFrames) -> Result<()> {
        if world.positions.len() != self.n_joints || world.rotations.len() != self.n_joints {
            return Err(Error::Shape {
                what: "world pose".into(),
                expected: format!("{} joints (the skeleton's)", self.n_joints),
                got: format!(
                    "{} positions, {} rotations",
                    world.positions.len(),
                    world.rotations.len()
                ),
            });
        }
        out.frames.resize(self.keys.len(), self.rest.frames[0]);
        self.pose_slices(&world.positions, &world.rotations, &mut out.frames);
        Ok(())
    }

    /// Frames of every frame of a clip, parallel over frames: (#F·#K) frames,
    /// frame-major (row `f·K + k`); thread-count independent.
    pub fn clip(&self, world: &ClipWorld) -> Result<Vec<Frame>> {
        if world.n_joints != self.n_joints {
            return Err(Error::Shape {
                what: "clip world".into(),
                expected: format!("{} joints (the skeleton's)", self.n_joints),
                got: format!("{} joints", world.n_joints),
            });
        }
        let k = self.keys.len();
        let n = self.n_joints;
        let mut out = vec![self.rest.frames[0]; world.frames() * k];
        out.par_chunks_mut(k)
            .enumerate()
            .with_min_len(8)
            .for_each(|(f, dst)| {
                let r = f * n..(f + 1) * n;
                self.pose_slices(&world.positions[r.clone()], &world.rotations[r], dst);
            });
        Ok(out)
    }

    fn pose_slices(&self, positions: &[[f64; 3]], rotations: &[[f64; 4]], out: &mut [Frame]) {
        // D_j = R_j R_j,rest⁻¹, once per joint
        let delta: Vec<DQuat> = rotations
            .iter()
            .zip(&self.rest_inv)
            .map(|(r, ri)| (q(*r) * *ri).normalize())
            .collect();
        let dir = |i: usize, to: Option<usize>| -> Option<DVec3> {
            let d = v3(positions[to?]) - v3(positions[i]);
            let l = d.length();
            (l > self.eps && l > 0.0).then(|| d / l)
        };
        for (k, key) in self.keys.iter().enumerate() {
            let i = key.joint;
            let rest = &self.rest.frames[k];
            let h = match (key.kind, self.parents[i]) {
                (FrameKind::Chain, Some(p)) => halfway(delta[p], delta[i]),
                _ => delta[i],
            };
            let carried_y = h * v3(rest.y);
            let a = dir(i, self.dist[k]);
            let b = dir(i, self.prox[k]);
            let y = match (key.kind, a, b) {
                (FrameKind::Single, _, _) => carried_y,
                (FrameKind::Chain, Some(a), Some(b)) => {
                    let d = a - b;
                    if d.length() > STRAIGHT_SIN {
                        unit(d)
                    } else {
                        carried_y
                    }
                }
                (_, Some(a), _) => a,
                (_, None, Some(b)) => -b,
                (_, None, None) => carried_y,
            };
            let xc = h * v3(rest.x);
            let xo = xc - xc.dot(y) * y;
            let x = if xo.length() > 1e-9 {
                unit(xo)
            } else {
                let zc = h * v3(rest.z);
                unit(y.cross(zc))
            };
            out[k] = Frame {
                origin: positions[i],
                x: x.to_array(),
                y: y.to_array(),
                z: x.cross(y).to_array(),
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::pose::{fk, fk_clip, Clip, Pose};
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    const ID: [f64; 4] = [0.0, 0.0, 0.0, 1.0];

    fn skel(parents: Vec<Option<usize>>, offsets: Vec<[f64; 3]>) -> Skeleton {
        let names = (0..parents.len()).map(|i| format!("j{i}")).collect();
        Skeleton::new(names, parents, offsets, None).unwrap()
    }

    /// shoulder(0) → elbow(1) → wrist(2) → tip(3); elbow bent by `bend` in the xy plane.
    fn arm(bend: f64) -> Skeleton {
        skel(
            vec![None, Some(0), Some(1), Some(2)],
            vec![
                [0.0; 3],
                [2.0, 0.0, 0.0],
                [1.5 * bend.cos(), 1.5 * bend.sin(), 0.0],
                [0.5 * bend.cos(), 0.5 * bend.sin(), 0.0],
            ],
        )
    }

    fn rot(axis: DVec3, angle: f64) -> [f64; 4] {
        DQuat::from_axis_angle(axis.normalize(), angle).to_array()
    }

    fn assert_orthonormal(f: &Frame) {
        let (x, y, z) = (v3(f.x), v3(f.y), v3(f.z));
        for v in [x, y, z] {
            assert!((v.length() - 1.0).abs() < 1e-12, "{f:?}");
        }
        assert!(x.dot(y).abs() < 1e-12 && y.dot(z).abs() < 1e-12 && x.dot(z).abs() < 1e-12);
        assert!((x.cross(y) - z).length() < 1e-12, "right-handed: {f:?}");
    }

    fn check_bisects(f: &Frame, parent: [f64; 3], child: [f64; 3]) {
        let o = v3(f.origin);
        let a = (v3(child) - o).normalize();
        let b = (v3(parent) - o).normalize();
        let y = v3(f.y);
        assert!(y.dot(a) > 0.0 && y.dot(b) < 0.0, "y from parent to child");
        assert!((y.dot(a) + y.dot(b)).abs() < 1e-12, "equal angles");
    }

    #[test]
    fn rest_planes_bisect_the_joint_angle_with_y_parent_to_child() {
        for bend in [0.3, 1.0, FRAC_PI_2, 2.5] {
            let s = arm(bend);
            let jp = JointPlanes::new(&s);
            let w = rest_world(&s);
            let f = jp.rest().frames[jp.index(1, Some(2)).unwrap()];
            check_bisects(&f, w.positions[0], w.positions[2]);
            assert_orthonormal(&f);
            // the paper's frame: bend axis and bisector
            let a = (v3(w.positions[2]) - v3(w.positions[1])).normalize();
            let b = (v3(w.positions[0]) - v3(w.positions[1])).normalize();
            assert!((v3(f.x) - a.cross(b).normalize()).length() < 1e-12);
            assert!((v3(f.z) - (a + b).normalize()).length() < 1e-12);
        }
    }

    #[test]
    fn unequal_segments_still_bisect_and_posed_bends_keep_bisecting() {
        let s = arm(0.7);
        let jp = JointPlanes::new(&s);
        for (k, angle) in [0.2, -0.9, 1.3].into_iter().enumerate() {
            let axis = DVec3::new(0.3 * k as f64, 0.2, 1.0);
            let p = Pose::new(
                vec![rot(DVec3::Y, 0.4), rot(axis, angle), rot(DVec3::X, 0.2), ID],
                [1.0, 2.0, 3.0],
                None,
            )
            .unwrap();
            let w = fk(&s, &p).unwrap();
            let fr = jp.pose(&w).unwrap();
            for f in &fr.frames {
                assert_orthonormal(f);
            }
            check_bisects(
                &fr.frames[jp.index(1, Some(2)).unwrap()],
                w.positions[0],
                w.positions[2],
            );
            check_bisects(
                &fr.frames[jp.index(2, Some(3)).unwrap()],
                w.positions[1],
                w.positions[3],
            );
        }
    }

    #[test]
    fn bend_in_the_rest_plane_reproduces_the_papers_frame() {
        let s = arm(0.6);
        let jp = JointPlanes::new(&s);
        let p = Pose::new(vec![ID, rot(DVec3::Z, 0.5), ID, ID], [0.0; 3], None).unwrap();
        let w = fk(&s, &p).unwrap();
        let f = jp.pose(&w).unwrap().frames[jp.index(1, Some(2)).unwrap()];
        let a = (v3(w.positions[2]) - v3(w.positions[1])).normalize();
        let b = (v3(w.positions[0]) - v3(w.positions[1])).normalize();
        assert!((v3(f.x) - a.cross(b).normalize()).length() < 1e-12);
        assert!((v3(f.z) - (a + b).normalize()).length() < 1e-12);
    }

    #[test]
    fn halfway_is_slerp_at_one_half() {
        let a = DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7);
        let b = DQuat::from_axis_angle(DVec3::new(-1.0, 0.5, 0.0).normalize(), 2.9);
        for b in [b, -b] {
            let h = halfway(a, b);
            let s = a.slerp(b, 0.5);
            assert!(h.dot(s).abs() > 1.0 - 1e-12);
        }
    }

    #[test]
    fn rest_pose_reproduces_rest_frames() {
        let s = branching();
        let jp = JointPlanes::new(&s);
        let fr = jp.pose(&rest_world(&s)).unwrap();
        for (a, b) in fr.frames.iter().zip(&jp.rest().frames) {
            for (u, v) in [(a.x, b.x), (a.y, b.y), (a.z, b.z), (a.origin, b.origin)] {
                assert!((v3(u) - v3(v)).length() < 1e-12, "{a:?} vs {b:?}");
            }
        }
    }

    #[test]
    fn frames_are_continuous_through_a_straight_limb() {
        // rest: elbow bent 60° (x = bend axis = +z); sweep the elbow from bent through
        // straight to over-extended in small steps.
        for rest_bend in [PI / 3.0, 0.0] {
            let s = arm(rest_bend);
            let jp = JointPlanes::new(&s);
            let k = jp.index(1, Some(2)).unwrap();
            let steps = 400;
            let mut prev: Option<Frame> = None;
            for t in 0..=steps {
                // world bend = rest_bend + ang: straight at ang = -rest_bend
                let ang = -rest_bend - 0.8 + 1.6 * t as f64 / steps as f64;
                let p = Pose::new(vec![ID, rot(DVec3::Z, ang), ID, ID], [0.0; 3], None).unwrap();
                let w = fk(&s, &p).unwrap();
                let f = jp.pose(&w).unwrap().frames[k];
                assert_orthonormal(&f);
                if let Some(g) = prev {
                    let step = 1.6 / steps as f64;
                    for (u, v) in [(f.x, g.x), (f.y, g.y), (f.z, g.z)] {
                        assert!((v3(u) - v3(v)).length() < 2.0 * step, "jump at {ang}");
                    }
                }
                prev = Some(f);
            }
        }
    }

    #[test]
    fn straight_rest_limb_uses_a_fixed_perpendicular() {
        let s = arm(0.0);
        let jp = JointPlanes::new(&s);
        let f = jp.rest().frames[jp.index(1, Some(2)).unwrap()];
        assert_orthonormal(&f);
        assert!((v3(f.y) - DVec3::X).length() < 1e-12);
        assert!((v3(f.x) - DVec3::Z).length() < 1e-12);
    }

    fn twist_angle(rest: &Frame, posed: &Frame) -> f64 {
        let (x0, x1, y) = (v3(rest.x), v3(posed.x), v3(posed.y));
        x0.cross(x1).dot(y).atan2(x0.dot(x1))
    }

    #[test]
    fn a_pure_twist_turns_the_frames_by_the_twist_angle() {
        // straight arm along +x: twist the forearm bone (joint 1's rotation) about its
        // own axis. Positions stay; the wrist frame turns by φ, the elbow frame (half-way
        // between the upper arm and the forearm) by φ/2.
        let s = arm(0.0);
        let jp = JointPlanes::new(&s);
        for phi in [0.3, FRAC_PI_2, 2.0, -1.0] {
            let p = Pose::new(vec![ID, rot(DVec3::X, phi), ID, ID], [0.0; 3], None).unwrap();
            let w = fk(&s, &p).unwrap();
            let fr = jp.pose(&w).unwrap();
            let rest = jp.rest();
            let elbow = jp.index(1, Some(2)).unwrap();
            let wrist = jp.index(2, Some(3)).unwrap();
            let tip = jp.index(3, None).unwrap();
            assert!((twist_angle(&rest.frames[wrist], &fr.frames[wrist]) - phi).abs() < 1e-12);
            assert!((twist_angle(&rest.frames[tip], &fr.frames[tip]) - phi).abs() < 1e-12);
            assert!(
                (twist_angle(&rest.frames[elbow], &fr.frames[elbow]) - phi / 2.0).abs() < 1e-12
            );
            for f in &fr.frames {
                assert_orthonormal(f);
            }
        }
        // a twist of the end joint of a bent arm about its bone turns the end frame by φ
        let s = arm(1.0);
        let jp = JointPlanes::new(&s);
        let w0 = rest_world(&s);
        let axis = v3(w0.positions[3]) - v3(w0.positions[2]);
        let phi = 0.8;
        let p = Pose::new(vec![ID, ID, rot(axis, phi), ID], [0.0; 3], None).unwrap();
        let w = fk(&s, &p).unwrap();
        let fr = jp.pose(&w).unwrap();
        let tip = jp.index(3, None).unwrap();
        assert!((twist_angle(&jp.rest().frames[tip], &fr.frames[tip]) - phi).abs() < 1e-12);
        // and a twist of the end joint itself (end effector rotation)
        let p = Pose::new(vec![ID, ID, ID, rot(axis, phi)], [0.0; 3], None).unwrap();
        let fr = jp.pose(&fk(&s, &p).unwrap()).unwrap();
        assert!((twist_angle(&jp.rest().frames[tip], &fr.frames[tip]) - phi).abs() < 1e-12);
    }

    /// pelvis(0) with three branches: spine(1)→head(2), left leg(3)→(4), right leg(5)→(6);
    /// plus a zero-length hip joint (7) under 0 with child (8).
    fn branching() -> Skeleton {
        skel(
            vec![
                None,
                Some(0),
                Some(1),
                Some(0),
                Some(3),
                Some(0),
                Some(5),
                Some(0),
                Some(7),
            ],
            vec![
                [0.0, 1.0, 0.0],
                [0.0, 0.5, 0.0],
                [0.0, 0.6, 0.1],
                [0.2, -0.1, 0.0],
                [0.05, -0.8, 0.0],
                [-0.2, -0.1, 0.0],
                [-0.05, -0.8, 0.0],
                [0.0, 0.0, 0.0],
                [0.3, 0.3, 0.0],
            ],
        )
    }

    #[test]
    fn one_plane_per_child_branch() {
        let s = branching();
        let jp = JointPlanes::new(&s);
        assert_eq!(jp.frames_of(0).len(), 4);
        assert_eq!(jp.len(), 4 + 1 + 1 + 1 + 1 + 1 + 1 + 1 + 1);
        let w = rest_world(&s);
        for c in [1, 3, 5] {
            let k = jp.index(0, Some(c)).unwrap();
            assert_eq!(jp.keys()[k].kind, FrameKind::Root);
            let f = jp.rest().frames[k];
            let d = (v3(w.positions[c]) - v3(w.positions[0])).normalize();
            assert!(
                (v3(f.y) - d).length() < 1e-12,
                "root y along its child segment"
            );
        }
        // the zero-length branch 0 → 7 looks through to 8
        let f = jp.rest().frames[jp.index(0, Some(7)).unwrap()];
        let d = (v3(w.positions[8]) - v3(w.positions[0])).normalize();
        assert!((v3(f.y) - d).length() < 1e-12);
        // the end effector: y from the parent, x from the parent's frame
        let k = jp.index(2, None).unwrap();
        assert_eq!(jp.keys()[k].kind, FrameKind::End);
        let f = jp.rest().frames[k];
        let d = (v3(w.positions[2]) - v3(w.positions[1])).normalize();
        assert!((v3(f.y) - d).length() < 1e-12);
        let (pk, distal) = jp.segment_frames(2).unwrap();
        assert_eq!(pk, jp.index(1, Some(2)).unwrap());
        assert_eq!(distal, k..k + 1);
        assert!(jp.segment_frames(0).is_none());
        // posed: everything orthonormal and finite
        let n = s.len();
        let rots: Vec<[f64; 4]> = (0..n)
            .map(|j| rot(DVec3::new(1.0, j as f64, 0.5), 0.3 * j as f64 + 0.1))
            .collect();
        let w = fk(&s, &Pose::new(rots, [0.0; 3], None).unwrap()).unwrap();
        for f in jp.pose(&w).unwrap().frames {
            assert_orthonormal(&f);
        }
        for f in &jp.rest().frames {
            assert_orthonormal(f);
        }
    }

    #[test]
    fn single_joint_and_coincident_joints_give_finite_frames() {
        let s = skel(vec![None], vec![[1.0, 2.0, 3.0]]);
        let jp = JointPlanes::new(&s);
        assert_eq!(jp.keys()[0].kind, FrameKind::Single);
        assert_orthonormal(&jp.rest().frames[0]);
        let s = skel(vec![None, Some(0), Some(1)], vec![[0.0; 3]; 3]);
        let jp = JointPlanes::new(&s);
        for f in &jp.rest().frames {
            assert_orthonormal(f);
        }
        let p = Pose::new(vec![rot(DVec3::Z, 1.0), ID, ID], [0.0; 3], None).unwrap();
        for f in jp.pose(&fk(&s, &p).unwrap()).unwrap().frames {
            assert_orthonormal(&f);
        }
    }

    #[test]
    fn clip_frames_match_pose_frames_for_any_thread_count() {
        let s = branching();
        let jp = JointPlanes::new(&s);
        let n = s.len();
        let frames = 40;
        let mut rots = Vec::new();
        for f in 0..frames {
            for j in 0..n {
                rots.push(rot(
                    DVec3::new(1.0, f as f64, j as f64),
                    0.05 * (f + j) as f64,
                ));
            }
        }
        let clip = Clip::new(n, rots, vec![[0.0; 3]; frames], None).unwrap();
        let cw = fk_clip(&s, &clip).unwrap();
        let all = jp.clip(&cw).unwrap();
        for f in 0..frames {
            let one = jp.pose(&cw.frame(f)).unwrap();
            assert_eq!(&all[f * jp.len()..(f + 1) * jp.len()], &one.frames[..]);
        }
        let single = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| jp.clip(&cw).unwrap());
        assert_eq!(single, all);
        assert!(jp.pose(&WorldPose::default()).is_err());
    }
}
