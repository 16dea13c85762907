//! Small dense kernels of the 3l-dimensional solve: a symmetric eigen-decomposition in
//! ascending order, a mat-vec and an LU solve with partial pivoting.

use super::super::FitError;
use crate::error::Result;
use faer::Mat;

/// Eigen-decomposition of the symmetric `a` (lower triangle read) with the eigenvalues
/// in ascending order and the eigenvectors as the columns of a row-major matrix in
/// that order. `what` names the matrix in the error.
pub(in crate::fit) fn ascending_eigen(a: Mat<f64>, what: &str) -> Result<(Vec<f64>, Vec<f64>)> {
    let m = a.nrows();
    let (lam, u) = crate::dense::self_adjoint_eigen(a.as_ref())
        .map_err(|e| FitError::Factorization(format!("eigen-decomposition of {what}: {e:?}")))?;
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&p, &q| lam[p].total_cmp(&lam[q]));
    let values = order.iter().map(|&k| lam[k]).collect();
    let mut vectors = vec![0.0; m * m];
    for (kk, &k) in order.iter().enumerate() {
        for i in 0..m {
            vectors[i * m + kk] = u[(i, k)];
        }
    }
    Ok((values, vectors))
}

pub(super) fn mat_vec(a: &[f64], m: usize, x: &[f64], y: &mut [f64]) {
    for i in 0..m {
        let row = &a[i * m..(i + 1) * m];
        y[i] = row.iter().zip(x).map(|(p, q)| p * q).sum();
    }
}

/// Dense LU with partial pivoting, row-major `a` (m×m, overwritten), `b` → solution.
pub(super) fn lu_solve_in_place(
    a: &mut [f64],
    m: usize,
    piv: &mut [usize],
    b: &mut [f64],
) -> Result<()> {
    for k in 0..m {
        let mut p = k;
        let mut best = a[k * m + k].abs();
        for i in k + 1..m {
            let v = a[i * m + k].abs();
            if v > best {
                best = v;
                p = i;
            }
        }
        if !(best > 0.0 && best.is_finite()) {
            return Err(FitError::Factorization(format!(
                "landmark-space system is singular at pivot {k}"
            ))
            .into());
        }
        piv[k] = p;
        if p != k {
            for j in 0..m {
                a.swap(k * m + j, p * m + j);
            }
            b.swap(k, p);
        }
        let (top, bottom) = a.split_at_mut((k + 1) * m);
        let rowk = &top[k * m..(k + 1) * m];
        let inv = 1.0 / rowk[k];
        for i in 0..m - k - 1 {
            let rowi = &mut bottom[i * m..(i + 1) * m];
            let lik = rowi[k] * inv;
            rowi[k] = lik;
            if lik != 0.0 {
                for j in k + 1..m {
                    rowi[j] -= lik * rowk[j];
                }
            }
        }
    }
    // forward (unit L), already permuted b
    for i in 0..m {
        let mut s = b[i];
        for j in 0..i {
            s -= a[i * m + j] * b[j];
        }
        b[i] = s;
    }
    for i in (0..m).rev() {
        let mut s = b[i];
        for j in i + 1..m {
            s -= a[i * m + j] * b[j];
        }
        b[i] = s / a[i * m + i];
    }
    Ok(())
}
