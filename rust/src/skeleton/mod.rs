//! The skeleton layer (SPEC §5, §8): joint hierarchy, poses, forward kinematics, the
//! joint planes and twist-carrying frames the control-model mapping needs, Euler
//! conversion for motion files and analytic two-bone IK.
//!
//! # Conventions
//!
//! - Quaternions are unit `[x, y, z, w]` (`f64`), rotating column vectors
//!   (`v' = q v q*`); products compose right to left (`R_p q_i` applies `q_i` first).
//! - Everything is `f64`; arrays are `Vec<[f64; K]>` rows, multi-frame data is
//!   frame-major (row `f·#J + j`).
//! - A pose's local rotation of a joint **replaces** its rest rotation (BVH and glTF
//!   semantics): [`Pose::rest`] holds the skeleton's rest rotations, and the all-identity
//!   pose of a BVH skeleton is its rest pose.
//! - FK: `R_root = q_root`, `J_root = root_translation`; for a child `i` of `p`:
//!   `R_i = R_p q_i`, `J_i = J_p + R_p t_i` with `t_i` the rest offset (or the pose's
//!   per-joint translation when it has them, e.g. BVH position channels).
//!
//! # API in five lines
//!
//! ```
//! use layeranim::skeleton::{fk, JointPlanes, Pose, Skeleton};
//! let s = Skeleton::new(
//!     vec!["hip".into(), "knee".into(), "ankle".into()],
//!     vec![None, Some(0), Some(1)],                        // parents (one root)
//!     vec![[0.0, 1.0, 0.0], [0.0, -0.5, 0.0], [0.0, -0.5, 0.1]],  // rest offsets #J×3
//!     None,                                                // rest rotations #J×4 (identity)
//! ).unwrap();
//! let planes = JointPlanes::new(&s);                       // layout + rest frames
//! let world = fk(&s, &Pose::rest(&s)).unwrap();            // J (positions) and R (rotations)
//! let frames = planes.pose(&world).unwrap();               // one Frame per FrameKey
//! let knee = planes.index(1, Some(2)).unwrap();            // the knee's plane for the branch to the ankle
//! assert!(frames.frames[knee].side(world.positions[2]) > 0.0);   // child side: y·(X − J) > 0
//! ```
//!
//! # Joint frames for a deformer (SPEC §5–§7)
//!
//! [`JointPlanes::new`] fixes a **frame layout** for a skeleton: a list of
//! [`FrameKey`]`{ joint, child, kind }`, ordered by joint index and then child index.
//! A joint with `n ≥ 1` children has `n` frames — **one per child branch** (`child =
//! Some(c)`); a joint without children has one (`child = None`, an end effector). The
//! same layout is used for the rest pose ([`JointPlanes::rest`]) and every posed
//! [`JointFrames`] ([`JointPlanes::pose`], [`JointPlanes::pose_into`] without allocation,
//! [`JointPlanes::clip`] for a whole clip in parallel), so a deformer binds to frame
//! indices once and reuses them.
//!
//! A [`Frame`] has `origin = J_i` and right-handed orthonormal `x, y, z`
//! (`x × y = z`). The joint plane is `y·(X − J_i) = 0`; `y` points from the parent side
//! to the child side ([`Frame::side`] > 0 on the child side).
//!
//! - `Chain` (joint with a parent, per child branch): `a = normalize(J_c − J_i)`,
//!   `b = normalize(J_p − J_i)`, `y = normalize(a − b)` — the plane bisects the joint
//!   angle exactly. Rest `x = normalize(a × b)` (bend axis), `z = x × y = normalize(a +
//!   b)` (bisector); a straight rest limb takes the fixed perpendicular
//!   [`fixed_perpendicular`]`(y)`.
//! - `Root` (per child branch): `y = normalize(J_c − J_root)`; rest `x` the fixed
//!   perpendicular.
//! - `End` (no children): `y = normalize(J_i − J_p)`, rest `x` from the parent's frame of
//!   the branch leading here (orthogonalised).
//! - Zero-length segments (e.g. CMU `LHipJoint`) are looked through: `J_c` is the first
//!   joint down the branch (following first children) that does not coincide with
//!   `J_i`, `J_p` the first such ancestor.
//!
//! **Twist-carrying**: in a pose, `y` is recomputed from the posed joint positions as
//! above, and `x` is the rest `x` carried by a rotation `H`, then re-orthogonalised
//! against the new `y` (`z = x × y`). With `D_j = R_j R_j,rest⁻¹` (how far segment
//! `j → child` turned from rest): `Chain`: `H = slerp(D_parent, D_i, ½)` — half-way
//! between the two segments meeting at `i`; `Root` and `End`: `H = D_i`. Consequences
//! (tested): a bend in the rest bend plane reproduces the paper's frame; frames are
//! continuous through a straight limb; twisting bone `i → c` about its own axis by `φ`
//! turns the frame at `c` by `φ` and the frame at `i` by `φ/2`, so the geometry between
//! two planes twists progressively.
//!
//! For segment `p → c`, [`JointPlanes::segment_frames`]`(c)` gives the proximal frame
//! (at `p`, branch `c`) and the distal frames (at `c`: one per child of `c`, or its end
//! frame).

mod euler;
mod ik;
mod joint_plane;
mod keyframes;
mod pose;
mod reeb;
mod retarget;
#[allow(clippy::module_inception)]
mod skeleton;

pub use euler::{euler_to_quat, parse_order, quat_to_euler, EulerOrder};
pub use ik::{two_bone_ik, TwoBoneIk};
pub use joint_plane::{fixed_perpendicular, Frame, FrameKey, FrameKind, JointFrames, JointPlanes};
pub use keyframes::{sample_rotations, sample_vectors};
pub use pose::{fk, fk_clip, fk_into, rest_world, skeleton_size, Clip, ClipWorld, Pose, WorldPose};
pub use reeb::{reeb_graph, ReebGraph};
pub use retarget::retarget;
pub use skeleton::Skeleton;
