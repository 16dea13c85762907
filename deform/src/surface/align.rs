//! Principal-axis alignment of the ear (thesis A.3.1, `autorotmodel.m`).
//!
//! With the centroid `c` and the eigenvectors `e₁, e₂, e₃` of the covariance of the
//! points (ascending eigenvalues), the aligned coordinates are `x' = Eᵀ(x − c)`,
//! `E = [e₁ e₂ e₃]`: the longest axis becomes z (bottom → top), the middle one y
//! (left–right), the shortest x (back → front, the ear faces +x). The signs follow
//! the thesis's rules, evaluated on `x'` with the raw eigenvectors:
//!
//! 1. the centre of mass is towards the base, so the ear reaches farther above it:
//!    if `|min z'| > |max z'|`, `e₃ ← −e₃`;
//! 2. a horizontal section through the centre of mass (`|z'| < slab`, default 1 mm)
//!    reaches farther to the front: if `|min x'| > |max x'|` there, `e₁ ← −e₁`;
//! 3. `e₂ = e₃ × e₁`, so that the frame is right-handed.

use crate::error::{DeformError, Result};
use nalgebra::{Matrix3, Vector3};

/// Parameters of [`align_principal`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AlignParams {
    /// Half thickness of the horizontal section of rule 2, metres (default 1 mm, the
    /// thesis's `0.001`).
    pub slab_half_m: f64,
}

impl Default for AlignParams {
    fn default() -> Self {
        AlignParams { slab_half_m: 1e-3 }
    }
}

/// `x' = R (x − c)`: the rows of `R` are the ear axes (front, left–right, up).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Alignment {
    /// Proper rotation; rows `e₁, e₂, e₃`.
    pub rotation: Matrix3<f64>,
    /// Centre of mass of the points, metres.
    pub centroid: Vector3<f64>,
}

impl Alignment {
    /// Aligned coordinates of a point.
    pub fn apply(&self, x: [f64; 3]) -> [f64; 3] {
        (self.rotation * (Vector3::from(x) - self.centroid)).into()
    }
}

/// The A.3.1 alignment of a point set (mesh nodes or surface vertices).
pub fn align_principal(points: &[[f64; 3]], params: &AlignParams) -> Result<Alignment> {
    let (c, vals, e) = crate::registration::pca_frame(points)?;
    if !(vals[0] < vals[1] && vals[1] < vals[2]) {
        return Err(DeformError::Degenerate {
            what: "principal alignment: covariance eigenvalues are not distinct, the axes are \
                   undetermined",
            measured: vec![
                ("λ1 (m²)", vals[0]),
                ("λ2 (m²)", vals[1]),
                ("λ3 (m²)", vals[2]),
            ],
        });
    }
    let col = |k: usize| e.column(k).into_owned();
    let (mut e1, mut e3) = (col(0), col(2));
    let e2 = col(1);
    let local: Vec<[f64; 3]> = points
        .iter()
        .map(|p| {
            let d = Vector3::from(*p) - c;
            [e1.dot(&d), e2.dot(&d), e3.dot(&d)]
        })
        .collect();
    let (zmin, zmax) = local
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p[2]), b.max(p[2]))
        });
    if zmin.abs() > zmax.abs() {
        e3 = -e3;
    }
    let (xmin, xmax) = local
        .iter()
        .filter(|p| p[2].abs() < params.slab_half_m)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p[0]), b.max(p[0]))
        });
    if !xmin.is_finite() {
        return Err(DeformError::NoSolution {
            what: "principal alignment: no point within the slab around the centre-of-mass \
                   height",
            searched: vec![("slab half-width (m)", params.slab_half_m)],
        });
    }
    if xmin.abs() > xmax.abs() {
        e1 = -e1;
    }
    let e2 = e3.cross(&e1);
    Ok(Alignment {
        rotation: Matrix3::from_rows(&[e1.transpose(), e2.transpose(), e3.transpose()]),
        centroid: c,
    })
}
