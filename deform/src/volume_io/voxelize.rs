//! Voxelisation (in progress).
use super::triangles::TriangleMesh;
use crate::error::{DeformError, Result};
use crate::volume::Volume;
/// Voxelises a closed surface.
pub fn voxelize(_m: &TriangleMesh, _h: f64) -> Result<Volume> {
    Err(DeformError::Invalid("voxeliser not available yet".into()))
}
