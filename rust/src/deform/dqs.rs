//! Based on: dual-quaternion skinning (Kavan et al. 2007; beyond the paper): blend the
//! joints' unit dual quaternions `q̂_j = q_j + ε ½ t_j q_j` with the vertex weights,
//! each sign-aligned with the vertex's heaviest joint, normalise, and apply
//! `P' = q P q* + t`.

use rayon::prelude::*;

use super::lbs::Skin;
use super::{check_io, Deformer, SkinWeights};
use crate::error::Result;
use crate::mapping::SkeletonBinding;
use crate::math::{DQuat, DVec3};
use crate::skeleton::{Skeleton, WorldPose};

/// Dual-quaternion skinning of a control model.
#[derive(Debug, Clone)]
pub struct DualQuaternionSkinning {
    skin: Skin,
}

impl DualQuaternionSkinning {
    /// `rest`: the control model's rest positions (#V×3); `weights`: #V rows over the
    /// skeleton's joints.
    pub fn new(rest: &[[f32; 3]], skeleton: &Skeleton, weights: SkinWeights) -> Result<Self> {
        Ok(DualQuaternionSkinning {
            skin: Skin::new(rest, skeleton, weights)?,
        })
    }

    /// With automatic weights from a point-to-line binding
    /// ([`SkinWeights::from_binding`]).
    pub fn from_binding(binding: &SkeletonBinding) -> Self {
        DualQuaternionSkinning {
            skin: Skin::from_binding(binding),
        }
    }

    /// The weights.
    pub fn weights(&self) -> &SkinWeights {
        &self.skin.weights
    }
}

impl Deformer for DualQuaternionSkinning {
    fn skeleton(&self) -> &Skeleton {
        &self.skin.skeleton
    }

    fn rest_positions(&self) -> &[[f32; 3]] {
        &self.skin.rest
    }

    fn deform_world_into(&self, world: &WorldPose, out: &mut [[f32; 3]]) -> Result<()> {
        check_io(&self.skin.skeleton, world, self.skin.rest.len(), out)?;
        let rj = &self.skin.joints;
        // (real, dual) parts as [x, y, z, w] vectors
        let dq: Vec<([f64; 4], [f64; 4])> = rj
            .transforms(world)
            .into_iter()
            .map(|(r, t)| {
                let d = DQuat::from_xyzw(t.x, t.y, t.z, 0.0) * r * 0.5;
                (r.to_array(), d.to_array())
            })
            .collect();
        const CHUNK: usize = 512;
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, o) in chunk.iter_mut().enumerate() {
                    let v = c * CHUNK + k;
                    let p = crate::math::dv(self.skin.rest[v]);
                    let (js, ws) = self.skin.weights.of(v);
                    // pivot: the heaviest influence
                    let mut piv = 0;
                    for i in 1..ws.len() {
                        if ws[i] > ws[piv] {
                            piv = i;
                        }
                    }
                    let q0 = dq[js[piv] as usize].0;
                    let mut br = [0.0; 4];
                    let mut bd = [0.0; 4];
                    for (&j, &w) in js.iter().zip(ws) {
                        let (r, d) = &dq[j as usize];
                        let dot = r[0] * q0[0] + r[1] * q0[1] + r[2] * q0[2] + r[3] * q0[3];
                        let w = if dot < 0.0 { -w } else { w };
                        for i in 0..4 {
                            br[i] += w * r[i];
                            bd[i] += w * d[i];
                        }
                    }
                    let mut n =
                        (br[0] * br[0] + br[1] * br[1] + br[2] * br[2] + br[3] * br[3]).sqrt();
                    if n < 1e-12 {
                        // weights cancel exactly: fall back to the heaviest joint
                        (br, bd) = dq[js[piv] as usize];
                        n = 1.0;
                    }
                    let r = DQuat::from_array(br.map(|x| x / n));
                    let d = DQuat::from_array(bd.map(|x| x / n));
                    let t = d * r.conjugate() * 2.0;
                    let q = r * p + DVec3::new(t.x, t.y, t.z);
                    *o = [q.x as f32, q.y as f32, q.z as f32];
                }
            });
        Ok(())
    }
}
