//! Spatial indices over meshes.
