//! Based on: SPEC §8 (retargeting a clip onto a fitted skeleton by joint-name
//! mapping). Beyond the paper: rest-pose differences are handled by aligning the rest
//! bone directions, and root motion is scaled (by leg length, chosen by the caller).
//!
//! For a mapped pair (target `t`, source `s`) with world rotations `R` and rest world
//! rotations `R⁰`: `D_s = R_s R_s⁰⁻¹` is how far the source joint turned from its rest;
//! `C_t` rotates the target's rest bone direction (towards its first mapped descendant)
//! onto the source's (at a joint with several mapped branches, the TRIAD frame of two
//! branch directions onto the source's); the target's world rotation is `R_t = D_s C_t R_t⁰`, so every
//! mapped bone points where the source bone points and twists with it. Unmapped target
//! joints keep their rest local rotations. Both skeletons are assumed to share the
//! world's up axis and facing at rest (as BVH, glTF and MakeHuman files do).

use super::pose::{fk_clip, q, rest_world, v3, Clip};
use super::skeleton::Skeleton;
use crate::error::{Error, Result};
use crate::math::{DMat3, DQuat, DVec3};

/// Retarget `clip` (on `source`) onto `target`. `pairs`: (target joint, source joint),
/// each target joint at most once. `root_scale` multiplies the world trajectory of the
/// top-most mapped joint (use the ratio of leg lengths target/source). Returns a clip
/// on `target` (no per-joint translations).
pub fn retarget(
    source: &Skeleton,
    clip: &Clip,
    target: &Skeleton,
    pairs: &[(usize, usize)],
    root_scale: f64,
) -> Result<Clip> {
    let (nt, ns) = (target.len(), source.len());
    if !(root_scale.is_finite() && root_scale > 0.0) {
        return Err(Error::invalid(format!(
            "retarget: root_scale must be a positive number, got {root_scale}"
        )));
    }
    if pairs.is_empty() {
        return Err(Error::Empty {
            what: "retarget joint map (no joint pairs)".into(),
        });
    }
    let mut src_of = vec![None; nt];
    for (row, &(t, s)) in pairs.iter().enumerate() {
        if t >= nt {
            return Err(Error::IndexOutOfRange {
                what: "retarget pairs (target joint)".into(),
                row,
                index: t as u64,
                len: nt,
            });
        }
        if s >= ns {
            return Err(Error::IndexOutOfRange {
                what: "retarget pairs (source joint)".into(),
                row,
                index: s as u64,
                len: ns,
            });
        }
        if src_of[t].is_some() {
            return Err(Error::invalid(format!(
                "retarget: target joint '{}' is mapped twice",
                target.names()[t]
            )));
        }
        src_of[t] = Some(s);
    }
    let sw = fk_clip(source, clip)?;
    let s0 = rest_world(source);
    let t0 = rest_world(target);
    let depth_t = target.depths();
    let is_desc = |sk: &Skeleton, anc: usize, mut j: usize| {
        while let Some(p) = sk.parent(j) {
            if p == anc {
                return true;
            }
            j = p;
        }
        false
    };
    // rest alignment per target joint
    let mut align = vec![DQuat::IDENTITY; nt];
    for &t in target.order() {
        let inherited = target
            .parent(t)
            .map(|p| align[p])
            .unwrap_or(DQuat::IDENTITY);
        let Some(s) = src_of[t] else {
            align[t] = inherited;
            continue;
        };
        // per branch of t, the first mapped descendant (breadth first) whose rest
        // direction is defined in both skeletons (zero-length bones are looked through)
        let mut dirs: Vec<(DVec3, DVec3)> = Vec::new();
        for &c in target.children(t) {
            let mut queue = std::collections::VecDeque::from([c]);
            while let Some(j) = queue.pop_front() {
                if let Some(sj) = src_of[j] {
                    if is_desc(source, s, sj) {
                        let ut = v3(t0.positions[j]) - v3(t0.positions[t]);
                        let us = v3(s0.positions[sj]) - v3(s0.positions[s]);
                        if let (Some(ut), Some(us)) = (ut.try_normalize(), us.try_normalize()) {
                            dirs.push((ut, us));
                            break;
                        }
                    }
                }
                queue.extend(target.children(j));
            }
        }
        align[t] = match dirs.len() {
            0 => inherited,
            1 => DQuat::from_rotation_arc(dirs[0].0, dirs[0].1),
            _ => hub_alignment(&dirs),
        };
    }
    // top-most mapped target joint carries the trajectory
    let top = (0..nt)
        .filter(|&t| src_of[t].is_some())
        .min_by_key(|&t| (depth_t[t], t))
        .expect("pairs is not empty");
    let top_src = src_of[top].expect("mapped");
    let frames = clip.frames();
    let mut rotations = Vec::with_capacity(frames * nt);
    let mut roots = Vec::with_capacity(frames);
    let mut world_r = vec![DQuat::IDENTITY; nt];
    let mut world_p = vec![DVec3::ZERO; nt];
    let offsets = target.rest_offsets();
    for f in 0..frames {
        let base = rotations.len();
        rotations.resize(base + nt, [0.0, 0.0, 0.0, 1.0]);
        for &t in target.order() {
            let rp = target
                .parent(t)
                .map(|p| world_r[p])
                .unwrap_or(DQuat::IDENTITY);
            let r = match src_of[t] {
                Some(s) => {
                    let d = q(sw.rotations[f * ns + s]) * q(s0.rotations[s]).inverse();
                    (d * align[t] * q(t0.rotations[t])).normalize()
                }
                None => (rp * q(target.rest_rotations()[t])).normalize(),
            };
            world_r[t] = r;
            world_p[t] = match target.parent(t) {
                Some(p) => world_p[p] + rp * v3(offsets[t]),
                None => DVec3::ZERO,
            };
            rotations[base + t] = (rp.inverse() * r).normalize().to_array();
        }
        let want = root_scale * v3(sw.positions[f * ns + top_src]);
        roots.push((want - world_p[top]).to_array());
    }
    Clip::new(nt, rotations, roots, None)
}

/// Rotation taking the target's rest branch directions onto the source's at a joint
/// with several mapped branches (a pelvis, a chest): TRIAD on two well-conditioned
/// vectors. With three or more branches: the branch `k` lying best on the symmetry
/// plane of two others `i, j` (the spine between the legs) is the primary vector and
/// `d_i − d_j` (left − right) the secondary; with two branches, the two directions.
fn hub_alignment(dirs: &[(DVec3, DVec3)]) -> DQuat {
    let (p, q) = if dirs.len() == 2 {
        ((dirs[0].0, dirs[0].1), (dirs[1].0, dirs[1].1))
    } else {
        // the branch k lying best on the symmetry plane of two others i, j (the spine
        // between the legs), in both skeletons
        let mut best = (0, 1, 2, f64::INFINITY);
        let n = dirs.len();
        for k in 0..n {
            for i in 0..n {
                for j in i + 1..n {
                    if i == k || j == k {
                        continue;
                    }
                    let sym = |w: usize| {
                        let pick = |x: &(DVec3, DVec3)| if w == 0 { x.0 } else { x.1 };
                        (pick(&dirs[k]).dot(pick(&dirs[i])) - pick(&dirs[k]).dot(pick(&dirs[j])))
                            .abs()
                    };
                    let score = sym(0) + sym(1);
                    if score < best.3 {
                        best = (k, i, j, score);
                    }
                }
            }
        }
        let (k, i, j, _) = best;
        let sec = (dirs[i].0 - dirs[j].0, dirs[i].1 - dirs[j].1);
        ((dirs[k].0, dirs[k].1), sec)
    };
    let triad = |u: DVec3, v: DVec3| -> Option<DMat3> {
        let a = u.try_normalize()?;
        let b = a.cross(v).try_normalize()?;
        Some(DMat3::from_cols(a, b, a.cross(b)))
    };
    match (triad(p.0, q.0), triad(p.1, q.1)) {
        (Some(ft), Some(fs)) => DQuat::from_mat3(&(fs * ft.transpose())).normalize(),
        _ => DQuat::from_rotation_arc(p.0, p.1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::fk;

    fn chain(scale: f64, bend: bool) -> Skeleton {
        let tip = if bend {
            [0.0, -1.0, 0.0]
        } else {
            [1.0, 0.0, 0.0]
        };
        Skeleton::new(
            vec!["root".into(), "a".into(), "b".into(), "c".into()],
            vec![None, Some(0), Some(1), Some(2)],
            vec![
                [0.0, 1.0, 0.0],
                [scale, 0.0, 0.0],
                [scale, 0.0, 0.0],
                tip.map(|v| v * scale),
            ],
            None,
        )
        .unwrap()
    }

    #[test]
    fn bone_directions_follow_the_source_across_rest_pose_differences() {
        let src = chain(1.0, false);
        let dst = chain(2.0, true); // other proportions, last bone bent at rest
        let id = [0.0, 0.0, 0.0, 1.0];
        let r1 = DQuat::from_rotation_z(0.7).to_array();
        let r2 = DQuat::from_rotation_y(-0.4).to_array();
        let clip = Clip::new(4, vec![id, r1, r2, id], vec![[0.5, 1.0, 0.0]], None).unwrap();
        let pairs = [(0, 0), (1, 1), (2, 2), (3, 3)];
        let out = retarget(&src, &clip, &dst, &pairs, 2.0).unwrap();
        let ws = fk(&src, &clip.pose(0)).unwrap();
        let wt = fk(&dst, &out.pose(0)).unwrap();
        for (j, k) in [(1, 2), (2, 3), (0, 1)] {
            let ds = (v3(ws.positions[k]) - v3(ws.positions[j])).normalize();
            let dt = (v3(wt.positions[k]) - v3(wt.positions[j])).normalize();
            assert!((ds - dt).length() < 1e-12, "bone {j}->{k}");
        }
        assert!((v3(wt.positions[0]) - 2.0 * v3(ws.positions[0])).length() < 1e-12);
    }

    /// pelvis(0) → spine(1), left hip(2) → knee(3), right hip(4) → knee(5)
    fn pelvis(spread: f64, rest_turn: f64) -> Skeleton {
        let r = DQuat::from_rotation_y(rest_turn);
        let o = |v: [f64; 3]| (r * v3(v)).to_array();
        Skeleton::new(
            (0..6).map(|i| format!("j{i}")).collect(),
            vec![None, Some(0), Some(0), Some(2), Some(0), Some(4)],
            vec![
                [0.0, 1.0, 0.0],
                o([0.0, 0.3, 0.0]),
                o([spread, -0.1, 0.0]),
                [0.0, -0.5, 0.0],
                o([-spread, -0.1, 0.0]),
                [0.0, -0.5, 0.0],
            ],
            None,
        )
        .unwrap()
    }

    #[test]
    fn hubs_align_the_spine_and_the_left_right_axis() {
        // the target's hips are wider and its whole rest pose is turned by 90° about the
        // vertical; retargeting the rest pose keeps the spine up and both knees level
        let src = pelvis(0.1, 0.0);
        let dst = pelvis(0.3, std::f64::consts::FRAC_PI_2);
        let clip = Clip::new(
            6,
            src.rest_rotations().to_vec(),
            vec![[0.0, 1.0, 0.0]],
            None,
        )
        .unwrap();
        let pairs: Vec<(usize, usize)> = (0..6).map(|j| (j, j)).collect();
        let out = retarget(&src, &clip, &dst, &pairs, 1.0).unwrap();
        let w = fk(&dst, &out.pose(0)).unwrap();
        let ws = fk(&src, &clip.pose(0)).unwrap();
        let up = (v3(w.positions[1]) - v3(w.positions[0])).normalize();
        assert!((up - DVec3::Y).length() < 1e-12);
        assert!((w.positions[3][1] - w.positions[5][1]).abs() < 1e-12);
        let lr = v3(w.positions[2]) - v3(w.positions[4]);
        let lrs = v3(ws.positions[2]) - v3(ws.positions[4]);
        assert!(lr.normalize().dot(lrs.normalize()) > 1.0 - 1e-12);
    }

    #[test]
    fn bad_maps_are_errors() {
        let s = chain(1.0, false);
        let clip = Clip::new(4, vec![[0.0, 0.0, 0.0, 1.0]; 4], vec![[0.0; 3]], None).unwrap();
        assert!(retarget(&s, &clip, &s, &[], 1.0).is_err());
        assert!(retarget(&s, &clip, &s, &[(0, 9)], 1.0).is_err());
        assert!(retarget(&s, &clip, &s, &[(0, 0), (0, 1)], 1.0).is_err());
        assert!(retarget(&s, &clip, &s, &[(0, 0)], 0.0).is_err());
    }
}
