//! `acoustics`: frequency-domain Helmholtz FEM beampatterns of sound-hard scatterers
//! (DESIGN.md, "Acoustics"). Takes plain arrays; does not depend on `deform`.
//!
//! Pipeline: [`grid`] (structured grid, PML, rigid faces) → [`voxelize`] (tissue cells;
//! or [`cutcell`]: cut cells against a closed surface, second order, with its own solve) →
//! [`source`] (right-hand side) → [`stencil`] (Q1 assembly; [`stencil_classes`] its compressed storage) → [`helmholtz`] (Krylov +
//! [`multigrid`] complex-shifted-Laplacian preconditioner, or direct LU) → [`farfield`]
//! (volume Kirchhoff–Helmholtz integral) → [`beampattern`].
//! Time convention e^{−iωt} throughout (see [`grid`]).

// `!(x > 0.0)` is deliberate: it also rejects NaN. Index loops mirror the formulas.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

pub mod beampattern;
pub mod cases;
pub mod cutcell;
mod direct;
pub mod error;
pub mod farfield;
pub mod gain_map;
pub mod grid;
pub mod helmholtz;
pub mod krylov;
pub mod multigrid;
pub mod sofa;
pub mod solution;
pub mod source;
pub mod stencil;
pub mod stencil_classes;
pub mod voxelize;

pub use beampattern::Beampattern;
pub use error::{AcousticsError, Result};
