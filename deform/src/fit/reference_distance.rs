//! Distance of the fitted displacement `U(θ) = Φg(θ)` to a reference field `u` (ground
//! truth on the phantom) for every θ of a sweep without forming U:
//!
//! ```text
//! ‖Φg − u‖² = gᵀ(ΦᵀΦ)g − 2 gᵀ(Φᵀu) + ‖u‖²
//! ```
//!
//! The 3l × 3l Gram matrix ΦᵀΦ is formed once per landmark space ([`PhiGram`]) and the
//! 3l-vector Φᵀu once per reference; each θ then costs O(l²). The RMS is over nodes (the distance per node is
//! the Euclidean norm of its 3-vector). Cancellation: the three terms are of size
//! ‖u‖², so the squared distance is accurate to ~1e-15‖u‖² — far below any distance
//! worth reporting; a negative round-off value is clamped to zero.

use super::landmark_space::{quadratic_form, LandmarkSpace};
use super::FitError;
use crate::error::Result;
use rayon::prelude::*;
use std::sync::Arc;

/// The Gram matrix ΦᵀΦ (3l × 3l, row-major) of a landmark space: the part of
/// [`ReferenceDistance`] that does not depend on the reference, formed once per
/// landmark space (3n·(3l)²/2 flops) and shared by every reference (cheap to clone).
#[derive(Clone, Debug)]
pub struct PhiGram(Arc<Vec<f64>>);

impl PhiGram {
    pub fn new(ls: &LandmarkSpace) -> Self {
        let phi = ls.phi();
        let m = phi.ncols();
        let columns: Vec<Vec<f64>> = (0..m)
            .into_par_iter()
            .map(|j| {
                let pj = phi.col_as_slice(j);
                (0..=j).map(|i| dot(phi.col_as_slice(i), pj)).collect()
            })
            .collect();
        let mut gram = vec![0.0; m * m];
        for (j, col) in columns.iter().enumerate() {
            for (i, v) in col.iter().enumerate() {
                gram[i * m + j] = *v;
                gram[j * m + i] = *v;
            }
        }
        PhiGram(Arc::new(gram))
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Precomputed Gram terms for one landmark space and one reference field.
#[derive(Clone, Debug)]
pub struct ReferenceDistance {
    gram: PhiGram,
    projection: Vec<f64>,
    norm2: f64,
    nodes: usize,
}

impl ReferenceDistance {
    /// `u_ref`: reference displacement, 3n (dof `3p + d`), metres.
    pub fn new(ls: &LandmarkSpace, u_ref: &[f64]) -> Result<Self> {
        Self::with_gram(ls, PhiGram::new(ls), u_ref)
    }

    /// As [`ReferenceDistance::new`] with the Gram matrix of `ls` already formed.
    pub fn with_gram(ls: &LandmarkSpace, gram: PhiGram, u_ref: &[f64]) -> Result<Self> {
        let phi = ls.phi();
        let (n, m) = (phi.nrows(), phi.ncols());
        if u_ref.len() != n || gram.0.len() != m * m {
            return Err(FitError::DimensionMismatch {
                what: "reference displacement / Gram matrix".into(),
                expected: n,
                got: u_ref.len(),
            }
            .into());
        }
        let projection = (0..m)
            .into_par_iter()
            .map(|j| dot(phi.col_as_slice(j), u_ref))
            .collect();
        Ok(Self {
            gram,
            projection,
            norm2: dot(u_ref, u_ref),
            nodes: n / 3,
        })
    }

    /// RMS over nodes of `|Φg − u|`, metres.
    pub fn rms(&self, g: &[f64]) -> f64 {
        let cross: f64 = g.iter().zip(&self.projection).map(|(a, b)| a * b).sum();
        let d2 = quadratic_form(&self.gram.0, g) - 2.0 * cross + self.norm2;
        (d2.max(0.0) / self.nodes as f64).sqrt()
    }
}
