//! Based on: SPEC §8 (analytic two-bone IK for posing a limb end at a target): the
//! law of cosines places the middle joint in the plane of the target and a pole.

use super::joint_plane::fixed_perpendicular;
use super::pose::{fk, q, v3, Pose};
use super::skeleton::Skeleton;
use crate::error::{Error, Result};
use crate::math::{DQuat, DVec3};

/// Result of [`two_bone_ik`].
#[derive(Debug, Clone, PartialEq)]
pub struct TwoBoneIk {
    /// the input pose with the local rotations of the limb's upper and middle joint
    /// changed (everything else, including the end joint's local rotation, kept)
    pub pose: Pose,
    /// whether the target was within reach (else the limb is fully extended towards it)
    pub reached: bool,
    /// distance from the end joint to the target after solving
    pub distance: f64,
}

/// Pose the limb `upper → middle → end` (`middle = parent(end)`,
/// `upper = parent(middle)`) so that `end` reaches `target` (world), bending towards
/// `pole` (a world point; default: keep the current bend plane). Unreachable targets
/// (too far or too close) leave the limb at full extension (or full fold) pointing at
/// the target. Errors when `end` has no grandparent or a bone has zero length.
pub fn two_bone_ik(
    skeleton: &Skeleton,
    pose: &Pose,
    end: usize,
    target: [f64; 3],
    pole: Option<[f64; 3]>,
) -> Result<TwoBoneIk> {
    if end >= skeleton.len() {
        return Err(Error::IndexOutOfRange {
            what: "two_bone_ik end joint".into(),
            row: 0,
            index: end as u64,
            len: skeleton.len(),
        });
    }
    let name = &skeleton.names()[end];
    let mid = skeleton
        .parent(end)
        .ok_or_else(|| Error::invalid(format!("two_bone_ik: end joint '{name}' has no parent")))?;
    let up = skeleton.parent(mid).ok_or_else(|| {
        Error::invalid(format!(
            "two_bone_ik: end joint '{name}' has no grandparent (needs upper → middle → end)"
        ))
    })?;
    if target
        .iter()
        .chain(pole.iter().flatten())
        .any(|v| !v.is_finite())
    {
        return Err(Error::NonFinite {
            what: "two_bone_ik target/pole".into(),
            row: 0,
        });
    }
    let w = fk(skeleton, pose)?;
    let (a, b, c) = (
        v3(w.positions[up]),
        v3(w.positions[mid]),
        v3(w.positions[end]),
    );
    let t = v3(target);
    let (l1, l2) = ((b - a).length(), (c - b).length());
    let size = (l1 + l2).max(f64::MIN_POSITIVE);
    if l1 <= 1e-12 * size || l2 <= 1e-12 * size {
        return Err(Error::invalid(format!(
            "two_bone_ik: a bone of the limb ending at '{name}' has zero length"
        )));
    }
    let to_t = t - a;
    let dist = to_t.length();
    let dir = if dist > 1e-12 * size {
        to_t / dist
    } else {
        (c - a).try_normalize().unwrap_or((b - a) / l1)
    };
    let (lo, hi) = ((l1 - l2).abs(), l1 + l2);
    let reached = dist >= lo - 1e-12 * size && dist <= hi + 1e-12 * size;
    let d = dist.clamp(lo, hi);
    // bend direction: towards the pole, else the current middle joint, else any
    let perp = |v: DVec3| {
        let p = v - v.dot(dir) * dir;
        (p.length() > 1e-9 * size).then(|| p.normalize())
    };
    let bend = pole
        .and_then(|p| perp(v3(p) - a))
        .or_else(|| perp(b - a))
        .unwrap_or_else(|| v3(fixed_perpendicular(dir.to_array())));
    let cos_a =
        ((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d.max(f64::MIN_POSITIVE))).clamp(-1.0, 1.0);
    let sin_a = (1.0 - cos_a * cos_a).sqrt();
    let b_new = a + l1 * (cos_a * dir + sin_a * bend);
    let c_new = a + d * dir;
    let d1 = DQuat::from_rotation_arc((b - a) / l1, (b_new - a) / l1);
    let c1 = a + d1 * (c - a);
    let d2 = DQuat::from_rotation_arc((c1 - b_new) / l2, ((c_new - b_new) / l2).normalize());
    let r_up = q(w.rotations[up]);
    let r_up_new = (d1 * r_up).normalize();
    let r_mid_new = (d2 * d1 * q(w.rotations[mid])).normalize();
    let mut rotations = pose.rotations().to_vec();
    rotations[up] = match skeleton.parent(up) {
        Some(p) => (q(w.rotations[p]).inverse() * r_up_new).normalize(),
        None => r_up_new,
    }
    .to_array();
    rotations[mid] = (r_up_new.inverse() * r_mid_new).normalize().to_array();
    let new_pose = Pose::new(
        rotations,
        pose.root_translation(),
        pose.translations().map(|t| t.to_vec()),
    )?;
    let reached_at = v3(fk(skeleton, &new_pose)?.positions[end]);
    Ok(TwoBoneIk {
        pose: new_pose,
        reached,
        distance: (reached_at - t).length(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leg() -> Skeleton {
        Skeleton::new(
            vec!["pelvis".into(), "hip".into(), "knee".into(), "ankle".into()],
            vec![None, Some(0), Some(1), Some(2)],
            vec![
                [0.0, 1.0, 0.0],
                [0.1, 0.0, 0.0],
                [0.0, -0.45, 0.02],
                [0.0, -0.4, -0.03],
            ],
            None,
        )
        .unwrap()
    }

    #[test]
    fn reaches_reachable_targets_and_bends_towards_the_pole() {
        let s = leg();
        let id = [0.0, 0.0, 0.0, 1.0];
        let rz = DQuat::from_rotation_z(0.4).to_array();
        let base = Pose::new(vec![rz, id, id, id], [0.0, 1.0, 0.0], None).unwrap();
        for (k, target) in [
            [0.3, 0.5, 0.2],
            [0.1, 0.3, 0.0],
            [-0.2, 0.6, 0.5],
            [0.3, 0.35, -0.1],
        ]
        .into_iter()
        .enumerate()
        {
            let pole = [0.0, 0.5, 3.0];
            let r = two_bone_ik(&s, &base, 3, target, Some(pole)).unwrap();
            assert!(r.reached, "case {k}");
            assert!(r.distance < 1e-6, "case {k}: {}", r.distance);
            let w = fk(&s, &r.pose).unwrap();
            // the knee lies on the pole's side of the hip→target line
            let (a, b) = (v3(w.positions[1]), v3(w.positions[2]));
            let dir = (v3(target) - a).normalize();
            let pk = (b - a) - (b - a).dot(dir) * dir;
            let pp = (v3(pole) - a) - (v3(pole) - a).dot(dir) * dir;
            assert!(pk.dot(pp) > 0.0, "case {k}");
            // bone lengths preserved
            let w0 = fk(&s, &base).unwrap();
            for (x, y) in [(1, 2), (2, 3)] {
                let l0 = (v3(w0.positions[y]) - v3(w0.positions[x])).length();
                let l = (v3(w.positions[y]) - v3(w.positions[x])).length();
                assert!((l - l0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn unreachable_targets_stop_at_full_extension() {
        let s = leg();
        let p = Pose::rest(&s);
        let target = [3.0, -2.0, 1.0];
        let r = two_bone_ik(&s, &p, 3, target, None).unwrap();
        assert!(!r.reached);
        let w = fk(&s, &r.pose).unwrap();
        let (a, b, c) = (v3(w.positions[1]), v3(w.positions[2]), v3(w.positions[3]));
        let l = (b - a).length() + (c - b).length();
        assert!(((c - a).length() - l).abs() < 1e-9, "fully extended");
        let dir = (v3(target) - a).normalize();
        assert!(
            ((c - a).normalize() - dir).length() < 1e-9,
            "pointing at the target"
        );
        assert!((r.distance - ((v3(target) - a).length() - l)).abs() < 1e-9);
    }

    #[test]
    fn bad_limbs_are_errors() {
        let s = leg();
        let p = Pose::rest(&s);
        assert!(two_bone_ik(&s, &p, 1, [0.0; 3], None).is_err());
        assert!(two_bone_ik(&s, &p, 9, [0.0; 3], None).is_err());
        assert!(two_bone_ik(&s, &p, 3, [f64::NAN, 0.0, 0.0], None).is_err());
    }
}
