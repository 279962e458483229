//! Geometric kernels on single primitives and structured point sets.

pub mod range_grid;
