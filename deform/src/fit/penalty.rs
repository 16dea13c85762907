//! Reference solver of the penalty fit: one sparse Cholesky of
//! `K + Θ HᵀSH` and the solve `U = (K + ΘHᵀSH)⁻¹ Θ HᵀS D` (thesis eq. 3.27).
//!
//! `HᵀSH` couples only the 8 nodes of each landmark element, which `K` already couples,
//! so the sum keeps `K`'s pattern ([`add_hts_h`]).

use super::cholesky::SparseCholesky;
use super::{check_displacements, check_theta, theta_scale};
use crate::elasticity::SymCsc;
use crate::error::Result;
use crate::landmark_selection::{LandmarkSelection, Weights};
use faer::Par;

/// `a += α HᵀSH` in place (pattern of a stiffness matrix of the same mesh).
pub fn add_hts_h(a: &mut SymCsc, h: &LandmarkSelection, s: &Weights, alpha: f64) {
    for (r, nodes) in h.nodes.iter().enumerate() {
        let blk = s.block(r);
        for &p in nodes {
            for &q in nodes {
                for i in 0..3 {
                    for j in 0..3 {
                        let pos = a
                            .position(3 * q + j, 3 * p + i)
                            .expect("landmark element nodes are coupled in K");
                        // (HᵀSH)[3q+j, 3p+i] = Σ_r (1/8)(1/8) S_r[j][i]
                        a.val[pos] += alpha * blk[j][i] / 64.0;
                    }
                }
            }
        }
    }
}

/// The upper triangle of `k + α HᵀSH` as CSC arrays (no full copy of `k`).
pub fn upper_with_hts_h(
    k: &SymCsc,
    h: &LandmarkSelection,
    s: &Weights,
    alpha: f64,
) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
    let (cp, ri, mut va) = k.upper_triangle();
    for (r, nodes) in h.nodes.iter().enumerate() {
        let blk = s.block(r);
        for &p in nodes {
            for &q in nodes {
                for i in 0..3 {
                    for j in 0..3 {
                        let (row, col) = (3 * q + j, 3 * p + i);
                        if row > col {
                            continue;
                        }
                        let (a, b) = (cp[col], cp[col + 1]);
                        let pos = a + ri[a..b]
                            .binary_search(&row)
                            .expect("landmark element nodes are coupled in K");
                        va[pos] += alpha * blk[j][i] / 64.0;
                    }
                }
            }
        }
    }
    (cp, ri, va)
}

/// Solves eq. 3.27 directly: `U` (length 3n) for scaled weight θ
/// (`Θ = θ · trace(K)/(n·l)`, eq. 3.26), displacements `d` (3l) and weights `s`.
/// `order`: dof elimination order (e.g. [`super::ordering::nested_dissection_dofs`]) or
/// `None` for AMD.
pub fn solve_full(
    k: &SymCsc,
    h: &LandmarkSelection,
    s: &Weights,
    d: &[f64],
    theta: f64,
    order: Option<&[usize]>,
    par: Par,
) -> Result<Vec<f64>> {
    check_theta(theta)?;
    check_displacements(d, h.len())?;
    s.check(h.len())?;
    let big_theta = theta * theta_scale(k, h.len());
    let chol = SparseCholesky::from_upper(k.n, upper_with_hts_h(k, h, s, big_theta), order, par)?;
    let mut sd = vec![0.0; d.len()];
    s.apply(d, &mut sd);
    for v in &mut sd {
        *v *= big_theta;
    }
    let mut u = vec![0.0; k.n];
    h.apply_transpose_add(&sd, &mut u);
    chol.solve_vec(&mut u, par);
    Ok(u)
}
