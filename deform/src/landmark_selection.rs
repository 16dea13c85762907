//! The landmark selection matrix `H` (thesis eq. 3.17) and the penalty weights `S`
//! (eq. 3.24, 3.51).
//!
//! A landmark is represented by the *element* (voxel) that contains it; its model
//! displacement is the displacement of that element's centre, which for a trilinear
//! hex8 is the mean of the 8 nodal displacements. So `H` is `3l × 3n` with, in row
//! `3r + d` (landmark `r`, axis `d`), the value `1/8` in the columns `3·node + d` of the
//! 8 nodes of landmark element `r` (eq. 3.17). `H` is never stored as a matrix: it is
//! applied by gather ([`LandmarkSelection::apply`]) and scatter
//! ([`LandmarkSelection::apply_transpose_add`]).
//!
//! **Footprints** ([`LandmarkSelection::from_element_sets`]): a landmark may instead be
//! the *mean* displacement of the centres of a set of elements, e.g. all voxels of its
//! dot of contrast agent. Then row r holds `1/(8·N_r)` per node-and-element incidence
//! (a node shared by several of the N_r elements counts that many times). Why: a point
//! value is not a bounded functional on H¹ in 2-D or 3-D, so as the voxels shrink, a
//! one-element H loads an ever smaller patch, and matching it costs ever less strain
//! energy (the capacity of a point is zero): the fit can follow a landmark by a local
//! dimple instead of moving the ear. Averaging over the dot keeps the loaded patch at
//! the dot's physical size at every resolution, and it is what the camera sees: the
//! dot's centre. The weights of a row sum to 1, so a rigid motion is reproduced at the
//! row's weighted node centroid ([`LandmarkSelection::centres`]).
//!
//! Weights: `S = I` (eq. 3.24), or block-diagonal with the inverse 3×3 covariance
//! `Σ_r⁻¹` of each stereo-triangulated landmark (eq. 3.51).
//!
//! Degenerate input is rejected here, before any solve: fewer than 3 landmarks,
//! landmark element centres on one line (then `K + cHᵀH` keeps the rotation about that
//! line as a null vector), landmarks outside the mesh, non-finite positions.

// Index loops mirror the component formulas (a, b nodes; i, j axes) of the equations.
#![allow(clippy::needless_range_loop)]

use crate::error::{DeformError, Result};
use crate::fit::FitError;
use crate::mesh::HexMesh;
use crate::volume::Volume;

/// Landmarks as mesh elements: the rows of `H`.
#[derive(Clone, Debug, PartialEq)]
pub struct LandmarkSelection {
    /// First element of each landmark's footprint (for one-element rows, the element
    /// carrying the landmark; for a dot, its lowest-numbered voxel's element).
    pub elements: Vec<usize>,
    /// Row r of `H` per axis: (node, weight) pairs, nodes increasing, weights summing
    /// to 1 (1/8 on the 8 nodes of one element).
    pub rows: Vec<Vec<(usize, f64)>>,
    /// Weighted node centroid of each row, metres (the element centre for one
    /// element): where a rigid motion is evaluated.
    pub centres: Vec<[f64; 3]>,
    /// Number of mesh nodes `n` (H has `3n` columns).
    pub node_count: usize,
}

impl LandmarkSelection {
    /// Landmarks given directly as element indices of `mesh` (eq. 3.17).
    pub fn from_elements(mesh: &HexMesh, elements: &[usize]) -> Result<Self> {
        let sets: Vec<Vec<usize>> = elements.iter().map(|&e| vec![e]).collect();
        Self::from_element_sets(mesh, &sets)
    }

    /// Landmarks as footprints (module doc): row r is the mean displacement of the
    /// centres of the elements `sets[r]` (non-empty; its first element is the carrying
    /// one reported in [`LandmarkSelection::elements`]).
    pub fn from_element_sets(mesh: &HexMesh, sets: &[Vec<usize>]) -> Result<Self> {
        let mut rows = Vec::with_capacity(sets.len());
        let mut centres = Vec::with_capacity(sets.len());
        for (r, set) in sets.iter().enumerate() {
            if set.is_empty() {
                return Err(DeformError::within(
                    format!("landmark {r}"),
                    DeformError::Empty {
                        what: "its footprint has no elements",
                    },
                ));
            }
            if let Some(&e) = set.iter().find(|&&e| e >= mesh.element_count()) {
                return Err(FitError::LandmarkOutsideMesh {
                    landmark: r,
                    position: [f64::NAN; 3],
                    detail: format!("element index {e} ≥ {}", mesh.element_count()),
                }
                .into());
            }
            let w = 1.0 / (8 * set.len()) as f64;
            let mut row: Vec<(usize, f64)> = set
                .iter()
                .flat_map(|&e| mesh.elements[e].map(|p| (p, w)))
                .collect();
            row.sort_unstable_by_key(|&(p, _)| p);
            row.dedup_by(|b, a| {
                let same = a.0 == b.0;
                if same {
                    a.1 += b.1;
                }
                same
            });
            let mut c = [0.0; 3];
            for &(p, w) in &row {
                for d in 0..3 {
                    c[d] += w * mesh.nodes[p][d];
                }
            }
            rows.push(row);
            centres.push(c);
        }
        let sel = LandmarkSelection {
            elements: sets.iter().map(|s| s[0]).collect(),
            rows,
            centres,
            node_count: mesh.node_count(),
        };
        sel.check_geometry()?;
        Ok(sel)
    }

    /// Landmarks given as positions (metres): each is assigned the solid voxel of
    /// `volume` that contains it (the voxel mesh `mesh` must come from `volume` by
    /// [`HexMesh::from_volume`]). A point in air or outside the grid is an error.
    pub fn from_points(mesh: &HexMesh, volume: &Volume, points: &[[f64; 3]]) -> Result<Self> {
        if mesh.element_voxel.len() != mesh.element_count() {
            return Err(DeformError::Unsupported {
                what: "landmark selection from points needs a voxel mesh (element_voxel)",
            });
        }
        let h = volume.voxel_size_m;
        let mut elements = Vec::with_capacity(points.len());
        for (r, p) in points.iter().enumerate() {
            if p.iter().any(|v| !v.is_finite()) {
                return Err(FitError::NonFinite {
                    what: "landmark position".into(),
                    index: r,
                }
                .into());
            }
            let mut ijk = [0usize; 3];
            for d in 0..3 {
                let t = ((p[d] - volume.origin_m[d]) / h).floor();
                if t < 0.0 || t >= volume.dims[d] as f64 {
                    return Err(FitError::LandmarkOutsideMesh {
                        landmark: r,
                        position: *p,
                        detail: "outside the volume grid".into(),
                    }
                    .into());
                }
                ijk[d] = t as usize;
            }
            let v = volume.index(ijk[0], ijk[1], ijk[2]);
            match mesh.element_voxel.binary_search(&v) {
                Ok(e) => elements.push(e),
                Err(_) => {
                    return Err(FitError::LandmarkOutsideMesh {
                        landmark: r,
                        position: *p,
                        detail: format!("voxel {ijk:?} is air"),
                    }
                    .into())
                }
            }
        }
        Self::from_elements(mesh, &elements)
    }

    fn check_geometry(&self) -> Result<()> {
        check_landmark_geometry(&self.centres)
    }

    /// Number of landmarks `l`.
    pub fn len(&self) -> usize {
        self.elements.len()
    }

    /// Always false for a constructed selection (at least 3 landmarks).
    pub fn is_empty(&self) -> bool {
        self.elements.is_empty()
    }

    /// `out = H u` (`u`: 3n, `out`: 3l).
    pub fn apply(&self, u: &[f64], out: &mut [f64]) {
        assert_eq!(u.len(), 3 * self.node_count);
        assert_eq!(out.len(), 3 * self.len());
        for (r, row) in self.rows.iter().enumerate() {
            for d in 0..3 {
                out[3 * r + d] = row.iter().map(|&(p, w)| w * u[3 * p + d]).sum();
            }
        }
    }

    /// `out += Hᵀ y` (`y`: 3l, `out`: 3n).
    pub fn apply_transpose_add(&self, y: &[f64], out: &mut [f64]) {
        assert_eq!(y.len(), 3 * self.len());
        assert_eq!(out.len(), 3 * self.node_count);
        for (r, row) in self.rows.iter().enumerate() {
            for &(p, w) in row {
                for d in 0..3 {
                    out[3 * p + d] += w * y[3 * r + d];
                }
            }
        }
    }
}

/// The penalty weights `S` of eq. 3.24 / 3.51.
#[derive(Clone, Debug, PartialEq)]
pub enum Weights {
    /// `S = I`.
    Identity,
    /// `S = diag(S_1, …, S_l)`, each `S_r` a symmetric positive definite 3×3 block (the
    /// inverse covariance `Σ_r⁻¹` of landmark `r`, eq. 3.51), row-major.
    Blocks(Vec<[[f64; 3]; 3]>),
}

impl Weights {
    /// `S_r = Σ_r⁻¹` from the covariances `Σ_r` (each symmetric positive definite).
    pub fn from_covariances(cov: &[[[f64; 3]; 3]]) -> Result<Self> {
        let mut blocks = Vec::with_capacity(cov.len());
        for (r, c) in cov.iter().enumerate() {
            check_spd(c, r, "covariance")?;
            blocks.push(inverse3(c));
        }
        Ok(Weights::Blocks(blocks))
    }

    /// Inverse covariances given directly (each checked symmetric positive definite).
    pub fn from_inverse_covariances(blocks: &[[[f64; 3]; 3]]) -> Result<Self> {
        for (r, b) in blocks.iter().enumerate() {
            check_spd(b, r, "inverse covariance")?;
        }
        Ok(Weights::Blocks(blocks.to_vec()))
    }

    /// Checks that the weights fit `l` landmarks.
    pub fn check(&self, l: usize) -> Result<()> {
        match self {
            Weights::Identity => Ok(()),
            Weights::Blocks(b) if b.len() == l => Ok(()),
            Weights::Blocks(b) => Err(FitError::DimensionMismatch {
                what: "weight blocks".into(),
                expected: l,
                got: b.len(),
            }
            .into()),
        }
    }

    /// `out = S y` (`y`, `out`: 3l).
    pub fn apply(&self, y: &[f64], out: &mut [f64]) {
        match self {
            Weights::Identity => out.copy_from_slice(y),
            Weights::Blocks(b) => {
                for (r, s) in b.iter().enumerate() {
                    for i in 0..3 {
                        out[3 * r + i] =
                            s[i][0] * y[3 * r] + s[i][1] * y[3 * r + 1] + s[i][2] * y[3 * r + 2];
                    }
                }
            }
        }
    }

    /// Block `r` of `S` (identity for [`Weights::Identity`]).
    pub fn block(&self, r: usize) -> [[f64; 3]; 3] {
        match self {
            Weights::Identity => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            Weights::Blocks(b) => b[r],
        }
    }
}

/// At least 3 landmark positions, not all on one line (else `K + cHᵀH` keeps the
/// rotation about that line as a null vector).
pub fn check_landmark_geometry(c: &[[f64; 3]]) -> Result<()> {
    let l = c.len();
    if l < 3 {
        return Err(FitError::TooFewLandmarks { count: l }.into());
    }
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let norm2 = |a: [f64; 3]| a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
    let far = (1..l)
        .max_by(|&i, &j| norm2(sub(c[i], c[0])).total_cmp(&norm2(sub(c[j], c[0]))))
        .expect("l ≥ 3");
    let axis = sub(c[far], c[0]);
    let len2 = norm2(axis);
    let mut best = 0.0f64;
    for p in c {
        let v = sub(*p, c[0]);
        let cr = [
            v[1] * axis[2] - v[2] * axis[1],
            v[2] * axis[0] - v[0] * axis[2],
            v[0] * axis[1] - v[1] * axis[0],
        ];
        // distance of p from the line, relative to the line's length
        if len2 > 0.0 {
            best = best.max(norm2(cr).sqrt() / len2);
        }
    }
    if best.is_nan() || best <= 1e-9 {
        return Err(FitError::CollinearLandmarks {
            count: l,
            relative_spread: best,
        }
        .into());
    }
    Ok(())
}

fn check_spd(m: &[[f64; 3]; 3], r: usize, what: &str) -> Result<()> {
    let scale = m.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
    let sym = (0..3).all(|i| (0..3).all(|j| (m[i][j] - m[j][i]).abs() <= 1e-12 * scale));
    // Sylvester's criterion: leading principal minors positive.
    let d1 = m[0][0];
    let d2 = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    let d3 = det3(m);
    if !(m.iter().flatten().all(|v| v.is_finite()) && sym && d1 > 0.0 && d2 > 0.0 && d3 > 0.0) {
        return Err(FitError::BadWeights {
            landmark: r,
            detail: format!("{what} {m:?} is not symmetric positive definite"),
        }
        .into());
    }
    Ok(())
}

pub(crate) fn det3(m: &[[f64; 3]; 3]) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

/// Inverse of a 3×3 matrix by cofactors (caller checked it is SPD).
pub fn inverse3(m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let d = det3(m);
    let c = |i: usize, j: usize| {
        let (r0, r1) = ((i + 1) % 3, (i + 2) % 3);
        let (c0, c1) = ((j + 1) % 3, (j + 2) % 3);
        m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0]
    };
    let mut inv = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            inv[j][i] = c(i, j) / d;
        }
    }
    inv
}
