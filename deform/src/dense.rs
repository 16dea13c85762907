//! Dense factorisations on faer's sequential kernels.
//!
//! faer's high-level constructors (`Mat::partial_piv_lu`, `self_adjoint_eigen`, `llt`,
//! `singular_values`) run with faer's *global* parallelism, `Par::rayon(0)` unless set:
//! as many threads as the current rayon pool, and faer's parallel kernels split inner
//! sums into that many parts, so the last bits of a result depend on the thread count.
//! The fit's dense matrices are small (3l × 3l, l ≲ a few hundred landmarks), so these
//! wrappers call the same factorisations with `Par::Seq`: the same bits for any thread
//! count (DESIGN.md, determinism), at no measurable cost.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltError;
use faer::linalg::evd::{self, ComputeEigenvectors, EvdError};
use faer::linalg::lu::partial_pivoting::{factor as lu_factor, solve as lu_solve_imp};
use faer::linalg::svd::{self, ComputeSvdVectors, SvdError};
use faer::{Mat, MatRef, Par};

/// `X = A⁻¹ B` by LU with partial pivoting (A square). A singular `A` gives non-finite
/// entries, as faer's `PartialPivLu::solve` does.
pub fn lu_solve(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    let n = a.nrows();
    assert!(a.ncols() == n && b.nrows() == n, "lu_solve: shapes");
    let mut lu = a.to_owned();
    let (mut fwd, mut bwd) = (vec![0usize; n], vec![0usize; n]);
    let mut mem = MemBuffer::new(
        lu_factor::lu_in_place_scratch::<usize, f64>(n, n, Par::Seq, Default::default()).or(
            lu_solve_imp::solve_in_place_scratch::<usize, f64>(n, b.ncols(), Par::Seq),
        ),
    );
    let (_, perm) = lu_factor::lu_in_place(
        lu.as_mut(),
        &mut fwd,
        &mut bwd,
        Par::Seq,
        MemStack::new(&mut mem),
        Default::default(),
    );
    let mut x = b.to_owned();
    // The unit lower factor and the upper factor share `lu` (each solve reads its triangle).
    lu_solve_imp::solve_in_place(
        lu.as_ref(),
        lu.as_ref(),
        perm,
        x.as_mut(),
        Par::Seq,
        MemStack::new(&mut mem),
    );
    x
}

/// Eigen-decomposition of the symmetric `a` (lower triangle read): eigenvalues (faer's
/// order, ascending) and eigenvectors as the columns of `U`.
pub fn self_adjoint_eigen(a: MatRef<'_, f64>) -> Result<(Vec<f64>, Mat<f64>), EvdError> {
    let n = a.nrows();
    assert!(a.ncols() == n, "self_adjoint_eigen: square matrix");
    let mut s = faer::diag::Diag::<f64>::zeros(n);
    let mut u = Mat::<f64>::zeros(n, n);
    let mut mem = MemBuffer::new(evd::self_adjoint_evd_scratch::<f64>(
        n,
        ComputeEigenvectors::Yes,
        Par::Seq,
        Default::default(),
    ));
    evd::self_adjoint_evd(
        a,
        s.as_mut(),
        Some(u.as_mut()),
        Par::Seq,
        MemStack::new(&mut mem),
        Default::default(),
    )?;
    Ok((s.column_vector().iter().copied().collect(), u))
}

/// The lower Cholesky factor `L` of the SPD `a` (lower triangle read), `A = LLᵀ`; the
/// strict upper triangle of the result is zero.
pub fn llt_lower(a: MatRef<'_, f64>) -> Result<Mat<f64>, LltError> {
    let n = a.nrows();
    assert!(a.ncols() == n, "llt_lower: square matrix");
    let mut l = Mat::<f64>::zeros(n, n);
    l.copy_from_triangular_lower(a);
    let mut mem = MemBuffer::new(
        faer::linalg::cholesky::llt::factor::cholesky_in_place_scratch::<f64>(
            n,
            Par::Seq,
            Default::default(),
        ),
    );
    faer::linalg::cholesky::llt::factor::cholesky_in_place(
        l.as_mut(),
        Default::default(),
        Par::Seq,
        MemStack::new(&mut mem),
        Default::default(),
    )?;
    for j in 0..n {
        for i in 0..j {
            l[(i, j)] = 0.0;
        }
    }
    Ok(l)
}

/// Singular values of `a`, nonincreasing.
pub fn singular_values(a: MatRef<'_, f64>) -> Result<Vec<f64>, SvdError> {
    let (m, n) = a.shape();
    let mut s = faer::diag::Diag::<f64>::zeros(m.min(n));
    let mut mem = MemBuffer::new(svd::svd_scratch::<f64>(
        m,
        n,
        ComputeSvdVectors::No,
        ComputeSvdVectors::No,
        Par::Seq,
        Default::default(),
    ));
    svd::svd(
        a,
        s.as_mut(),
        None,
        None,
        Par::Seq,
        MemStack::new(&mut mem),
        Default::default(),
    )?;
    Ok(s.column_vector().iter().copied().collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::linalg::solvers::Solve;

    fn spd(n: usize, seed: u64) -> Mat<f64> {
        let mut s = seed;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let b = Mat::<f64>::from_fn(n, n, |_, _| rnd());
        Mat::<f64>::from_fn(n, n, |i, j| {
            (0..n).map(|k| b[(i, k)] * b[(j, k)]).sum::<f64>() + if i == j { 0.1 } else { 0.0 }
        })
    }

    fn max_abs(a: MatRef<'_, f64>) -> f64 {
        let mut m = 0.0f64;
        for j in 0..a.ncols() {
            for i in 0..a.nrows() {
                m = m.max(a[(i, j)].abs());
            }
        }
        m
    }

    /// Each wrapper against the defining identity (A X = B, A U = U Λ with UᵀU = I,
    /// L Lᵀ = A, σ² = eigenvalues of AᵀA), not against faer's own high-level result.
    #[test]
    fn wrappers_satisfy_their_defining_identities() {
        let n = 40;
        let a = spd(n, 3);
        let b = Mat::<f64>::from_fn(n, 3, |i, j| (i + 2 * j) as f64);
        let x = lu_solve(a.as_ref(), b.as_ref());
        assert!(max_abs((&a * &x - &b).as_ref()) < 1e-9 * max_abs(b.as_ref()));
        // faer's high-level LU, for good measure.
        let y = a.partial_piv_lu().solve(&b);
        assert!(max_abs((&x - &y).as_ref()) < 1e-9 * max_abs(y.as_ref()));

        let (lam, u) = self_adjoint_eigen(a.as_ref()).unwrap();
        let au = &a * &u;
        for k in 0..n {
            for i in 0..n {
                assert!((au[(i, k)] - lam[k] * u[(i, k)]).abs() < 1e-9 * lam[n - 1]);
            }
        }
        let utu = u.transpose() * &u;
        assert!(max_abs((&utu - Mat::<f64>::identity(n, n)).as_ref()) < 1e-12);
        assert!(lam.windows(2).all(|w| w[0] <= w[1]));

        let l = llt_lower(a.as_ref()).unwrap();
        assert!(max_abs((&l * l.transpose() - &a).as_ref()) < 1e-12 * max_abs(a.as_ref()));
        assert!(llt_lower((-&a).as_ref()).is_err());

        let sv = singular_values(a.as_ref()).unwrap();
        for (s, l) in sv.iter().zip(lam.iter().rev()) {
            assert!((s - l).abs() < 1e-10 * lam[n - 1], "{s} vs {l}");
        }
    }

    /// The reason for this module: the same bits in rayon pools of 1, 2 and 3 threads,
    /// on matrices large enough (400) that faer's global-parallelism kernels split their
    /// sums by the thread count.
    #[test]
    fn wrappers_are_bit_identical_across_thread_counts() {
        let n = 400;
        let a = spd(n, 7);
        let b = Mat::<f64>::from_fn(n, 5, |i, j| ((i * 7 + j) % 11) as f64);
        let run = || {
            let bits = |m: MatRef<'_, f64>| -> Vec<u64> {
                (0..m.ncols())
                    .flat_map(|j| (0..m.nrows()).map(move |i| m[(i, j)].to_bits()))
                    .collect()
            };
            let (lam, u) = self_adjoint_eigen(a.as_ref()).unwrap();
            let mut v = bits(lu_solve(a.as_ref(), b.as_ref()).as_ref());
            v.extend(lam.iter().map(|x| x.to_bits()));
            v.extend(bits(u.as_ref()));
            v.extend(bits(llt_lower(a.as_ref()).unwrap().as_ref()));
            v.extend(
                singular_values(a.as_ref())
                    .unwrap()
                    .iter()
                    .map(|x| x.to_bits()),
            );
            v
        };
        let pool = |t| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .unwrap()
        };
        let want = pool(1).install(run);
        for t in [2, 3] {
            assert!(pool(t).install(run) == want, "{t} threads differ from 1");
        }
    }
}
