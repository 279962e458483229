//! Based on: linear-blend skinning (beyond the paper; SPEC §0 lets the control layer
//! use other deformers): `P' = Σ_j w_j (D_j (P − J_j,rest) + J_j)` with
//! `D_j = R_j R_j,rest⁻¹` the rotation of joint `j` from rest.

use rayon::prelude::*;

use super::{check_io, Deformer, SkinWeights};
use crate::error::{Error, Result};
use crate::mapping::SkeletonBinding;
use crate::math::{DMat3, DQuat, DVec3};
use crate::skeleton::{rest_world, Skeleton, WorldPose};

/// Rest joint positions and inverse rest rotations (shared with DQS).
#[derive(Debug, Clone)]
pub(crate) struct RestJoints {
    pub positions: Vec<DVec3>,
    pub inv: Vec<DQuat>,
}

impl RestJoints {
    pub fn new(s: &Skeleton) -> Self {
        let w = rest_world(s);
        RestJoints {
            positions: w.positions.iter().map(|p| DVec3::from_array(*p)).collect(),
            inv: w
                .rotations
                .iter()
                .map(|r| DQuat::from_array(*r).inverse())
                .collect(),
        }
    }

    /// Per joint: `(D_j, t_j)` with `X ↦ D_j X + t_j`.
    pub fn transforms(&self, world: &WorldPose) -> Vec<(DQuat, DVec3)> {
        (0..self.inv.len())
            .map(|j| {
                let d = (DQuat::from_array(world.rotations[j]) * self.inv[j]).normalize();
                let t = DVec3::from_array(world.positions[j]) - d * self.positions[j];
                (d, t)
            })
            .collect()
    }
}

pub(crate) fn check_weights(n: usize, s: &Skeleton, w: &SkinWeights) -> Result<()> {
    if w.len() != n || w.n_joints() != s.len() {
        return Err(Error::Shape {
            what: "skin weights".into(),
            expected: format!(
                "{} vertices (the mesh's) over {} joints (the skeleton's)",
                n,
                s.len()
            ),
            got: format!("{} vertices over {} joints", w.len(), w.n_joints()),
        });
    }
    Ok(())
}

/// Linear-blend skinning of a control model.
#[derive(Debug, Clone)]
pub struct LinearBlendSkinning {
    skin: Skin,
}

/// What LBS and DQS share: the skeleton, the control model's rest positions, the
/// weights and the rest joints.
#[derive(Debug, Clone)]
pub(crate) struct Skin {
    pub skeleton: Skeleton,
    pub rest: Vec<[f32; 3]>,
    pub weights: SkinWeights,
    pub joints: RestJoints,
}

impl Skin {
    /// Validated: `rest` #V×3, `weights` #V rows over the skeleton's joints.
    pub fn new(rest: &[[f32; 3]], skeleton: &Skeleton, weights: SkinWeights) -> Result<Self> {
        check_weights(rest.len(), skeleton, &weights)?;
        Ok(Skin {
            skeleton: skeleton.clone(),
            rest: rest.to_vec(),
            weights,
            joints: RestJoints::new(skeleton),
        })
    }

    /// With automatic weights from a point-to-line binding.
    pub fn from_binding(binding: &SkeletonBinding) -> Self {
        Self::new(
            binding.rest_positions(),
            binding.skeleton(),
            SkinWeights::from_binding(binding),
        )
        .expect("the binding's weights match its mesh and skeleton")
    }
}

impl LinearBlendSkinning {
    /// `rest`: the control model's rest positions (#V×3); `weights`: #V rows over the
    /// skeleton's joints.
    pub fn new(rest: &[[f32; 3]], skeleton: &Skeleton, weights: SkinWeights) -> Result<Self> {
        Ok(LinearBlendSkinning {
            skin: Skin::new(rest, skeleton, weights)?,
        })
    }

    /// With automatic weights from a point-to-line binding
    /// ([`SkinWeights::from_binding`]).
    pub fn from_binding(binding: &SkeletonBinding) -> Self {
        LinearBlendSkinning {
            skin: Skin::from_binding(binding),
        }
    }

    /// The weights.
    pub fn weights(&self) -> &SkinWeights {
        &self.skin.weights
    }
}

impl Deformer for LinearBlendSkinning {
    fn skeleton(&self) -> &Skeleton {
        &self.skin.skeleton
    }

    fn rest_positions(&self) -> &[[f32; 3]] {
        &self.skin.rest
    }

    fn deform_world_into(&self, world: &WorldPose, out: &mut [[f32; 3]]) -> Result<()> {
        check_io(&self.skin.skeleton, world, self.skin.rest.len(), out)?;
        let rj = &self.skin.joints;
        let m: Vec<(DMat3, DVec3)> = rj
            .transforms(world)
            .into_iter()
            .map(|(d, t)| (DMat3::from_quat(d), t))
            .collect();
        const CHUNK: usize = 512;
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, o) in chunk.iter_mut().enumerate() {
                    let v = c * CHUNK + k;
                    let p = crate::math::dv(self.skin.rest[v]);
                    let (js, ws) = self.skin.weights.of(v);
                    let mut acc = DVec3::ZERO;
                    for (&j, &w) in js.iter().zip(ws) {
                        let (r, t) = &m[j as usize];
                        acc += w * (*r * p + *t);
                    }
                    *o = [acc.x as f32, acc.y as f32, acc.z as f32];
                }
            });
        Ok(())
    }
}
