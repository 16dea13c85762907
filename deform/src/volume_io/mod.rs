//! Reading and writing CT volumes.
//!
//! | format | reader | notes |
//! | --- | --- | --- |
//! | HDF5 | [`hdf5_volume::read`], writer [`hdf5_volume::write`] | `/volume` uint8 labels, or uint8/uint16 gray values with thresholds |
//! | slice folder | [`slices::read`] | PNG/TIFF/BMP, 8 or 16 bit, JSON sidecar `volume.json` |
//! | NRRD | [`nrrd::read`] | raw or gzip, inline data |
//! | DICOM series | [`dicom::read`] | a folder of `.dcm` slices (or one file); HU thresholds from the caller or `volume.json` |
//! | STL / PLY / OBJ | [`triangles::read_mesh`] + [`voxelize::voxelize`] | closed surfaces, winding-number voxelisation |
//!
//! [`read_any`] picks the reader from the path. Every reader validates what it returns
//! (labels known, volume non-empty) and names the file and field on error.

/// Defines a reader module's `read(path, thresholds)`: its `read_with_budget` with the
/// default [`MemoryBudget`](crate::limits::MemoryBudget), documented by `$doc`.
macro_rules! read_with_default_budget {
    ($doc:literal) => {
        #[doc = $doc]
        pub fn read(path: &Path, thresholds: Option<GrayThresholds>) -> Result<Volume> {
            read_with_budget(path, thresholds, MemoryBudget::default())
        }
    };
}

pub mod dicom;
mod dicom_lengths;
pub mod hdf5_volume;
pub mod nrrd;
pub mod slices;
pub mod triangles;
pub mod voxelize;

use crate::error::{DeformError, Result};
use crate::volume::{GrayThresholds, Volume};
use std::path::Path;

/// Options for readers that need more than the file holds.
#[derive(Clone, Debug, Default)]
pub struct ReadOptions {
    /// Gray thresholds overriding (or supplying) those in the file (Hounsfield units
    /// for a DICOM series).
    pub thresholds: Option<GrayThresholds>,
    /// Voxel size for surface meshes (STL/PLY), metres.
    pub voxel_size_m: Option<f64>,
    /// Unit of STL/PLY coordinates in metres (1e-3 for millimetres, the default).
    pub mesh_unit_m: Option<f64>,
}

/// Reads a volume, choosing the reader from the path: a folder of DICOM files →
/// DICOM series; another folder → slice stack; `.dcm` → one DICOM slice;
/// `.h5`/`.hdf5` → HDF5; `.nrrd` → NRRD; `.stl`/`.ply`/`.obj` → voxelised surface.
pub fn read_any(path: &Path, options: &ReadOptions) -> Result<Volume> {
    if path.is_dir() {
        if dicom::is_dicom_folder(path) {
            return dicom::read(path, options.thresholds);
        }
        return slices::read(path, options.thresholds);
    }
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "h5" | "hdf5" | "hdf" => hdf5_volume::read(path, options.thresholds),
        "nrrd" => nrrd::read(path, options.thresholds),
        "dcm" | "dicom" => dicom::read(path, options.thresholds),
        "stl" | "ply" | "obj" => {
            let h = options.voxel_size_m.ok_or_else(|| {
                DeformError::bad_file(
                    path,
                    "voxel size",
                    "a surface mesh needs a voxel size (e.g. --voxel-mm 0.1)",
                )
            })?;
            let mesh = triangles::read_mesh(path, options.mesh_unit_m.unwrap_or(1e-3))?;
            voxelize::voxelize(&mesh, h).map_err(|e| match e {
                DeformError::Io { .. } | DeformError::BadFile { .. } => e,
                other => DeformError::within(format!("{}: field `surface`", path.display()), other),
            })
        }
        _ => Err(DeformError::bad_file(
            path,
            "extension",
            "expected a slice folder, a DICOM folder, .dcm, .h5/.hdf5, .nrrd, .stl, .ply or .obj",
        )),
    }
}

/// Turns gray values into labels, or checks label values, and validates the result.
pub(crate) fn labels_from_values<T: Copy + Into<f64>>(
    path: &Path,
    field: &str,
    values: &[T],
    thresholds: Option<GrayThresholds>,
) -> Result<Vec<u8>> {
    match thresholds {
        Some(t) => {
            t.check(&path.display().to_string())?;
            Ok(values.iter().map(|&v| t.label(v.into())).collect())
        }
        None => {
            let mut out = Vec::with_capacity(values.len());
            for (i, &v) in values.iter().enumerate() {
                let f: f64 = v.into();
                if !(f == 0.0 || f == 1.0 || f == 2.0) {
                    return Err(DeformError::bad_file(
                        path,
                        field,
                        format!(
                            "value {f} at element {i} is not a label (0 air, 1 tissue, 2 landmark); \
                             for gray values give thresholds (tissue_threshold, landmark_threshold)"
                        ),
                    ));
                }
                out.push(f as u8);
            }
            Ok(out)
        }
    }
}
