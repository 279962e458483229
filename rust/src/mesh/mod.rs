//! Triangle meshes: [`TriMesh`] (struct of arrays, validated once at construction),
//! vertex and face normals (SPEC §1, eq. 1), and topology queries.

mod normals;
mod topology;
mod trimesh;

pub use normals::{face_normals, vertex_normals, vertex_normals_into, NormalReport};
pub use topology::{Topology, VertexFaces};
pub use trimesh::{Attribute, TriMesh, TriMeshParts};
