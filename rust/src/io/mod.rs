//! Native file readers and writers: OBJ, and the number parsing of ASCII PLY bodies
//! (meshes are big; every other format, and the PLY structure, is Python's).

pub mod numbers;
pub mod obj;

pub use numbers::{parse_numbers, BadToken, Numbers};
pub use obj::{load_obj, obj_dumps, parse_obj, ObjLoad};
