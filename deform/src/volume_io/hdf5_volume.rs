//! HDF5 volumes.
//!
//! Layout: dataset `/volume`, shape `[nz, ny, nx]` (x fastest in memory, as
//! [`Volume`] stores it), type uint8 or uint16, attributes on the dataset:
//! - `voxel_size_m` (f64 scalar, or 3 equal values): voxel edge, metres;
//! - `origin_m` (3 × f64): corner of voxel (0,0,0), metres (default 0);
//! - optional `tissue_threshold`, `landmark_threshold` (f64): present → the values are
//!   gray levels and are labelled by [`GrayThresholds`]; absent → the values must
//!   be labels 0/1/2 (uint16 data always needs thresholds).
//!
//! The writer stores labels as uint8 with gzip compression (level 4, chunked by slab).

use crate::error::{DeformError, Result};
use crate::limits::MemoryBudget;
use crate::volume::{GrayThresholds, Volume};
use hdf5::types::{IntSize, TypeDescriptor};
use std::path::Path;

read_with_default_budget!(
    "Reads `/volume` from an HDF5 file. `thresholds` overrides those stored in the file. \
     The dataset's shape is checked against the default [`MemoryBudget`] before reading."
);

fn h5err(path: &Path, field: &str, e: hdf5::Error) -> DeformError {
    DeformError::library(path, field, "the HDF5 library refused it", e)
}

/// [`read`] with an explicit memory budget: the raw values and the labels of the shape
/// `/volume` declares must fit in it, or nothing is read.
pub fn read_with_budget(
    path: &Path,
    thresholds: Option<GrayThresholds>,
    budget: MemoryBudget,
) -> Result<Volume> {
    crate::limits::regular_file_len(path)?;
    let file = crate::hdf5_file::open(path).map_err(|e| h5err(path, "file", e))?;
    read_open(&file, path, thresholds, budget)
}

/// [`read_with_budget`] from a file already open (`path` names it in errors).
pub(crate) fn read_open(
    file: &hdf5::File,
    path: &Path,
    thresholds: Option<GrayThresholds>,
    budget: MemoryBudget,
) -> Result<Volume> {
    let ds = file.dataset("volume").map_err(|_| {
        DeformError::bad_file(
            path,
            "/volume",
            "dataset not found (expected a 3-D uint8/uint16 dataset)",
        )
    })?;
    let shape = ds.shape();
    if shape.len() != 3 {
        return Err(DeformError::bad_file(
            path,
            "/volume",
            format!("expected 3 dimensions [nz, ny, nx], got shape {shape:?}"),
        ));
    }
    let dims = [shape[2], shape[1], shape[0]];
    if dims.contains(&0) {
        return Err(DeformError::bad_file(
            path,
            "/volume",
            format!("shape {shape:?} has an empty dimension"),
        ));
    }
    let attr_f64s = |name: &str| -> Result<Option<Vec<f64>>> {
        if !ds
            .attr_names()
            .map_err(|e| h5err(path, name, e))?
            .iter()
            .any(|n| n == name)
        {
            return Ok(None);
        }
        let a = ds.attr(name).map_err(|e| h5err(path, name, e))?;
        let v: Vec<f64> = a.read_raw().map_err(|e| h5err(path, name, e))?;
        Ok(Some(v))
    };
    let voxel = attr_f64s("voxel_size_m")?.ok_or_else(|| {
        DeformError::bad_file(
            path,
            "/volume@voxel_size_m",
            "attribute missing (voxel edge in metres)",
        )
    })?;
    let h = match voxel.as_slice() {
        [h] => *h,
        [a, b, c] if a == b && b == c => *a,
        other => {
            return Err(DeformError::bad_file(
                path,
                "/volume@voxel_size_m",
                format!(
                    "expected one value or three equal values (isotropic voxels), got {other:?}"
                ),
            ))
        }
    };
    crate::limits::check_voxel_size(path, "/volume@voxel_size_m", h)?;
    let origin = match attr_f64s("origin_m")? {
        None => [0.0; 3],
        Some(v) if v.len() == 3 && v.iter().all(|x| x.is_finite()) => [v[0], v[1], v[2]],
        Some(v) => {
            return Err(DeformError::bad_file(
                path,
                "/volume@origin_m",
                format!("expected 3 finite numbers, got {v:?}"),
            ))
        }
    };
    let stored = match (
        attr_f64s("tissue_threshold")?,
        attr_f64s("landmark_threshold")?,
    ) {
        (Some(t), Some(l)) if t.len() == 1 && l.len() == 1 => Some(GrayThresholds {
            tissue_min: t[0],
            landmark_min: l[0],
        }),
        (None, None) => None,
        _ => {
            return Err(DeformError::bad_file(
                path,
                "/volume@tissue_threshold, landmark_threshold",
                "give both thresholds (scalars) or neither",
            ))
        }
    };
    let thresholds = thresholds.or(stored);
    let dtype = ds
        .dtype()
        .and_then(|t| t.to_descriptor())
        .map_err(|e| h5err(path, "/volume", e))?;
    // Raw values (1 or 2 bytes) plus one label byte per voxel, before any allocation.
    let width = match dtype {
        TypeDescriptor::Unsigned(IntSize::U2) => 2,
        _ => 1,
    };
    budget.check(
        path,
        "/volume",
        &format!(
            "shape {shape:?} ({} voxels)",
            crate::limits::product(&shape)
        ),
        crate::limits::product(&shape),
        width + 1,
    )?;
    let labels = match dtype {
        TypeDescriptor::Unsigned(IntSize::U1) => {
            let v: Vec<u8> = ds.read_raw().map_err(|e| h5err(path, "/volume", e))?;
            super::labels_from_values(path, "/volume", &v, thresholds)?
        }
        TypeDescriptor::Unsigned(IntSize::U2) => {
            if thresholds.is_none() {
                return Err(DeformError::bad_file(
                    path,
                    "/volume@tissue_threshold",
                    "uint16 gray values need attributes tissue_threshold and landmark_threshold (or --thresholds)",
                ));
            }
            let v: Vec<u16> = ds.read_raw().map_err(|e| h5err(path, "/volume", e))?;
            super::labels_from_values(path, "/volume", &v, thresholds)?
        }
        other => {
            return Err(DeformError::bad_file(
                path,
                "/volume",
                format!("expected uint8 or uint16 values, got {other:?}"),
            ));
        }
    };
    let mut volume = Volume::new(dims, h, origin)?;
    volume.labels = labels;
    volume.validate(&path.display().to_string())?;
    Ok(volume)
}

/// Writes `volume` as `/volume` (uint8 labels) with its attributes. Plain write to
/// `path`: callers that need atomicity write to a temporary path and rename.
pub fn write(path: &Path, volume: &Volume) -> Result<()> {
    let err = |e: hdf5::Error| h5err(path, "write", e);
    let file = crate::hdf5_file::create(path).map_err(err)?;
    let [nx, ny, nz] = volume.dims;
    crate::error::check_len(
        "HDF5 volume writer: labels (one per voxel of the dims)",
        volume.labels.len(),
        nx * ny * nz,
    )?;
    let view = ndarray::ArrayView3::from_shape((nz, ny, nx), &volume.labels)
        .expect("the label count matches the dims");
    let ds = file
        .new_dataset_builder()
        .chunk((1.max(nz.min(16)), ny.max(1), nx.max(1)))
        .deflate(4)
        .with_data(view)
        .create("volume")
        .map_err(err)?;
    ds.new_attr::<f64>()
        .create("voxel_size_m")
        .map_err(err)?
        .write_scalar(&volume.voxel_size_m)
        .map_err(err)?;
    ds.new_attr::<f64>()
        .shape(3)
        .create("origin_m")
        .map_err(err)?
        .write_raw(&volume.origin_m)
        .map_err(err)?;
    Ok(())
}
