//! Linear elasticity on hex8 meshes (thesis 3.2.1, eq. 3.1–3.16; appendix A.2.1).
//!
//! The deformation energy of the ear is `E = ½ UᵀKU` (eq. 3.16) with `K` assembled from
//! trilinear hex8 elements ([`element`]) integrated with 27-point Gauss
//! ([`quadrature`]). The material is isotropic, given by Young's modulus `E` and
//! Poisson's ratio `ν` (defaults 1 and 0.3: only the *ratio* between deformation energy
//! and penalty matters for the fit, so `E` sets the scale of θ, see [`crate::fit`]).
//! Lamé parameters:
//!
//! ```text
//! λ = E ν / ((1 + ν)(1 − 2ν)),   μ = G = E / (2(1 + ν))
//! ```
//!
//! [`assembly`] scatters element matrices into a symmetric sparse matrix
//! ([`assembly::SymCsc`]) in an order fixed by the mesh numbering, so the result is
//! bit-identical whatever the number of rayon threads.

// Index loops mirror the component formulas (a, b nodes; i, j axes) of the equations.
#![allow(clippy::needless_range_loop)]

pub mod assembly;
pub mod element;
pub mod quadrature;

pub use assembly::{assemble_stiffness, assemble_stiffness_general, SymCsc};
pub use element::{cube_stiffness, hex8_stiffness, ElementMatrix};

use crate::error::{DeformError, Result};

/// Young's modulus and Poisson's ratio (`E` in pascals when physical; the fit uses
/// the dimensionless default `E = 1`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// Young's modulus E (> 0).
    pub youngs_modulus: f64,
    /// Poisson's ratio ν (−1 < ν < 0.5).
    pub poisson_ratio: f64,
}

impl Default for Material {
    /// E = 1, ν = 0.3 (DESIGN.md, "Elasticity").
    fn default() -> Self {
        Material {
            youngs_modulus: 1.0,
            poisson_ratio: 0.3,
        }
    }
}

impl Material {
    /// Checks the admissible range and converts to Lamé parameters.
    pub fn lame(&self) -> Result<Lame> {
        let (e, nu) = (self.youngs_modulus, self.poisson_ratio);
        if !(e.is_finite() && e > 0.0) {
            return Err(DeformError::OutOfRange {
                what: "Young's modulus E",
                value: e,
                expected: "positive and finite",
            });
        }
        if !(nu > -1.0 && nu < 0.5) {
            return Err(DeformError::OutOfRange {
                what: "Poisson's ratio ν",
                value: nu,
                expected: "in (−1, 0.5)",
            });
        }
        Ok(Lame {
            lambda: e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)),
            mu: e / (2.0 * (1.0 + nu)),
        })
    }
}

/// Lamé parameters λ and μ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lame {
    /// First Lamé parameter λ.
    pub lambda: f64,
    /// Shear modulus μ.
    pub mu: f64,
}

impl TryFrom<Material> for Lame {
    type Error = DeformError;
    fn try_from(m: Material) -> Result<Lame> {
        m.lame()
    }
}
