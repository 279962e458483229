//! Scalar and vector aliases: the only file that names `glam`.
//!
//! Storage is `[f32; 3]` (struct of arrays, numpy-compatible); arithmetic converts to
//! these types. Solvers use the `f64` variants.

pub use glam::{DMat3, DQuat, DVec2, DVec3, Mat3, Quat, Vec2, Vec3, Vec3A};

/// Affine transform in f64 (rotation/scale + translation).
pub type DAffine3 = glam::DAffine3;

/// Convert a stored position to f64 arithmetic.
#[inline(always)]
pub fn dv(p: [f32; 3]) -> DVec3 {
    DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

/// Convert a stored position to f32 arithmetic (SIMD-aligned).
#[inline(always)]
pub fn v3a(p: [f32; 3]) -> Vec3A {
    Vec3A::new(p[0], p[1], p[2])
}

/// Back to storage.
#[inline(always)]
pub fn to_f32(v: DVec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// Back to storage.
#[inline(always)]
pub fn a_to_f32(v: Vec3A) -> [f32; 3] {
    [v.x, v.y, v.z]
}
