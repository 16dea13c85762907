//! Slice-stack volumes (in progress).
use crate::error::{DeformError, Result};
use crate::volume::{GrayThresholds, Volume};
use std::path::Path;
/// Reads a slice folder.
pub fn read(path: &Path, _t: Option<GrayThresholds>) -> Result<Volume> {
    Err(DeformError::bad_file(path, "format", "slice reader not available yet"))
}
