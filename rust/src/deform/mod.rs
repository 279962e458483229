//! Deformers. The high-res mesh follows its control mesh through a surface binding
//! ([`surface`], SPEC §2.3, eq. 11). Deformers of the control model (SPEC §7): the joint-plane deformer of the paper
//! (with twist and a seamless thinning correction), and linear-blend and
//! dual-quaternion skinning beside it. All share the [`Deformer`] interface, so a
//! layered model can be driven by any of them.
//!
//! ```
//! use layeranim::deform::{Deformer, LinearBlendSkinning, SkinWeights};
//! use layeranim::mapping::SkeletonBinding;
//! use layeranim::skeleton::{Pose, Skeleton};
//! use layeranim::TriMesh;
//! // a closed octahedron around a one-segment skeleton along +y
//! let mesh = TriMesh::new(
//!     vec![[0.0, -0.5, 0.0], [0.0, 1.5, 0.0], [0.5, 0.5, 0.0], [0.0, 0.5, 0.5],
//!          [-0.5, 0.5, 0.0], [0.0, 0.5, -0.5]],
//!     vec![[1, 2, 5], [1, 5, 4], [1, 4, 3], [1, 3, 2],
//!          [0, 5, 2], [0, 4, 5], [0, 3, 4], [0, 2, 3]],
//! ).unwrap();
//! let s = Skeleton::new(vec!["a".into(), "b".into()], vec![None, Some(0)],
//!                       vec![[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]], None).unwrap();
//! let binding = SkeletonBinding::bind(&mesh, &s, &[]).unwrap();
//! let lbs = LinearBlendSkinning::new(mesh.vertices(), &s, SkinWeights::from_binding(&binding)).unwrap();
//! for d in [&binding as &dyn Deformer, &lbs] {
//!     let out = d.deform(&Pose::rest(&s)).unwrap();       // #V×3, exact at rest
//!     assert!((out[1][1] - 1.5).abs() < 1e-6);
//! }
//! ```

mod dqs;
mod joint_plane;
mod lbs;
pub mod surface;
mod weights;

#[cfg(test)]
pub(crate) mod testkit;

pub use dqs::DualQuaternionSkinning;
pub use joint_plane::MAX_PLANE_STRETCH;
pub use lbs::LinearBlendSkinning;
pub use surface::{Bind, DeformScratch, SurfaceBinding};
pub use weights::{SkinWeights, WeightsReport};

use crate::error::{Error, Result};
use crate::skeleton::{fk, Pose, Skeleton, WorldPose};

/// The interface every control-model deformer implements.
pub trait Deformer: Sync {
    /// The skeleton the deformer is bound to.
    fn skeleton(&self) -> &Skeleton;

    /// Rest positions of the control vertices, #V×3.
    fn rest_positions(&self) -> &[[f32; 3]];

    /// Deform for the world transforms of a pose (from [`crate::skeleton::fk`]) into
    /// `out` (#V×3). Errors when the world pose or `out` has the wrong length.
    fn deform_world_into(&self, world: &WorldPose, out: &mut [[f32; 3]]) -> Result<()>;

    /// Number of control vertices #V.
    fn n_vertices(&self) -> usize {
        self.rest_positions().len()
    }

    /// FK of `pose`, then [`Deformer::deform_world_into`] — the per-frame path (no
    /// allocation of vertex data).
    fn deform_into(&self, pose: &Pose, out: &mut [[f32; 3]]) -> Result<()> {
        let world = fk(self.skeleton(), pose)?;
        self.deform_world_into(&world, out)
    }

    /// Deformed positions for `pose`, #V×3.
    fn deform(&self, pose: &Pose) -> Result<Vec<[f32; 3]>> {
        let mut out = vec![[0.0; 3]; self.n_vertices()];
        self.deform_into(pose, &mut out)?;
        Ok(out)
    }
}

/// Check the shapes of a world pose and an output buffer.
pub(crate) fn check_io(
    skeleton: &Skeleton,
    world: &WorldPose,
    n: usize,
    out: &[[f32; 3]],
) -> Result<()> {
    let nj = skeleton.len();
    if world.positions.len() != nj || world.rotations.len() != nj {
        return Err(Error::Shape {
            what: "world pose".into(),
            expected: format!("{nj} joints (the skeleton's)"),
            got: format!(
                "{} positions, {} rotations",
                world.positions.len(),
                world.rotations.len()
            ),
        });
    }
    if out.len() != n {
        return Err(Error::Shape {
            what: "out".into(),
            expected: format!("{n} rows × 3 (one per control vertex)"),
            got: format!("{} rows", out.len()),
        });
    }
    Ok(())
}
