//! Triangle surfaces (in progress).
use crate::error::{DeformError, Result};
use std::path::Path;
/// A triangle surface.
pub struct TriangleMesh {
    /// Vertices, metres.
    pub vertices: Vec<[f64; 3]>,
    /// Triangles.
    pub triangles: Vec<[usize; 3]>,
}
/// Reads STL/PLY.
pub fn read_mesh(path: &Path, _unit: f64) -> Result<TriangleMesh> {
    Err(DeformError::bad_file(path, "format", "mesh reader not available yet"))
}
