//! Mappings between the layers: the point-to-surface mapping of a high-res mesh onto
//! its control mesh through the normal volumes (SPEC §2.2) and its fig. 9 diagnostic;
//! the point-to-line mapping of the control model onto the skeleton (SPEC §6).

pub mod diagnostic;
pub mod point_to_line;
pub mod point_to_surface;
mod seam_blend;
pub mod seams;

pub use diagnostic::{face_colours, triangle_colour};
pub use point_to_line::{BindReport, Constraint, Pair, SkeletonBinding, Term};
pub use point_to_surface::{map_points, ControlSurface, MapOptions, MappingReport, SurfacePoint};
pub use seams::SeamReport;
