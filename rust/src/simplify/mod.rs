//! Mesh optimisation (SPEC §3 step 5): quadric-error decimation to a face count or
//! an error bound, keeping open boundaries, manifoldness and UVs.

pub mod quadric;

pub use quadric::{decimate, decimate_with, Boundary, DecimateReport, Stop};
