//! Sparse Cholesky `A = LLᵀ` of a [`SymCsc`] with faer 0.24's low-level API: one
//! symbolic analysis (with a caller-supplied fill-reducing permutation through
//! `SymmetricOrdering::Custom`, or faer's AMD), one numeric factorisation, block solves.
//!
//! Only the upper triangle is handed to faer (`Side::Upper`).
//!
//! **Thread count.** faer's parallel dense kernels (`Par::Rayon(t)`, e.g. the matrix–
//! vector products inside the supernodal factorisation and solve) split inner sums into
//! `t` partial sums, so their last bits depend on `t`. Callers that must give the same
//! bits for any thread count (DESIGN.md, determinism) factorise with `Par::Seq`; the
//! solve with `Par::Seq` is still parallel, over fixed blocks of columns.

use super::FitError;
use crate::elasticity::SymCsc;
use crate::error::Result;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::perm::PermRef;
use faer::reborrow::ReborrowMut;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

/// Columns per block of [`SparseCholesky::solve_in_place`].
pub const SOLVE_BLOCK: usize = 32;

/// A numeric sparse Cholesky factor that owns its symbolic structure.
#[derive(Debug)]
pub struct SparseCholesky {
    symbolic: SymbolicCholesky<usize>,
    values: Vec<f64>,
}

impl SparseCholesky {
    /// Factorises the SPD matrix `a`. `order`: elimination order of the dofs
    /// (`order[k]` = dof eliminated k-th), or `None` for faer's AMD.
    pub fn new(a: &SymCsc, order: Option<&[usize]>, par: Par) -> Result<Self> {
        let upper = a.upper_triangle();
        Self::from_upper(a.n, upper, order, par)
    }

    /// Factorises the SPD matrix given by its upper triangle `(col_ptr, row_idx, val)`
    /// (CSC, rows ≤ column, sorted), which is consumed so its memory is released early.
    pub fn from_upper(
        n: usize,
        upper: (Vec<usize>, Vec<usize>, Vec<f64>),
        order: Option<&[usize]>,
        par: Par,
    ) -> Result<Self> {
        let (cp, ri, va) = upper;
        let sym = SymbolicSparseColMatRef::new_checked(n, n, &cp, None, &ri);
        let symbolic = symbolic_analysis(sym, order)?;
        let mut values = vec![0.0f64; symbolic.len_val()];
        let mut mem = MemBuffer::try_new(
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
        )
        .map_err(|_| FitError::Factorization("out of memory for Cholesky scratch".into()))?;
        symbolic
            .factorize_numeric_llt(
                &mut values,
                SparseColMatRef::new(sym, &va),
                Side::Upper,
                LltRegularization::default(),
                par,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .map_err(|e| {
                FitError::Factorization(format!("matrix is not positive definite ({e:?})"))
            })?;
        Ok(SparseCholesky { symbolic, values })
    }

    /// Dimension.
    pub fn n(&self) -> usize {
        self.symbolic.nrows()
    }

    /// Number of stored values of `L` (fill).
    pub fn factor_len(&self) -> usize {
        self.values.len()
    }

    /// Solves `A X = B` in place for all columns of `rhs`, in blocks of at most
    /// [`SOLVE_BLOCK`] columns (bounds the solver's n × block scratch).
    ///
    /// With `Par::Seq` the blocks are spread over the current rayon pool, each solved
    /// sequentially: every column's result depends only on its block (fixed positions),
    /// never on the thread count. With `Par::Rayon(t)` the blocks run one after another
    /// through faer's parallel kernels, which split inner sums into `t` parts, so the
    /// last bits depend on `t`.
    pub fn solve_in_place(&self, mut rhs: MatMut<'_, f64>, par: Par) {
        const BLOCK: usize = SOLVE_BLOCK;
        let llt = LltRef::new(&self.symbolic, &self.values);
        if let Par::Seq = par {
            use rayon::prelude::*;
            rhs.par_col_chunks_mut(BLOCK).for_each(|block| {
                let mut mem = MemBuffer::new(
                    self.symbolic
                        .solve_in_place_scratch::<f64>(block.ncols(), Par::Seq),
                );
                llt.solve_in_place_with_conj(Conj::No, block, Par::Seq, MemStack::new(&mut mem));
            });
            return;
        }
        let k = rhs.ncols();
        let mut mem = MemBuffer::new(
            self.symbolic
                .solve_in_place_scratch::<f64>(k.min(BLOCK), par),
        );
        let mut j = 0;
        while j < k {
            let w = BLOCK.min(k - j);
            let block = rhs.rb_mut().subcols_mut(j, w);
            llt.solve_in_place_with_conj(Conj::No, block, par, MemStack::new(&mut mem));
            j += w;
        }
    }

    /// Solves `A x = b` for one vector.
    pub fn solve_vec(&self, b: &mut [f64], par: Par) {
        let n = b.len();
        let m = faer::MatMut::from_column_major_slice_mut(b, n, 1);
        self.solve_in_place(m, par);
    }
}

/// faer's symbolic Cholesky of the upper-triangle pattern `sym` under `order`
/// (`order[k]` = dof eliminated k-th; `None`: AMD).
fn symbolic_analysis(
    sym: SymbolicSparseColMatRef<'_, usize>,
    order: Option<&[usize]>,
) -> Result<SymbolicCholesky<usize>> {
    let n = sym.nrows();
    let inverse: Vec<usize>;
    let ord = match order {
        Some(fwd) => {
            if fwd.len() != n {
                return Err(FitError::Factorization(format!(
                    "ordering has {} entries for a matrix of dimension {n}",
                    fwd.len()
                ))
                .into());
            }
            let mut inv = vec![usize::MAX; n];
            for (k, &d) in fwd.iter().enumerate() {
                if d >= n || inv[d] != usize::MAX {
                    return Err(
                        FitError::Factorization("ordering is not a permutation".into()).into(),
                    );
                }
                inv[d] = k;
            }
            inverse = inv;
            SymmetricOrdering::Custom(PermRef::new_checked(fwd, &inverse, n))
        }
        None => SymmetricOrdering::Amd,
    };
    factorize_symbolic_cholesky(sym, Side::Upper, ord, CholeskySymbolicParams::default())
        .map_err(|e| FitError::Factorization(format!("symbolic analysis: {e:?}")).into())
}

/// Stored values of the Cholesky factor of `a` under `order` (symbolic analysis only:
/// compares orderings without factorising).
pub fn symbolic_factor_len(a: &SymCsc, order: Option<&[usize]>) -> Result<usize> {
    let (cp, ri, _) = a.upper_triangle();
    let sym = SymbolicSparseColMatRef::new_checked(a.n, a.n, &cp, None, &ri);
    Ok(symbolic_analysis(sym, order)?.len_val())
}
