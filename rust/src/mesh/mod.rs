//! Triangle meshes: [`TriMesh`] (struct of arrays, validated once at construction),
//! vertex and face normals (SPEC §1, eq. 1), and topology queries.

mod edge_graph;
mod fill_holes;
mod holes;
mod normals;
mod surface_distance;
mod topology;
mod trimesh;

pub use edge_graph::EdgeGraph;
pub use fill_holes::{fill_holes, FillOptions, HoleReport, HoleStatus, Projection};
pub use holes::{small_hole_fills, MAX_HOLE_EDGES};
pub use normals::{face_normals, vertex_normals, vertex_normals_into, NormalReport};
pub use surface_distance::surface_distances;
pub use topology::{face_components, Topology, VertexFaces};
pub use trimesh::{Attribute, TriMesh, TriMeshParts};
