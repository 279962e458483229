//! Based on: SPEC §5 (forward kinematics gives every joint's world position `J` and
//! rotation `R` for a pose) and §8 (clips of poses).
//!
//! Local transform of joint `i`: translate by `t_i` (its rest offset, or the pose's
//! per-joint translation, or for the root the pose's root translation), then rotate by
//! the pose's local rotation `q_i` (which *replaces* the rest rotation, as in BVH and
//! glTF). World: `R_i = R_p q_i`, `J_i = J_p + R_p t_i`; root: `R = q_root`,
//! `J = root_translation`.

use rayon::prelude::*;

use super::skeleton::{finite3, unit_quat, Skeleton};
use crate::error::{Error, Result};
use crate::math::{DQuat, DVec3};

/// One pose of a skeleton (validated: finite, unit quaternions).
#[derive(Debug, Clone, PartialEq)]
pub struct Pose {
    rotations: Vec<[f64; 4]>,
    root_translation: [f64; 3],
    translations: Option<Vec<[f64; 3]>>,
}

impl Pose {
    /// - `rotations`: #J×4 local rotations, unit quaternions `[x, y, z, w]` (normalised
    ///   when within 1e-3 of unit norm, else an error naming the row)
    /// - `root_translation`: world position of the root joint
    /// - `translations`: optional #J×3 local translations replacing the rest offsets of
    ///   the non-root joints (BVH position channels on non-root joints); the root's row
    ///   is ignored (`root_translation` places the root)
    pub fn new(
        rotations: Vec<[f64; 4]>,
        root_translation: [f64; 3],
        translations: Option<Vec<[f64; 3]>>,
    ) -> Result<Pose> {
        let rotations = rotations
            .into_iter()
            .enumerate()
            .map(|(i, q)| unit_quat(q, "rotations", i))
            .collect::<Result<Vec<_>>>()?;
        let root_translation = finite3(root_translation, "root_translation", 0)?;
        if let Some(t) = &translations {
            if t.len() != rotations.len() {
                return Err(Error::Shape {
                    what: "translations".into(),
                    expected: format!("{} rows (one per rotation)", rotations.len()),
                    got: format!("{} rows", t.len()),
                });
            }
            for (i, v) in t.iter().enumerate() {
                finite3(*v, "translations", i)?;
            }
        }
        Ok(Pose {
            rotations,
            root_translation,
            translations,
        })
    }

    /// The rest pose of `skeleton`: rest rotations, root at its rest offset.
    pub fn rest(skeleton: &Skeleton) -> Pose {
        Pose {
            rotations: skeleton.rest_rotations().to_vec(),
            root_translation: skeleton.rest_offsets()[skeleton.root()],
            translations: None,
        }
    }

    /// Local rotations, #J×4 `[x, y, z, w]`.
    pub fn rotations(&self) -> &[[f64; 4]] {
        &self.rotations
    }

    /// Root world translation.
    pub fn root_translation(&self) -> [f64; 3] {
        self.root_translation
    }

    /// Per-joint local translations #J×3, when the pose has them.
    pub fn translations(&self) -> Option<&[[f64; 3]]> {
        self.translations.as_deref()
    }

    /// Number of joints the pose is for.
    pub fn len(&self) -> usize {
        self.rotations.len()
    }

    /// True for a pose of no joints.
    pub fn is_empty(&self) -> bool {
        self.rotations.is_empty()
    }
}

/// World transforms of every joint for one pose.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct WorldPose {
    /// World joint positions `J`, #J×3.
    pub positions: Vec<[f64; 3]>,
    /// World joint rotations `R`, #J×4 unit quaternions `[x, y, z, w]`.
    pub rotations: Vec<[f64; 4]>,
}

/// A clip: #F poses of one skeleton, stored frame-major (validated).
#[derive(Debug, Clone, PartialEq)]
pub struct Clip {
    n_joints: usize,
    rotations: Vec<[f64; 4]>,
    root_translations: Vec<[f64; 3]>,
    translations: Option<Vec<[f64; 3]>>,
}

impl Clip {
    /// - `n_joints`: #J
    /// - `rotations`: (#F·#J)×4 local rotations, frame-major (row `f·J + j`)
    /// - `root_translations`: #F×3
    /// - `translations`: optional (#F·#J)×3 local translations of non-root joints
    pub fn new(
        n_joints: usize,
        rotations: Vec<[f64; 4]>,
        root_translations: Vec<[f64; 3]>,
        translations: Option<Vec<[f64; 3]>>,
    ) -> Result<Clip> {
        if n_joints == 0 {
            return Err(Error::Empty {
                what: "clip (no joints)".into(),
            });
        }
        let frames = root_translations.len();
        if rotations.len() != frames * n_joints {
            return Err(Error::Shape {
                what: "clip rotations".into(),
                expected: format!(
                    "{frames} frames × {n_joints} joints = {} rows",
                    frames * n_joints
                ),
                got: format!("{} rows", rotations.len()),
            });
        }
        let rotations = rotations
            .into_iter()
            .enumerate()
            .map(|(i, q)| unit_quat(q, "rotations", i))
            .collect::<Result<Vec<_>>>()?;
        for (i, v) in root_translations.iter().enumerate() {
            finite3(*v, "root_translations", i)?;
        }
        if let Some(t) = &translations {
            if t.len() != rotations.len() {
                return Err(Error::Shape {
                    what: "clip translations".into(),
                    expected: format!("{} rows (frames × joints)", rotations.len()),
                    got: format!("{} rows", t.len()),
                });
            }
            for (i, v) in t.iter().enumerate() {
                finite3(*v, "translations", i)?;
            }
        }
        Ok(Clip {
            n_joints,
            rotations,
            root_translations,
            translations,
        })
    }

    /// Number of frames #F.
    pub fn frames(&self) -> usize {
        self.root_translations.len()
    }

    /// Number of joints #J.
    pub fn n_joints(&self) -> usize {
        self.n_joints
    }

    /// Local rotations, (#F·#J)×4.
    pub fn rotations(&self) -> &[[f64; 4]] {
        &self.rotations
    }

    /// Root translations, #F×3.
    pub fn root_translations(&self) -> &[[f64; 3]] {
        &self.root_translations
    }

    /// Per-joint local translations (#F·#J)×3, when present.
    pub fn translations(&self) -> Option<&[[f64; 3]]> {
        self.translations.as_deref()
    }

    /// Frame `f` as a [`Pose`].
    pub fn pose(&self, f: usize) -> Pose {
        let r = f * self.n_joints..(f + 1) * self.n_joints;
        Pose {
            rotations: self.rotations[r.clone()].to_vec(),
            root_translation: self.root_translations[f],
            translations: self.translations.as_ref().map(|t| t[r].to_vec()),
        }
    }
}

/// World transforms of every joint for every frame of a clip, frame-major.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipWorld {
    /// #J
    pub n_joints: usize,
    /// World positions, (#F·#J)×3 (row `f·J + j`).
    pub positions: Vec<[f64; 3]>,
    /// World rotations, (#F·#J)×4 `[x, y, z, w]`.
    pub rotations: Vec<[f64; 4]>,
}

impl ClipWorld {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.positions.len() / self.n_joints.max(1)
    }

    /// Frame `f` as a [`WorldPose`] (a copy).
    pub fn frame(&self, f: usize) -> WorldPose {
        let r = f * self.n_joints..(f + 1) * self.n_joints;
        WorldPose {
            positions: self.positions[r.clone()].to_vec(),
            rotations: self.rotations[r].to_vec(),
        }
    }
}

#[inline]
pub(crate) fn q(v: [f64; 4]) -> DQuat {
    DQuat::from_xyzw(v[0], v[1], v[2], v[3])
}

#[inline]
pub(crate) fn v3(v: [f64; 3]) -> DVec3 {
    DVec3::new(v[0], v[1], v[2])
}

fn check_len(skeleton: &Skeleton, n: usize, what: &str) -> Result<()> {
    if n != skeleton.len() {
        return Err(Error::Shape {
            what: what.into(),
            expected: format!("{} joints (the skeleton's)", skeleton.len()),
            got: format!("{n} joints"),
        });
    }
    Ok(())
}

/// The FK kernel on one frame's slices (inputs trusted: validated by the callers).
fn fk_frame(
    skeleton: &Skeleton,
    rotations: &[[f64; 4]],
    root_translation: [f64; 3],
    translations: Option<&[[f64; 3]]>,
    out_pos: &mut [[f64; 3]],
    out_rot: &mut [[f64; 4]],
) {
    let offsets = skeleton.rest_offsets();
    for &j in skeleton.order() {
        let local = q(rotations[j]);
        match skeleton.parent(j) {
            None => {
                out_pos[j] = root_translation;
                out_rot[j] = local.normalize().to_array();
            }
            Some(p) => {
                let rp = q(out_rot[p]);
                let t = match translations {
                    Some(t) => t[j],
                    None => offsets[j],
                };
                out_pos[j] = (v3(out_pos[p]) + rp * v3(t)).to_array();
                out_rot[j] = (rp * local).normalize().to_array();
            }
        }
    }
}

/// Forward kinematics of one pose: world positions and rotations of every joint.
/// Errors when the pose has a different joint count than the skeleton.
pub fn fk(skeleton: &Skeleton, pose: &Pose) -> Result<WorldPose> {
    let mut out = WorldPose::default();
    fk_into(skeleton, pose, &mut out)?;
    Ok(out)
}

/// [`fk`] into a caller-owned [`WorldPose`] (resized as needed; no allocation when it
/// already has #J rows) — the per-frame path.
pub fn fk_into(skeleton: &Skeleton, pose: &Pose, out: &mut WorldPose) -> Result<()> {
    check_len(skeleton, pose.len(), "pose rotations")?;
    let n = skeleton.len();
    out.positions.resize(n, [0.0; 3]);
    out.rotations.resize(n, [0.0, 0.0, 0.0, 1.0]);
    fk_frame(
        skeleton,
        &pose.rotations,
        pose.root_translation,
        pose.translations.as_deref(),
        &mut out.positions,
        &mut out.rotations,
    );
    Ok(())
}

/// World transforms of the rest pose ([`Pose::rest`]).
pub fn rest_world(skeleton: &Skeleton) -> WorldPose {
    fk(skeleton, &Pose::rest(skeleton)).expect("the rest pose matches its skeleton")
}

/// Forward kinematics of a whole clip, parallel over frames (each frame is computed
/// independently, so any thread count gives identical bytes).
pub fn fk_clip(skeleton: &Skeleton, clip: &Clip) -> Result<ClipWorld> {
    check_len(skeleton, clip.n_joints, "clip")?;
    let n = skeleton.len();
    let frames = clip.frames();
    let mut positions = vec![[0.0; 3]; frames * n];
    let mut rotations = vec![[0.0, 0.0, 0.0, 1.0]; frames * n];
    positions
        .par_chunks_mut(n)
        .zip(rotations.par_chunks_mut(n))
        .enumerate()
        .with_min_len(16)
        .for_each(|(f, (pos, rot))| {
            let r = f * n..(f + 1) * n;
            fk_frame(
                skeleton,
                &clip.rotations[r.clone()],
                clip.root_translations[f],
                clip.translations.as_ref().map(|t| &t[r]),
                pos,
                rot,
            );
        });
    Ok(ClipWorld {
        n_joints: n,
        positions,
        rotations,
    })
}

/// Size of a skeleton: the diagonal of the bounding box of its rest joint positions
/// (0 for a single joint). Tolerances are relative to it.
pub fn skeleton_size(skeleton: &Skeleton) -> f64 {
    let w = rest_world(skeleton);
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for p in &w.positions {
        lo = lo.min(v3(*p));
        hi = hi.max(v3(*p));
    }
    (hi - lo).length()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain() -> Skeleton {
        Skeleton::new(
            vec!["a".into(), "b".into(), "c".into()],
            vec![None, Some(0), Some(1)],
            vec![[1.0, 2.0, 3.0], [0.0, 1.0, 0.0], [0.0, 2.0, 0.0]],
            None,
        )
        .unwrap()
    }

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        (0..3).all(|k| (a[k] - b[k]).abs() < 1e-12)
    }

    #[test]
    fn rest_fk_sums_offsets() {
        let w = rest_world(&chain());
        assert!(close(w.positions[2], [1.0, 5.0, 3.0]));
        assert!((skeleton_size(&chain()) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn rotation_of_a_joint_moves_its_descendants() {
        let s = chain();
        let rz = DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2).to_array();
        let id = [0.0, 0.0, 0.0, 1.0];
        let p = Pose::new(vec![id, rz, id], [0.0; 3], None).unwrap();
        let w = fk(&s, &p).unwrap();
        assert!(close(w.positions[1], [0.0, 1.0, 0.0]));
        // b rotated 90° about z: its child offset (0,2,0) becomes (-2,0,0)
        assert!(close(w.positions[2], [-2.0, 1.0, 0.0]));
        // per-joint translations replace offsets
        let p = Pose::new(
            vec![id; 3],
            [0.0; 3],
            Some(vec![[9.0; 3], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]),
        )
        .unwrap();
        let w = fk(&s, &p).unwrap();
        assert!(close(w.positions[2], [0.0, 0.0, 2.0]));
        assert!(fk(&s, &Pose::new(vec![id; 2], [0.0; 3], None).unwrap()).is_err());
    }

    #[test]
    fn clip_fk_equals_per_pose_fk_and_is_thread_independent() {
        let s = chain();
        let frames = 50;
        let mut rot = Vec::new();
        let mut root = Vec::new();
        for f in 0..frames {
            let t = f as f64 * 0.1;
            for j in 0..3 {
                let axis = DVec3::new(1.0, t.sin(), j as f64).normalize();
                rot.push(DQuat::from_axis_angle(axis, t * (j + 1) as f64).to_array());
            }
            root.push([t, 0.0, -t]);
        }
        let clip = Clip::new(3, rot, root, None).unwrap();
        let all = fk_clip(&s, &clip).unwrap();
        for f in 0..frames {
            assert_eq!(all.frame(f), fk(&s, &clip.pose(f)).unwrap());
        }
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| fk_clip(&s, &clip).unwrap());
        assert_eq!(one, all);
    }

    #[test]
    fn rejects_bad_clips() {
        assert!(Clip::new(3, vec![[0.0, 0.0, 0.0, 1.0]; 5], vec![[0.0; 3]; 2], None).is_err());
        let e = Clip::new(1, vec![[0.0, 0.0, 0.0, 2.0]], vec![[0.0; 3]], None).unwrap_err();
        assert!(e.to_string().contains("rotations[0]"), "{e}");
        let e = Pose::new(vec![[0.0, 0.0, 0.0, 1.0]], [f64::NAN, 0.0, 0.0], None).unwrap_err();
        assert!(matches!(e, Error::NonFinite { .. }));
    }
}
