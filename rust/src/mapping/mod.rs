//! Mappings between layers: control model → skeleton (point-to-line, SPEC §6).

pub mod point_to_line;

pub use point_to_line::{BindReport, Constraint, Pair, SkeletonBinding, Term};
