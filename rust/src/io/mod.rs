//! Native file readers and writers: OBJ only (meshes are big; every other format is
//! Python's).

pub mod obj;

pub use obj::{load_obj, obj_dumps, parse_obj, ObjLoad};
