//! The hand-held laser-stripe sensor (SPEC §4): stripes in the sensor frame with a
//! tracker pose each, stitched into patches, and a simulator that produces them.
//! The wire protocol and the serial link are Python (`layeranim_rs.sensor`).

pub mod rng;
pub mod simulate;
pub mod stripes;

pub use simulate::{simulate, SimParams, SimScan};
pub use stripes::{stitch, world_points, StitchParams, StripePatch, Stripes};
