//! Geometric kernels on single primitives and structured point sets.

pub mod closest_point;
pub mod implicit;
pub mod normal_volume;
pub mod range_grid;
pub mod ray_triangle;
pub mod sphere_fit;
pub mod triangulate;
pub mod winding;
