//! NRRD volumes (in progress).
use crate::error::{DeformError, Result};
use crate::volume::{GrayThresholds, Volume};
use std::path::Path;
/// Reads an NRRD volume.
pub fn read(path: &Path, _t: Option<GrayThresholds>) -> Result<Volume> {
    Err(DeformError::bad_file(path, "format", "NRRD reader not available yet"))
}
