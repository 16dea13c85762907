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
            return Err(DeformError::OutOfRange {
                what: "voxel size (m)",
                value: voxel_size_m,
                expected: "positive and finite",
            });
        }
        if origin_m.iter().any(|v| !v.is_finite()) {
            return Err(DeformError::NotFinite {
                what: "volume origin (m)",
                index: None,
                value: origin_m.to_vec(),
            });
        }
        let n = dims[0]
            .checked_mul(dims[1])
            .and_then(|v| v.checked_mul(dims[2]))
            .ok_or(DeformError::OutOfRange {
                what: "volume voxel count",
                value: dims.iter().map(|&d| d as f64).product(),
                expected: "≤ usize::MAX (the dims overflow)",
            })?;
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

    /// Linear indices of the (up to 26) voxels sharing a face, edge or corner with voxel
    /// `index`, inside the grid, in k-, j-, i-major order of the offsets (−1, 0, +1).
    pub fn neighbours26(&self, index: usize) -> impl Iterator<Item = usize> + '_ {
        let [i, j, k] = self.ijk(index);
        let inside = |c: usize, d: i64, n: usize| {
            let x = c as i64 + d;
            (0..n as i64).contains(&x).then_some(x as usize)
        };
        (-1i64..=1).flat_map(move |dk| {
            (-1i64..=1).flat_map(move |dj| {
                (-1i64..=1).filter_map(move |di| {
                    if (di, dj, dk) == (0, 0, 0) {
                        return None;
                    }
                    Some(self.index(
                        inside(i, di, self.dims[0])?,
                        inside(j, dj, self.dims[1])?,
                        inside(k, dk, self.dims[2])?,
                    ))
                })
            })
        })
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

    /// Number of distinct voxel corners of the solid voxels: the node count of
    /// `HexMesh::from_volume`, without building the mesh.
    pub fn solid_corner_count(&self) -> usize {
        let [nx, ny, nz] = self.dims;
        let (cx, cy) = (nx + 1, ny + 1);
        let mut used = vec![false; cx * cy * (nz + 1)];
        for v in 0..self.len() {
            if Self::is_solid_label(self.labels[v]) {
                let [i, j, k] = self.ijk(v);
                for c in 0..8 {
                    let (a, b, d) = (c & 1, (c >> 1) & 1, c >> 2);
                    used[(i + a) + cx * ((j + b) + cy * (k + d))] = true;
                }
            }
        }
        used.iter().filter(|&&u| u).count()
    }

    /// Axis-aligned box of the solid voxels, metres (`None` without solid voxels).
    pub fn solid_bounding_box(&self) -> Option<([f64; 3], [f64; 3])> {
        let mut lo = [usize::MAX; 3];
        let mut hi = [0usize; 3];
        let mut any = false;
        for v in 0..self.len() {
            if Self::is_solid_label(self.labels[v]) {
                let ijk = self.ijk(v);
                for a in 0..3 {
                    lo[a] = lo[a].min(ijk[a]);
                    hi[a] = hi[a].max(ijk[a] + 1);
                }
                any = true;
            }
        }
        let h = self.voxel_size_m;
        any.then(|| {
            (
                std::array::from_fn(|a| self.origin_m[a] + lo[a] as f64 * h),
                std::array::from_fn(|a| self.origin_m[a] + hi[a] as f64 * h),
            )
        })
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
        self.check_labels()
            .map_err(|e| DeformError::within(what, e))
    }

    /// [`Volume::validate`] without the source's name.
    fn check_labels(&self) -> Result<()> {
        let n = self.dims[0] * self.dims[1] * self.dims[2];
        crate::error::check_len(
            "volume: labels (one per voxel of the dims)",
            self.labels.len(),
            n,
        )?;
        if let Some(pos) = self.labels.iter().position(|&l| l > LANDMARK) {
            return Err(DeformError::within(
                format!("voxel {:?}", self.ijk(pos)),
                DeformError::OutOfRange {
                    what: "label",
                    value: self.labels[pos] as f64,
                    expected: "0 = air, 1 = tissue, 2 = landmark",
                },
            ));
        }
        let counts = self.label_counts();
        if counts[1] + counts[2] == 0 {
            return Err(DeformError::TooFew {
                what: "volume: tissue or landmark voxels (the volume is empty)",
                found: 0,
                needed: 1,
            });
        }
        Ok(())
    }
}

/// Gray-value thresholds that turn a CT reconstruction into labels:
/// `gray < tissue_min` → air, `tissue_min ≤ gray < landmark_min` → tissue,
/// `gray ≥ landmark_min` → landmark (the BaSO₄ dots are more radio-opaque than
/// cartilage, thesis 3.1.1).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GrayThresholds {
    /// Lowest gray value counted as tissue.
    pub tissue_min: f64,
    /// Lowest gray value counted as landmark contrast agent.
    pub landmark_min: f64,
}

impl GrayThresholds {
    /// Checks `tissue_min < landmark_min`, both finite.
    pub fn check(&self, what: &str) -> Result<()> {
        if !(self.tissue_min.is_finite() && self.landmark_min.is_finite())
            || self.tissue_min >= self.landmark_min
        {
            return Err(DeformError::within(
                what,
                DeformError::Degenerate {
                    what: "gray thresholds must be finite with tissue_min < landmark_min",
                    measured: vec![
                        ("tissue_min", self.tissue_min),
                        ("landmark_min", self.landmark_min),
                    ],
                },
            ));
        }
        Ok(())
    }

    /// The label of one gray value.
    #[inline]
    pub fn label(&self, gray: f64) -> u8 {
        if gray >= self.landmark_min {
            LANDMARK
        } else if gray >= self.tissue_min {
            TISSUE
        } else {
            AIR
        }
    }
}

impl Volume {
    /// Integer downsampling by `factor` along every axis (the thesis used ×3:
    /// 35.78 µm → 107.34 µm, section 3.1.1).
    ///
    /// Rule, for each coarse voxel (a block of `factor³` fine voxels; a partial block at
    /// the far edge counts only its existing voxels):
    /// 1. **landmark** if *any* fine voxel of the block is landmark — a dot of contrast
    ///    agent is small, and a majority rule would erase it;
    /// 2. otherwise **tissue** if at least half of the block's voxels are solid
    ///    (`2·solid ≥ block size`);
    /// 3. otherwise **air**.
    ///
    /// The origin is unchanged (it is the corner of voxel 0 at both resolutions).
    pub fn downsample(&self, factor: usize) -> Result<Volume> {
        if factor == 0 {
            return Err(DeformError::OutOfRange {
                what: "downsampling factor",
                value: 0.0,
                expected: "≥ 1",
            });
        }
        if factor == 1 {
            return Ok(self.clone());
        }
        let [nx, ny, nz] = self.dims;
        let coarse = [
            nx.div_ceil(factor),
            ny.div_ceil(factor),
            nz.div_ceil(factor),
        ];
        let mut out = Volume::new(coarse, self.voxel_size_m * factor as f64, self.origin_m)?;
        for ck in 0..coarse[2] {
            for cj in 0..coarse[1] {
                for ci in 0..coarse[0] {
                    let (mut total, mut solid, mut landmark) = (0usize, 0usize, false);
                    for k in ck * factor..((ck + 1) * factor).min(nz) {
                        for j in cj * factor..((cj + 1) * factor).min(ny) {
                            for i in ci * factor..((ci + 1) * factor).min(nx) {
                                let l = self.label(i, j, k);
                                total += 1;
                                solid += Volume::is_solid_label(l) as usize;
                                landmark |= l == LANDMARK;
                            }
                        }
                    }
                    let idx = out.index(ci, cj, ck);
                    out.labels[idx] = if landmark {
                        LANDMARK
                    } else if 2 * solid >= total {
                        TISSUE
                    } else {
                        AIR
                    };
                }
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_and_ijk_are_inverse() {
        let v = Volume::new([3, 4, 5], 1e-4, [0.0; 3]).unwrap();
        for idx in 0..v.len() {
            let [i, j, k] = v.ijk(idx);
            assert_eq!(v.index(i, j, k), idx);
        }
        assert_eq!(v.voxel_centre([0, 0, 0]), [0.5e-4; 3]);
    }

    /// The 26-neighbourhood equals the voxels at Chebyshev distance 1, found by brute
    /// force over the whole grid: 7 at a corner, 26 inside.
    #[test]
    fn neighbours26_are_the_voxels_at_chebyshev_distance_one() {
        let v = Volume::new([3, 4, 5], 1e-4, [0.0; 3]).unwrap();
        for idx in 0..v.len() {
            let a = v.ijk(idx);
            let brute: Vec<usize> = (0..v.len())
                .filter(|&w| {
                    let b = v.ijk(w);
                    (0..3).map(|d| a[d].abs_diff(b[d])).max() == Some(1)
                })
                .collect();
            let mut got: Vec<usize> = v.neighbours26(idx).collect();
            got.sort_unstable();
            assert_eq!(got, brute, "voxel {a:?}");
        }
        assert_eq!(v.neighbours26(0).count(), 7);
        assert_eq!(v.neighbours26(v.index(1, 1, 1)).count(), 26);
    }

    #[test]
    fn downsample_rule() {
        // 3×3×3 block: 13 solid of 27 → air; 14 → tissue; one landmark → landmark.
        let mut v = Volume::new([3, 3, 3], 1.0, [0.0; 3]).unwrap();
        for l in v.labels.iter_mut().take(13) {
            *l = TISSUE;
        }
        assert_eq!(v.downsample(3).unwrap().labels, vec![AIR]);
        v.labels[13] = TISSUE;
        assert_eq!(v.downsample(3).unwrap().labels, vec![TISSUE]);
        v.labels.iter_mut().for_each(|l| *l = AIR);
        v.labels[26] = LANDMARK;
        let d = v.downsample(3).unwrap();
        assert_eq!(d.labels, vec![LANDMARK]);
        assert_eq!(d.voxel_size_m, 3.0);
        // Partial blocks: 4 voxels along x with factor 3 → 2 coarse voxels.
        let w = Volume::new([4, 1, 1], 1.0, [0.0; 3]).unwrap();
        assert_eq!(w.downsample(3).unwrap().dims, [2, 1, 1]);
    }

    #[test]
    fn empty_volume_is_rejected() {
        let v = Volume::new([2, 2, 2], 1.0, [0.0; 3]).unwrap();
        let err = v.validate("test.h5").unwrap_err().to_string();
        assert!(err.contains("test.h5") && err.contains("empty"), "{err}");
    }
}
