//! # layeranim — layered animation of captured data
//!
//! The Rust core of the `layeranim` package, after W. Sun, A. Hilton, R. Smith and
//! J. Illingworth, "Layered animation of captured data", The Visual Computer (2001).
//! `SPEC.md` (shared with the project) states the mathematics; the section and
//! equation a module implements is named at the top of its file.
//!
//! The crate owns meshes and all heavy geometry. It does not know Python: the binding
//! layer lives in [`py`] behind the default `python` feature, and
//! `cargo test --no-default-features` builds and tests the core alone.
//!
//! Conventions: meshes are struct-of-arrays (`Vec<[f32; 3]>` positions, `Vec<[u32; 3]>`
//! counter-clockwise faces), solvers compute in `f64`, parallel work is split over
//! outputs and combined in a fixed order so that any thread count gives the same bytes.

pub mod deform;
pub mod error;
pub mod fusion;
pub mod geometry;
pub mod io;
pub mod mapping;
pub mod math;
pub mod mesh;
pub mod render;
pub mod sensor;
pub mod simplify;
pub mod skeleton;
pub mod spatial;

#[cfg(feature = "python")]
mod py;

pub use error::{Error, Result};
pub use mesh::TriMesh;
