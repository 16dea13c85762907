//! Labelled voxel volumes (the CT model of the ear).
//!
//! A [`Volume`] is a regular grid of `dims = [nx, ny, nz]` cubic voxels of edge
//! `voxel_size_m`, whose voxel `(i, j, k)` occupies
//! `origin_m + voxel_size_m · [i, i+1] × [j, j+1] × [k, k+1]` (the origin is the
//! *corner* of voxel (0, 0, 0), not its centre). Labels are stored with `i` fastest:
//! `index = i + nx·(j + ny·k)`. In files (HDF5, NRRD) the same memory order is used,
//! so an HDF5 dataset has shape `[nz, ny, nx]`.
//!
//! Only isotropic voxels are supported: the elastic model uses one cube element for
//! every voxel (DESIGN.md, "Elasticity").

use crate::error::{DeformError, Result};

/// Voxel label: air (outside the ear).
pub const AIR: u8 = 0;
/// Voxel label: tissue (cartilage and skin).
pub const TISSUE: u8 = 1;
/// Voxel label: landmark contrast agent (the BaSO₄ dots of thesis 3.1.1); it is
/// tissue for the elastic model.
pub const LANDMARK: u8 = 2;

/// A labelled voxel volume.
#[derive(Clone, Debug, PartialEq)]
pub struct Volume {
    /// Number of voxels along x, y, z.
    pub dims: [usize; 3],
    /// Voxel edge length, metres.
    pub voxel_size_m: f64,
    /// Position of the outer corner of voxel (0, 0, 0), metres.
    pub origin_m: [f64; 3],
    /// One label per voxel ([`AIR`], [`TISSUE`], [`LANDMARK`]), `i` fastest.
    pub labels: Vec<u8>,
}

impl Volume {
    /// A volume of air.
    pub fn new(dims: [usize; 3], voxel_size_m: f64, origin_m: [f64; 3]) -> Result<Self> {
        if !(voxel_size_m.is_finite() && voxel_size_m > 0.0) {
            return Err(DeformError::Invalid(format!(
                "voxel size must be a positive finite number of metres, got {voxel_size_m}"
            )));
        }
        if origin_m.iter().any(|v| !v.is_finite()) {
            return Err(DeformError::Invalid(format!(
                "volume origin must be finite, got {origin_m:?}"
            )));
        }
        let n = dims[0]
            .checked_mul(dims[1])
            .and_then(|v| v.checked_mul(dims[2]))
            .ok_or_else(|| DeformError::Invalid(format!("volume dims {dims:?} overflow")))?;
        Ok(Volume {
            dims,
            voxel_size_m,
            origin_m,
            labels: vec![AIR; n],
        })
    }

    /// Total number of voxels.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// True when the grid has no voxels at all.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// Linear index of voxel `(i, j, k)`.
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// Voxel `(i, j, k)` of a linear index.
    #[inline]
    pub fn ijk(&self, index: usize) -> [usize; 3] {
        let nx = self.dims[0];
        let ny = self.dims[1];
        [index % nx, (index / nx) % ny, index / (nx * ny)]
    }

    /// Label of voxel `(i, j, k)`.
    #[inline]
    pub fn label(&self, i: usize, j: usize, k: usize) -> u8 {
        self.labels[self.index(i, j, k)]
    }

    /// Centre of voxel `(i, j, k)`, metres.
    #[inline]
    pub fn voxel_centre(&self, ijk: [usize; 3]) -> [f64; 3] {
        let h = self.voxel_size_m;
        [
            self.origin_m[0] + (ijk[0] as f64 + 0.5) * h,
            self.origin_m[1] + (ijk[1] as f64 + 0.5) * h,
            self.origin_m[2] + (ijk[2] as f64 + 0.5) * h,
        ]
    }

    /// Whether a label counts as solid (tissue or landmark) for the elastic model.
    #[inline]
    pub fn is_solid_label(label: u8) -> bool {
        label == TISSUE || label == LANDMARK
    }

    /// Number of voxels carrying each label: `[air, tissue, landmark]`.
    pub fn label_counts(&self) -> [usize; 3] {
        let mut counts = [0usize; 3];
        for &l in &self.labels {
            if (l as usize) < 3 {
                counts[l as usize] += 1;
            }
        }
        counts
    }

    /// Checks that the volume can be used as an ear model: labels are known and at
    /// least one voxel is tissue. `what` names the source (a file) in the message.
    pub fn validate(&self, what: &str) -> Result<()> {
        let n = self.dims[0] * self.dims[1] * self.dims[2];
        if self.labels.len() != n {
            return Err(DeformError::Invalid(format!(
                "{what}: {} labels for dims {:?} (expected {n})",
                self.labels.len(),
                self.dims
            )));
        }
        if let Some(pos) = self.labels.iter().position(|&l| l > LANDMARK) {
            return Err(DeformError::Invalid(format!(
                "{what}: voxel {:?} has label {} (expected 0 = air, 1 = tissue, 2 = landmark)",
                self.ijk(pos),
                self.labels[pos]
            )));
        }
        let counts = self.label_counts();
        if counts[1] + counts[2] == 0 {
            return Err(DeformError::Invalid(format!(
                "{what}: the volume is empty (no tissue or landmark voxels among {n})"
            )));
        }
        Ok(())
    }
}
