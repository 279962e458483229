//! Spatial indices over meshes ("BVH" is reserved for the motion-capture format).

pub mod aabb_tree;

pub use aabb_tree::{AabbTree, ClosestHit, RayHit};
