//! Sparse LU of a stencil operator over its active nodes (faer 0.24): the coarsest level
//! of the multigrid V-cycle and the direct reference path of [`crate::helmholtz`].
//! Inactive nodes (Dirichlet, solid) are not unknowns; their values come out zero.

use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};
use num_complex::{Complex, Complex64};

use crate::error::{AcousticsError, Result};
use crate::stencil::Stencil;
use crate::stencil_classes::{convert, Real};

/// The LU factors of one operator, with the map from grid nodes to unknowns.
pub(crate) struct SparseLu {
    /// Unknown index of each grid node, `usize::MAX` for an inactive one.
    map: Vec<usize>,
    n: usize,
    lu: Option<faer::sparse::linalg::solvers::Lu<usize, Complex64>>,
}

impl SparseLu {
    /// Assembles and factorises `a` (always in f64). faer's errors are kept as sources.
    pub(crate) fn new(a: &Stencil) -> Result<Self> {
        let (map, trip) = a.triplets();
        let n = a.unknowns();
        if n == 0 {
            return Ok(Self { map, n, lu: None });
        }
        let t: Vec<Triplet<usize, usize, Complex64>> = trip
            .iter()
            .map(|&(r, c, v)| Triplet::new(r, c, v))
            .collect();
        let mat = SparseColMat::<usize, Complex64>::try_new_from_triplets(n, n, &t).map_err(
            |source| AcousticsError::DirectAssembly {
                unknowns: n,
                entries: t.len(),
                source,
            },
        )?;
        let lu = mat
            .sp_lu()
            .map_err(|source| AcousticsError::DirectFactorisation {
                unknowns: n,
                source,
            })?;
        Ok(Self {
            map,
            n,
            lu: Some(lu),
        })
    }

    /// Number of unknowns (active nodes).
    pub(crate) fn unknowns(&self) -> usize {
        self.n
    }

    /// `x = A⁻¹ b` on the grid's nodes (zero on inactive ones); `b`, `x` in precision F,
    /// the solve in f64. With no unknowns `x` is left as it is.
    pub(crate) fn solve<F: Real>(&self, b: &[Complex<F>], x: &mut [Complex<F>]) {
        let Some(lu) = &self.lu else { return };
        let mut rhs = vec![Complex64::new(0.0, 0.0); self.n];
        for (node, &k) in self.map.iter().enumerate() {
            if k != usize::MAX {
                rhs[k] = convert(b[node]);
            }
        }
        lu.solve_in_place(faer::MatMut::from_column_major_slice_mut(
            &mut rhs, self.n, 1,
        ));
        for (node, &k) in self.map.iter().enumerate() {
            x[node] = if k != usize::MAX {
                convert(rhs[k])
            } else {
                Complex::new(F::zero(), F::zero())
            };
        }
    }
}
