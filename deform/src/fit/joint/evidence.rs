//! The evidence (J3)/(J5) of one choice of (α_t, β, η): the block elimination of M (J2)
//! in the eigenbasis of G.
//!
//! With `G = VΛVᵀ` (V orthogonal, Λ the raw eigenvalues) and `Ỹ_t = Vᵀy_t`, the blocks of
//! (J2) become
//!
//! ```text
//! M̃_tt = diag((α_t + β·deg_t) λ + η·deg_t) + W̃_t,   M̃_t,t+1 = −diag(c),   c = βλ + η,
//! W̃_t = VᵀW_tV,   b̃_t = Vᵀb_t                                                          (E1)
//! ```
//!
//! (W_t is not diagonal in that basis, but it does not depend on (α, β, η), so it is
//! rotated once per problem). The coupling is diagonal, so the forward elimination
//!
//! ```text
//! S_0 = M̃_00,   S_t = M̃_tt − diag(c) S_{t−1}⁻¹ diag(c),
//! r_0 = b̃_0,    r_t = b̃_t + c ∘ S_{t−1}⁻¹ r_{t−1}                                        (E2)
//! ```
//!
//! needs one Cholesky factor and one inverse per instant (`m³` flops, against `3.3 m³`
//! for the triangular solve and product of the plain block Cholesky); `log det M = Σ log
//! det S_t` and `bᵀM⁻¹b = Σ r_tᵀS_t⁻¹r_t`. The same recursion from the last instant
//! backwards gives the pivots that [`super::twisted`] joins at one instant.

use super::FitError;
use crate::error::Result;
use faer::linalg::cholesky::llt::inverse::{inverse, inverse_scratch};
use faer::{Mat, Par};

/// The prepared problem in G's eigenbasis (E1).
pub(super) struct Problem {
    /// Eigenvalues of G as computed, ascending (for M).
    pub lambda: Vec<f64>,
    /// The same with the first `null_dim` set to 0 (for the prior, J5).
    pub gamma: Vec<f64>,
    pub null_dim: usize,
    /// Eigenvectors of G (columns, in `lambda`'s order).
    pub v: Mat<f64>,
    /// W̃_t = VᵀW_tV.
    pub w: Vec<Mat<f64>>,
    /// b̃_t = Vᵀb_t.
    pub b: Vec<Vec<f64>>,
    /// ½ Σ DᵀΣ⁻¹D.
    pub data_energy: f64,
    /// Parallelism of the rotation and the inverses (`JointParams::par`).
    pub par: Par,
}

/// The hyperparameters of one evaluation.
#[derive(Clone, Copy)]
pub(super) struct Hyper<'a> {
    pub alphas: &'a [f64],
    pub beta: f64,
    pub eta: f64,
}

/// One pivot of the block elimination (E2), forwards or backwards.
pub(super) struct Pivot {
    /// log det S.
    pub log_det: f64,
    /// rᵀS⁻¹r.
    pub quad: f64,
    /// S⁻¹ (full, symmetric), where a neighbour reads it.
    pub inv: Option<Mat<f64>>,
    /// S⁻¹r.
    pub x: Vec<f64>,
}

/// The number of neighbours of instant `t` in a chain of `t_n`.
pub(super) fn degree(t: usize, t_n: usize) -> f64 {
    ((t > 0) as usize + (t + 1 < t_n) as usize) as f64
}

impl Problem {
    /// Rotates the weights W_t (dense, m × m) and right-hand sides b_t into the
    /// eigenbasis of the symmetric `g`.
    pub fn new(
        g: &Mat<f64>,
        w: &[Mat<f64>],
        b: &[Vec<f64>],
        data_energy: f64,
        null_dim: usize,
        par: Par,
    ) -> Result<Problem> {
        let m = g.nrows();
        let (lambda, vectors) = super::super::landmark_space::ascending_eigen(g.clone(), "G")?;
        let mut gamma = lambda.clone();
        for (j, v) in gamma.iter_mut().enumerate() {
            if j < null_dim {
                *v = 0.0;
            } else if v.is_nan() || *v <= 0.0 {
                return Err(FitError::Factorization(format!(
                    "joint fit: the landmark stiffness has {} zero eigenvalues, more than the \
                     {null_dim} rigid modes (eigenvalue {j} is {v:e})",
                    j + 1
                ))
                .into());
            }
        }
        let v = Mat::<f64>::from_fn(m, m, |i, k| vectors[i * m + k]);
        let w = w
            .iter()
            .map(|wt| {
                let mut wv = Mat::<f64>::zeros(m, m);
                faer::linalg::matmul::matmul(
                    wv.as_mut(),
                    faer::Accum::Replace,
                    wt.as_ref(),
                    v.as_ref(),
                    1.0,
                    par,
                );
                let mut out = Mat::<f64>::zeros(m, m);
                faer::linalg::matmul::matmul(
                    out.as_mut(),
                    faer::Accum::Replace,
                    v.transpose(),
                    wv.as_ref(),
                    1.0,
                    par,
                );
                // Exactly symmetric, whatever the product's rounding.
                Mat::<f64>::from_fn(m, m, |i, j| 0.5 * (out[(i, j)] + out[(j, i)]))
            })
            .collect();
        let b = b
            .iter()
            .map(|bt| {
                (0..m)
                    .map(|k| (0..m).map(|i| v[(i, k)] * bt[i]).sum::<f64>())
                    .collect()
            })
            .collect();
        Ok(Problem {
            lambda,
            gamma,
            null_dim,
            v,
            w,
            b,
            data_energy,
            par,
        })
    }

    pub fn m(&self) -> usize {
        self.lambda.len()
    }

    pub fn instants(&self) -> usize {
        self.w.len()
    }

    /// The coupling `c = βλ + η` of (E1).
    pub fn coupling(&self, h: Hyper<'_>) -> Vec<f64> {
        self.lambda.iter().map(|l| h.beta * l + h.eta).collect()
    }

    /// The pivot of instant `t` (E2), `prev` the pivot of the neighbour eliminated before
    /// it (t − 1 forwards, t + 1 backwards), its inverse kept when `keep_inverse`.
    /// `with` are further pivots to eliminate at `t` (the twisted join).
    pub fn pivot(
        &self,
        t: usize,
        h: Hyper<'_>,
        c: &[f64],
        neighbours: &[&Pivot],
        keep_inverse: bool,
    ) -> Result<Pivot> {
        let (m, t_n) = (self.m(), self.instants());
        let deg = degree(t, t_n);
        let a_t = h.alphas[t] + h.beta * deg;
        let mut s = self.w[t].clone();
        for (j, l) in self.lambda.iter().enumerate() {
            s[(j, j)] += a_t * l + h.eta * deg;
        }
        let mut r = self.b[t].clone();
        for p in neighbours {
            let inv = p
                .inv
                .as_ref()
                .expect("a neighbour's pivot keeps its inverse");
            for j in 0..m {
                for i in 0..m {
                    s[(i, j)] -= c[i] * inv[(i, j)] * c[j];
                }
                r[j] += c[j] * p.x[j];
            }
        }
        let l = crate::dense::llt_lower(s.as_ref()).map_err(|e| {
            FitError::Factorization(format!(
                "joint fit: block {t} of the cycle matrix is not positive definite \
                 (α = {:e}, β = {:e}, η = {:e}): {e:?}",
                h.alphas[t], h.beta, h.eta
            ))
        })?;
        let log_det = (0..m).map(|i| 2.0 * l[(i, i)].ln()).sum::<f64>();
        let mut x = Mat::<f64>::from_fn(m, 1, |i, _| r[i]);
        faer::linalg::cholesky::llt::solve::solve_in_place_with_conj(
            l.as_ref(),
            faer::Conj::No,
            x.as_mut(),
            Par::Seq,
            faer::dyn_stack::MemStack::new(&mut faer::dyn_stack::MemBuffer::new(
                faer::linalg::cholesky::llt::solve::solve_in_place_scratch::<f64>(m, 1, Par::Seq),
            )),
        );
        let x: Vec<f64> = (0..m).map(|i| x[(i, 0)]).collect();
        let quad = r.iter().zip(&x).map(|(p, q)| p * q).sum::<f64>();
        let inv = keep_inverse.then(|| {
            let mut out = Mat::<f64>::zeros(m, m);
            let mut mem = faer::dyn_stack::MemBuffer::new(inverse_scratch::<f64>(m, self.par));
            inverse(
                out.as_mut(),
                l.as_ref(),
                self.par,
                faer::dyn_stack::MemStack::new(&mut mem),
            );
            // `inverse` writes the lower triangle.
            for j in 0..m {
                for i in 0..j {
                    out[(i, j)] = out[(j, i)];
                }
            }
            out
        });
        Ok(Pivot {
            log_det,
            quad,
            inv,
            x,
        })
    }

    /// The forward pivots of every instant (E2); the last one's inverse only if
    /// `keep_last_inverse`.
    pub fn forward(&self, h: Hyper<'_>, keep_last_inverse: bool) -> Result<Vec<Pivot>> {
        let t_n = self.instants();
        let c = self.coupling(h);
        let mut pivots: Vec<Pivot> = Vec::with_capacity(t_n);
        for t in 0..t_n {
            let keep = t + 1 < t_n || keep_last_inverse;
            let p = match pivots.last() {
                Some(prev) => self.pivot(t, h, &c, &[prev], keep)?,
                None => self.pivot(t, h, &c, &[], keep)?,
            };
            pivots.push(p);
        }
        Ok(pivots)
    }

    /// ½ log det′ Q of (J5): in G's eigenbasis Q is, per γ_j, the T × T tridiagonal
    /// A_j = γ_j diag(α) + (βγ_j + η) L. For γ_j = 0 (j < null) A_j = ηL, whose non-zero
    /// eigenvalues multiply to η^{T−1}·T (the chain's spanning trees times T); otherwise
    /// log det A_j by the LDLᵀ recursion.
    pub fn prior(&self, h: Hyper<'_>) -> f64 {
        let t_n = self.instants();
        let mut prior = 0.0;
        for (j, &gam) in self.gamma.iter().enumerate() {
            if j < self.null_dim {
                if t_n > 1 {
                    prior += (t_n - 1) as f64 * h.eta.ln() + (t_n as f64).ln();
                }
                continue;
            }
            let cj = h.beta * gam + h.eta;
            let mut d_prev = 0.0;
            for t in 0..t_n {
                let diag = h.alphas[t] * gam + cj * degree(t, t_n);
                let d = if t == 0 {
                    diag
                } else {
                    diag - cj * cj / d_prev
                };
                prior += d.ln();
                d_prev = d;
            }
        }
        0.5 * prior
    }

    /// log Z (J3/J5) from log det M and bᵀM⁻¹b.
    pub fn log_z(&self, h: Hyper<'_>, log_det: f64, quad: f64) -> f64 {
        // J(Y*) = ½DᵀWD − ½bᵀY*.
        let j_min = self.data_energy - 0.5 * quad;
        -j_min + self.prior(h) - 0.5 * log_det
    }

    /// log Z (J3/J5) by the forward elimination, and its pivots.
    pub fn evidence(&self, h: Hyper<'_>) -> Result<(f64, Vec<Pivot>)> {
        let pivots = self.forward(h, false)?;
        let log_det = pivots.iter().map(|p| p.log_det).sum::<f64>();
        let quad = pivots.iter().map(|p| p.quad).sum::<f64>();
        Ok((self.log_z(h, log_det, quad), pivots))
    }

    /// log Z and the solution Y* of MY = b (landmark displacements y_t, in the original
    /// basis): back substitution `Ỹ_t = S_t⁻¹(r_t + c ∘ Ỹ_{t+1})`, `y_t = VỸ_t`.
    pub fn solve(&self, h: Hyper<'_>) -> Result<(f64, Vec<Vec<f64>>)> {
        let (z, pivots) = self.evidence(h)?;
        let (m, t_n) = (self.m(), self.instants());
        let c = self.coupling(h);
        let mut yt: Vec<Vec<f64>> = vec![Vec::new(); t_n];
        for t in (0..t_n).rev() {
            let p = &pivots[t];
            let mut y = p.x.clone();
            if t + 1 < t_n {
                let inv = p.inv.as_ref().expect("inner pivots keep their inverse");
                let cy: Vec<f64> = (0..m).map(|j| c[j] * yt[t + 1][j]).collect();
                for (i, yi) in y.iter_mut().enumerate() {
                    *yi += (0..m).map(|j| inv[(i, j)] * cy[j]).sum::<f64>();
                }
            }
            yt[t] = y;
        }
        let y = yt
            .iter()
            .map(|yk| {
                (0..m)
                    .map(|i| (0..m).map(|k| self.v[(i, k)] * yk[k]).sum::<f64>())
                    .collect()
            })
            .collect();
        Ok((z, y))
    }
}
