//! Quadratic forms of mesh matrices in the landmark space: `UᵀMU = gᵀ(ΦᵀMΦ)g`.

use super::super::FitError;
use super::LandmarkSpace;
use crate::elasticity::SymCsc;
use crate::error::Result;
use rayon::prelude::*;

impl LandmarkSpace {
    /// `ΦᵀMΦ` (3l × 3l, row-major) for a symmetric sparse `M` of the mesh's dofs (e.g.
    /// the surface stiffness K_srf): then `UᵀMU = gᵀ(ΦᵀMΦ)g` for every (θ, frame)
    /// ([`quadratic_form`]). Only the dofs that `M` touches enter the product.
    pub fn project(&self, mmat: &SymCsc) -> Result<Vec<f64>> {
        let n = self.phi.nrows();
        if mmat.n != n {
            return Err(FitError::DimensionMismatch {
                what: "matrix to project".into(),
                expected: n,
                got: mmat.n,
            }
            .into());
        }
        let m = 3 * self.l;
        let active: Vec<usize> = (0..n)
            .filter(|&c| mmat.col_ptr[c + 1] > mmat.col_ptr[c])
            .collect();
        // Y = M Φ restricted to active rows/columns; Q = Φ_aᵀ Y_a.
        let q: Vec<Vec<f64>> = (0..m)
            .into_par_iter()
            .map(|j| {
                let pj = self.phi.col_as_slice(j);
                // y = M φ_j on active rows (column c of M == row c by symmetry)
                let y: Vec<f64> = active
                    .iter()
                    .map(|&c| {
                        (mmat.col_ptr[c]..mmat.col_ptr[c + 1])
                            .map(|p| mmat.val[p] * pj[mmat.row_idx[p]])
                            .sum::<f64>()
                    })
                    .collect();
                (0..m)
                    .map(|i| {
                        let pi = self.phi.col_as_slice(i);
                        active.iter().zip(&y).map(|(&c, yc)| pi[c] * yc).sum()
                    })
                    .collect()
            })
            .collect();
        let mut out = vec![0.0; m * m];
        for (j, col) in q.iter().enumerate() {
            for (i, v) in col.iter().enumerate() {
                out[i * m + j] = *v;
            }
        }
        for i in 0..m {
            for j in i + 1..m {
                let v = 0.5 * (out[i * m + j] + out[j * m + i]);
                out[i * m + j] = v;
                out[j * m + i] = v;
            }
        }
        Ok(out)
    }
}

/// `gᵀ Q g` for a row-major m×m `Q` (from [`LandmarkSpace::project`]).
pub fn quadratic_form(q: &[f64], g: &[f64]) -> f64 {
    let m = g.len();
    assert_eq!(q.len(), m * m);
    (0..m)
        .map(|i| g[i] * (0..m).map(|j| q[i * m + j] * g[j]).sum::<f64>())
        .sum()
}
