//! Native file readers: OBJ only (meshes are big; every other format is Python's).
