//! Reference solver of the penalty fit: one sparse Cholesky of
//! `K + Θ HᵀSH` and the solve `U = (K + ΘHᵀSH)⁻¹ Θ HᵀS D` (thesis eq. 3.27).
//!
//! For one-element rows `HᵀSH` couples only the 8 nodes of each landmark element, which
//! `K` already couples, so the sum keeps `K`'s pattern ([`add_hts_h`]); a footprint of
//! several elements couples all its nodes, and [`upper_with_hts_h`] widens the pattern.

use super::cholesky::SparseCholesky;
use super::{check_displacements, check_theta, theta_scale};
use crate::elasticity::SymCsc;
use crate::error::Result;
use crate::landmark_selection::{LandmarkSelection, Weights};
use faer::Par;

/// `a += α HᵀSH` in place. Needs `HᵀSH` inside `a`'s pattern, as for one-element rows
/// on a stiffness matrix of the same mesh; footprints spanning several elements need
/// [`upper_with_hts_h`], which widens the pattern.
pub fn add_hts_h(a: &mut SymCsc, h: &LandmarkSelection, s: &Weights, alpha: f64) {
    for_each_hts_h(h, s, alpha, |rw, col, v| {
        let pos = a
            .position(rw, col)
            .expect("HᵀSH outside the pattern: a multi-element footprint needs upper_with_hts_h");
        a.val[pos] += v;
    });
}

/// Calls `f(row, col, value)` for every term of `α HᵀSH`, landmark by landmark:
/// `(HᵀSH)[3q+j, 3p+i] = Σ_r w_q w_p S_r[j][i]` (terms of one entry come from several
/// landmarks and node pairs and are to be summed, in this order).
fn for_each_hts_h(
    h: &LandmarkSelection,
    s: &Weights,
    alpha: f64,
    mut f: impl FnMut(usize, usize, f64),
) {
    for (r, row) in h.rows.iter().enumerate() {
        let blk = s.block(r);
        for &(p, wp) in row {
            for &(q, wq) in row {
                for i in 0..3 {
                    for j in 0..3 {
                        f(3 * q + j, 3 * p + i, alpha * wq * wp * blk[j][i]);
                    }
                }
            }
        }
    }
}

/// The upper triangle of `k + α HᵀSH` as CSC arrays (no full copy of `k`). Entries of
/// `HᵀSH` outside `k`'s pattern (footprints of several elements couple all their
/// nodes) are merged in, columns kept sorted.
pub fn upper_with_hts_h(
    k: &SymCsc,
    h: &LandmarkSelection,
    s: &Weights,
    alpha: f64,
) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
    let (cp, ri, mut va) = k.upper_triangle();
    // (column, row, value) of the entries K does not have.
    let mut extra: Vec<(usize, usize, f64)> = Vec::new();
    for_each_hts_h(h, s, alpha, |rw, col, v| {
        if rw > col {
            return;
        }
        let (a, b) = (cp[col], cp[col + 1]);
        match ri[a..b].binary_search(&rw) {
            Ok(pos) => va[a + pos] += v,
            Err(_) => extra.push((col, rw, v)),
        }
    });
    if extra.is_empty() {
        return (cp, ri, va);
    }
    // Stable sort: duplicates are summed in the order they were generated.
    extra.sort_by_key(|&(c, r, _)| (c, r));
    let n = cp.len() - 1;
    let mut out_cp = Vec::with_capacity(n + 1);
    let mut out_ri = Vec::with_capacity(ri.len() + extra.len());
    let mut out_va = Vec::with_capacity(ri.len() + extra.len());
    out_cp.push(0);
    let mut e = 0;
    for col in 0..n {
        let (mut a, b) = (cp[col], cp[col + 1]);
        loop {
            let next_k = (a < b).then(|| ri[a]);
            let next_e = (e < extra.len() && extra[e].0 == col).then(|| extra[e].1);
            // The extra rows are never K's rows, so the two never tie.
            let take_extra = match (next_k, next_e) {
                (None, None) => break,
                (Some(rk), Some(re)) => re < rk,
                (None, Some(_)) => true,
                (Some(_), None) => false,
            };
            if take_extra {
                let re = extra[e].1;
                let mut v = 0.0;
                while e < extra.len() && extra[e].0 == col && extra[e].1 == re {
                    v += extra[e].2;
                    e += 1;
                }
                out_ri.push(re);
                out_va.push(v);
            } else {
                out_ri.push(ri[a]);
                out_va.push(va[a]);
                a += 1;
            }
        }
        out_cp.push(out_ri.len());
    }
    (out_cp, out_ri, out_va)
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
