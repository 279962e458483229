//! Deformers: the high-res mesh follows its control mesh through a surface binding
//! (SPEC §2.3, eq. 11).

pub mod surface;

pub use surface::{Bind, DeformScratch, SurfaceBinding};
