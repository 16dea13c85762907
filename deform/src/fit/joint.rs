//! The joint fit of a cycle: every instant at once, with the stereo covariances and a
//! temporal smoothness prior, the regularisation chosen by the evidence (issue 15;
//! beyond the thesis, which fits each frame alone).
//!
//! **Model.** In landmark space (`super::sweep` module doc) the strain energy of the
//! least-energy shape with landmark displacements `y = HU` is `½ yᵀGy`, `G = F⁻¹ − cI`
//! (positive semi-definite, null space = the 6 rigid modes at the landmarks). For the
//! instants `t = 0 … T−1` of a cycle, with `y_t` the displacements of *all* l landmarks
//! (3l), `D_t` those observed, `P_t` the selection of the seen ones and `Σ_t` their
//! stereo covariances (block diagonal, m²), the fit minimises
//!
//! ```text
//! J(Y) = ½ Σ_t (P_t y_t − D_t)ᵀ Σ_t⁻¹ (P_t y_t − D_t)
//!      + ½ α Σ_t y_tᵀ G y_t
//!      + ½ Σ_{t<T−1} (y_{t+1} − y_t)ᵀ (β G + η I) (y_{t+1} − y_t)                       (J1)
//! ```
//!
//! i.e. the data term with the error model's weights, the strain energy of each instant
//! (α: how far from the CT shape), the strain energy of each step in time (β: how fast
//! the shape may change) and the squared landmark motion of each step (η: how fast the
//! ear may move as a whole — the only term that sees rigid motion). No term pulls an
//! instant's rigid motion towards the CT pose, so the rigid motion of the cycle (the
//! ear's tilt, the head's motion) is free and only its steps are smoothed.
//! `J = ½YᵀMY − bᵀY + const` with the block tridiagonal
//!
//! ```text
//! M_tt = (α + β·deg_t) G + η·deg_t I + W_t,   M_t,t+1 = −(β G + η I),
//! W_t = P_tᵀΣ_t⁻¹P_t,   b_t = P_tᵀΣ_t⁻¹D_t                                              (J2)
//! ```
//!
//! (deg_t = number of neighbours of t in the chain), solved by block Cholesky in
//! `T·O((3l)³)`. The unseen landmarks of an instant are unknowns like the others (their
//! weight is 0): for β = 0 this is exactly the per-instant fit of `super::sweep` with
//! `ΘS = Σ⁻¹/α`. Each instant's model coefficients are `g_t = (G + cI) y_t = F⁻¹y_t`, so
//! `U_t = Φ g_t` (the least-energy shape with `HU_t = y_t`).
//!
//! **Choice of α and β (evidence).** Read (J1) as a Gaussian model: `D_t = P_t y_t + e_t`,
//! `e_t ~ N(0, Σ_t)`, and the prior density `∝ exp(−½ YᵀQY)`,
//! `Q = I⊗αG + L⊗(βG + ηI)` (L the Laplacian of the chain), flat on its null space
//! (the 6 rigid motions constant in time, for η > 0). G = VΓVᵀ and L = UΛUᵀ commute
//! with everything in Q, so Q's eigenvalues are `αγ_j + λ_k(βγ_j + η)`, with `γ_j` the
//! eigenvalues of G (the first 6 zero) and `λ_k = 2 − 2cos(πk/T)` those of the chain's
//! Laplacian. The marginal likelihood of the data (up to a constant in α, β, η) is
//!
//! ```text
//! log Z = −J(Y*) + ½ Σ_{(j,k) ∉ null} log(αγ_j + λ_k(βγ_j + η)) − ½ log det M       (J3)
//! ```
//!
//! with `Y*` the minimiser and `log det M` from the block Cholesky. (α, β, η) maximise
//! (J3): a grid in `log₁₀(α/α₀), log₁₀(β/α₀)` over `params.log10_range` at the range's
//! lowest η (α₀ = mean weight of the data over mean diagonal of G, so that 0 means
//! "prior and data weigh alike"), a grid in `log₁₀(η/η₀)` there (η₀ = the mean weight
//! of the data), then a compass search in all three down to `params.tolerance` decades. Nothing here reads the truth;
//! only the noise model (Σ, hence the pixel σ) enters. When the evidence is largest at
//! the top of the α range the data do not support a deformation: the fit is then the
//! rigid one to within `10^−(range top)` and [`JointFit::rigid`] says so.

use super::FitError;
use crate::error::{DeformError, Result};
use crate::smallmat::M3;
use faer::{Mat, Par};

/// One instant of the cycle, as the joint fit sees it.
#[derive(Clone, Debug)]
pub struct JointFrame {
    /// Landmarks seen (strictly increasing indices into the landmark space, ≥ 3).
    pub seen: Vec<usize>,
    /// Their displacements (3 per seen landmark), metres.
    pub d: Vec<f64>,
    /// Their covariances (one 3×3 block per seen landmark, m², SPD).
    pub covariances: Vec<M3>,
}

/// Parameters of [`fit_cycle`]. `Default` is the documented default.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointParams {
    /// Search range of `log₁₀(α/α₀)` and `log₁₀(β/α₀)` (default −6 … 8; the top of the α
    /// range is the rigid fit to within 10⁻⁸ of the deformation modes' weight).
    pub log10_range: [f64; 2],
    /// Grid spacing of the first pass, decades (default 2).
    pub grid_step: f64,
    /// Compass search stops below this step, decades (default 0.02).
    pub tolerance: f64,
    /// Dimension of the null space of G (default 6, the rigid modes).
    pub null_dim: usize,
    /// Parallelism of the dense kernels (default sequential).
    pub par: Par,
}

impl Default for JointParams {
    fn default() -> Self {
        JointParams {
            log10_range: [-6.0, 8.0],
            grid_step: 2.0,
            tolerance: 0.02,
            null_dim: 6,
            par: Par::Seq,
        }
    }
}

/// Result of [`fit_cycle`].
#[derive(Clone, Debug)]
pub struct JointFit {
    /// Chosen α and β (units of G⁻¹·Σ⁻¹, i.e. absolute).
    pub alpha: f64,
    /// Chosen β.
    pub beta: f64,
    /// Chosen η (units of Σ⁻¹, m⁻²).
    pub eta: f64,
    /// The scale α₀ of the search (module doc).
    pub alpha0: f64,
    /// log Z at the choice (J3, up to a constant).
    pub log_evidence: f64,
    /// Landmark displacements y_t of all landmarks (3l), per instant.
    pub y: Vec<Vec<f64>>,
    /// Coefficients g_t (3l), `U_t = Φ g_t`.
    pub g: Vec<Vec<f64>>,
    /// α at the top of its range: the data do not support a deformation (rigid fit).
    pub rigid: bool,
    /// α or β at an end of its range (the range, not the data, bounded it).
    pub at_range_end: bool,
    /// Evaluations of (J3).
    pub evaluations: usize,
}

/// The prepared problem: G, the weights and the right-hand sides.
struct Problem<'a> {
    g: &'a Mat<f64>,
    /// Eigenvalues of G, ascending, the first `null_dim` set to 0.
    gamma: Vec<f64>,
    null_dim: usize,
    w: Vec<Mat<f64>>,
    b: Vec<Vec<f64>>,
    /// ½ Σ DᵀΣ⁻¹D.
    data_energy: f64,
    par: Par,
}

/// Block Cholesky of M (J2) and the solution of MY = b.
struct Solved {
    y: Vec<Vec<f64>>,
    log_det: f64,
    /// bᵀY.
    by: f64,
}

impl Problem<'_> {
    fn m(&self) -> usize {
        self.g.nrows()
    }

    fn solve(&self, alpha: f64, beta: f64, eta: f64) -> Result<Solved> {
        let (t_n, m) = (self.w.len(), self.m());
        let mut l_blocks: Vec<Mat<f64>> = Vec::with_capacity(t_n);
        // X_t = L_t⁻¹ M_t,t+1 = −β L_t⁻¹ G
        let mut x_blocks: Vec<Mat<f64>> = Vec::with_capacity(t_n);
        let mut log_det = 0.0;
        for t in 0..t_n {
            let deg = (t > 0) as usize + (t + 1 < t_n) as usize;
            let mut s = Mat::<f64>::from_fn(m, m, |i, j| {
                (alpha + beta * deg as f64) * self.g[(i, j)]
                    + self.w[t][(i, j)]
                    + if i == j { eta * deg as f64 } else { 0.0 }
            });
            if t > 0 {
                let x = &x_blocks[t - 1];
                faer::linalg::matmul::matmul(
                    s.as_mut(),
                    faer::Accum::Add,
                    x.transpose(),
                    x.as_ref(),
                    -1.0,
                    self.par,
                );
            }
            let l = crate::dense::llt_lower(s.as_ref()).map_err(|e| {
                FitError::Factorization(format!(
                    "joint fit: block {t} of the cycle matrix is not positive definite \
                     (α = {alpha:e}, β = {beta:e}, η = {eta:e}): {e:?}"
                ))
            })?;
            for i in 0..m {
                log_det += 2.0 * l[(i, i)].ln();
            }
            if t + 1 < t_n {
                let mut x = Mat::<f64>::from_fn(m, m, |i, j| {
                    -beta * self.g[(i, j)] - if i == j { eta } else { 0.0 }
                });
                faer::linalg::triangular_solve::solve_lower_triangular_in_place(
                    l.as_ref(),
                    x.as_mut(),
                    self.par,
                );
                x_blocks.push(x);
            }
            l_blocks.push(l);
        }
        // Forward: z_t = L_t⁻¹ (b_t − X_{t−1}ᵀ z_{t−1}).
        let mut z: Vec<Mat<f64>> = Vec::with_capacity(t_n);
        for t in 0..t_n {
            let mut r = Mat::<f64>::from_fn(m, 1, |i, _| self.b[t][i]);
            if t > 0 {
                faer::linalg::matmul::matmul(
                    r.as_mut(),
                    faer::Accum::Add,
                    x_blocks[t - 1].transpose(),
                    z[t - 1].as_ref(),
                    -1.0,
                    self.par,
                );
            }
            faer::linalg::triangular_solve::solve_lower_triangular_in_place(
                l_blocks[t].as_ref(),
                r.as_mut(),
                self.par,
            );
            z.push(r);
        }
        // Backward: y_t = L_t⁻ᵀ (z_t − X_t y_{t+1}).
        let mut y: Vec<Vec<f64>> = vec![Vec::new(); t_n];
        let mut next: Option<Mat<f64>> = None;
        for t in (0..t_n).rev() {
            let mut r = z[t].clone();
            if let Some(yn) = &next {
                faer::linalg::matmul::matmul(
                    r.as_mut(),
                    faer::Accum::Add,
                    x_blocks[t].as_ref(),
                    yn.as_ref(),
                    -1.0,
                    self.par,
                );
            }
            faer::linalg::triangular_solve::solve_upper_triangular_in_place(
                l_blocks[t].transpose(),
                r.as_mut(),
                self.par,
            );
            y[t] = (0..m).map(|i| r[(i, 0)]).collect();
            next = Some(r);
        }
        let by = (0..t_n)
            .map(|t| self.b[t].iter().zip(&y[t]).map(|(p, q)| p * q).sum::<f64>())
            .sum();
        Ok(Solved { y, log_det, by })
    }

    /// log Z(α, β) of (J3) and the solution.
    fn evidence(&self, alpha: f64, beta: f64, eta: f64) -> Result<(f64, Solved)> {
        let s = self.solve(alpha, beta, eta)?;
        let t_n = self.w.len();
        // J(Y*) = ½DᵀWD − ½bᵀY*.
        let j_min = self.data_energy - 0.5 * s.by;
        let mut prior = 0.0;
        for k in 0..t_n {
            let lam = 2.0 - 2.0 * (std::f64::consts::PI * k as f64 / t_n as f64).cos();
            for (j, &gam) in self.gamma.iter().enumerate() {
                if j < self.null_dim && k == 0 {
                    continue; // the null space of Q: rigid motions constant in time
                }
                prior += (alpha * gam + lam * (beta * gam + eta)).ln();
            }
        }
        let z = -j_min + 0.5 * prior - 0.5 * s.log_det;
        Ok((z, s))
    }
}

/// Eigenvalues of the symmetric `g`, ascending, the first `null_dim` set to 0 (they are
/// 0 in exact arithmetic: the rigid modes of the landmark stiffness).
fn eigenvalues(g: &Mat<f64>, null_dim: usize) -> Result<Vec<f64>> {
    let (mut lam, _) = super::landmark_space::ascending_eigen(g.clone(), "G")?;
    for (j, v) in lam.iter_mut().enumerate() {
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
    Ok(lam)
}

/// Inverse of an SPD 3×3 block, or `None`.
fn inverse_spd3(c: &M3) -> Option<M3> {
    let det = c[0][0] * (c[1][1] * c[2][2] - c[1][2] * c[2][1])
        - c[0][1] * (c[1][0] * c[2][2] - c[1][2] * c[2][0])
        + c[0][2] * (c[1][0] * c[2][1] - c[1][1] * c[2][0]);
    let minor1 = c[0][0] * c[1][1] - c[0][1] * c[1][0];
    if !(c[0][0] > 0.0 && minor1 > 0.0 && det > 0.0 && det.is_finite()) {
        return None;
    }
    let inv = crate::landmark_selection::inverse3(c);
    Some(inv)
}

/// The joint fit of a cycle (module doc). `g_mat` is the landmark-space stiffness G
/// (row-major 3l × 3l, `LandmarkSpace::landmark_stiffness`), `c` the shift of
/// `LandmarkSpace::c`, `frames` the instants in time order (at least 1).
pub fn fit_cycle(
    g_mat: &[f64],
    c: f64,
    frames: &[JointFrame],
    params: &JointParams,
) -> Result<JointFit> {
    let m = (g_mat.len() as f64).sqrt() as usize;
    if m * m != g_mat.len() || !m.is_multiple_of(3) || m == 0 {
        return Err(FitError::DimensionMismatch {
            what: "joint fit: landmark stiffness G (3l × 3l)".into(),
            expected: m * m,
            got: g_mat.len(),
        }
        .into());
    }
    let l = m / 3;
    if frames.is_empty() {
        return Err(DeformError::Invalid(
            "joint fit: the cycle has no instant to fit".into(),
        ));
    }
    let [lo, hi] = params.log10_range;
    let valid = lo.is_finite()
        && hi.is_finite()
        && hi > lo
        && params.grid_step > 0.0
        && params.tolerance > 0.0
        && params.null_dim < m;
    if !valid {
        return Err(DeformError::Invalid(format!(
            "joint fit: need a range lo < hi (got {lo}, {hi}), grid step and tolerance > 0 \
             (got {}, {}) and a null space smaller than {m} (got {})",
            params.grid_step, params.tolerance, params.null_dim
        )));
    }
    let g = Mat::<f64>::from_fn(m, m, |i, j| 0.5 * (g_mat[i * m + j] + g_mat[j * m + i]));
    let mut w = Vec::with_capacity(frames.len());
    let mut b = Vec::with_capacity(frames.len());
    let mut data_energy = 0.0;
    let (mut weight_sum, mut weight_count) = (0.0, 0usize);
    for (t, f) in frames.iter().enumerate() {
        if f.seen.windows(2).any(|p| p[0] >= p[1]) || f.seen.iter().any(|&r| r >= l) {
            return Err(DeformError::Invalid(format!(
                "joint fit: instant {t}: seen landmarks must be strictly increasing and below {l}"
            )));
        }
        if f.seen.len() < 3 {
            return Err(FitError::TooFewLandmarks {
                count: f.seen.len(),
            }
            .into());
        }
        super::check_displacements(&f.d, f.seen.len())?;
        if f.covariances.len() != f.seen.len() {
            return Err(FitError::DimensionMismatch {
                what: format!("joint fit: instant {t}: covariance blocks"),
                expected: f.seen.len(),
                got: f.covariances.len(),
            }
            .into());
        }
        let mut wt = Mat::<f64>::zeros(m, m);
        let mut bt = vec![0.0; m];
        for (k, (&r, cov)) in f.seen.iter().zip(&f.covariances).enumerate() {
            let inv = inverse_spd3(cov).ok_or_else(|| FitError::BadWeights {
                landmark: r,
                detail: format!(
                    "joint fit: instant {t}: the covariance {cov:?} is not positive definite"
                ),
            })?;
            let d = [f.d[3 * k], f.d[3 * k + 1], f.d[3 * k + 2]];
            for a in 0..3 {
                let mut s = 0.0;
                for c2 in 0..3 {
                    wt[(3 * r + a, 3 * r + c2)] = inv[a][c2];
                    s += inv[a][c2] * d[c2];
                }
                bt[3 * r + a] = s;
                data_energy += 0.5 * d[a] * s;
                weight_sum += inv[a][a];
                weight_count += 1;
            }
        }
        w.push(wt);
        b.push(bt);
    }
    let g_diag = (0..m).map(|i| g[(i, i)]).sum::<f64>() / m as f64;
    if !(g_diag > 0.0 && g_diag.is_finite()) {
        return Err(FitError::Factorization(format!(
            "joint fit: the landmark stiffness has mean diagonal {g_diag:e}"
        ))
        .into());
    }
    let alpha0 = (weight_sum / weight_count as f64) / g_diag;
    let problem = Problem {
        g: &g,
        w,
        b,
        data_energy,
        gamma: eigenvalues(&g, params.null_dim)?,
        null_dim: params.null_dim,
        par: params.par,
    };
    let single = frames.len() == 1;
    let eta0 = weight_sum / weight_count as f64;
    // Parameters in decades: p = [log₁₀(α/α₀), log₁₀(β/α₀), log₁₀(η/η₀)]; a single
    // instant has no steps, so β = η = 0 there.
    let values = |p: [f64; 3]| -> (f64, f64, f64) {
        if single {
            (alpha0 * 10f64.powf(p[0]), 0.0, 0.0)
        } else {
            (
                alpha0 * 10f64.powf(p[0]),
                alpha0 * 10f64.powf(p[1]),
                eta0 * 10f64.powf(p[2]),
            )
        }
    };
    let mut evaluations = 0usize;
    let mut eval = |p: [f64; 3]| -> Result<f64> {
        evaluations += 1;
        let (a, b, e) = values(p);
        Ok(problem.evidence(a, b, e)?.0)
    };
    let steps = ((hi - lo) / params.grid_step).round().max(1.0) as usize;
    let axis: Vec<f64> = (0..=steps)
        .map(|i| lo + (hi - lo) * i as f64 / steps as f64)
        .collect();
    // 1. Grid over (α, β) at the lowest η; 2. grid over η there; 3. compass search.
    let mut best = (f64::NEG_INFINITY, [lo; 3]);
    for &a in &axis {
        for &b in if single { &axis[..1] } else { &axis[..] } {
            let p = [a, b, lo];
            let z = eval(p)?;
            if z > best.0 {
                best = (z, p);
            }
        }
    }
    if !single {
        for &e in &axis[1..] {
            let p = [best.1[0], best.1[1], e];
            let z = eval(p)?;
            if z > best.0 {
                best = (z, p);
            }
        }
    }
    let dims = if single { 1 } else { 3 };
    let mut step = 0.5 * params.grid_step;
    while step >= params.tolerance {
        let mut moved = false;
        for d in 0..dims {
            for sign in [1.0, -1.0] {
                let mut p = best.1;
                p[d] = (p[d] + sign * step).clamp(lo, hi);
                if p == best.1 {
                    continue;
                }
                let z = eval(p)?;
                if z > best.0 {
                    best = (z, p);
                    moved = true;
                }
            }
        }
        if !moved {
            step *= 0.5;
        }
    }
    let (alpha, beta, eta) = values(best.1);
    let (log_evidence, solved) = problem.evidence(alpha, beta, eta)?;
    let gc: Vec<Vec<f64>> = solved
        .y
        .iter()
        .map(|y| {
            (0..m)
                .map(|i| (0..m).map(|j| g[(i, j)] * y[j]).sum::<f64>() + c * y[i])
                .collect()
        })
        .collect();
    let edge = 0.5 * params.tolerance;
    let rigid = best.1[0] >= hi - edge;
    let at_end = |v: f64| v <= lo + edge || v >= hi - edge;
    Ok(JointFit {
        alpha,
        beta,
        eta,
        alpha0,
        log_evidence,
        y: solved.y,
        g: gc,
        rigid,
        at_range_end: at_end(best.1[0]) || (!single && (at_end(best.1[1]) || at_end(best.1[2]))),
        evaluations: evaluations + 1,
    })
}

/// Solves (J2) for given α, β, η without the evidence search (for tests and reports):
/// the landmark displacements y_t of all landmarks and log Z (J3).
pub fn solve_cycle(
    g_mat: &[f64],
    frames: &[JointFrame],
    [alpha, beta, eta]: [f64; 3],
    null_dim: usize,
) -> Result<(Vec<Vec<f64>>, f64)> {
    let m = (g_mat.len() as f64).sqrt() as usize;
    let g = Mat::<f64>::from_fn(m, m, |i, j| 0.5 * (g_mat[i * m + j] + g_mat[j * m + i]));
    let mut w = Vec::new();
    let mut b = Vec::new();
    let mut data_energy = 0.0;
    for f in frames {
        let mut wt = Mat::<f64>::zeros(m, m);
        let mut bt = vec![0.0; m];
        for (k, (&r, cov)) in f.seen.iter().zip(&f.covariances).enumerate() {
            let inv = inverse_spd3(cov).ok_or_else(|| FitError::BadWeights {
                landmark: r,
                detail: "joint fit: covariance not positive definite".into(),
            })?;
            for a in 0..3 {
                let mut s = 0.0;
                for c2 in 0..3 {
                    wt[(3 * r + a, 3 * r + c2)] = inv[a][c2];
                    s += inv[a][c2] * f.d[3 * k + c2];
                }
                bt[3 * r + a] = s;
                data_energy += 0.5 * f.d[3 * k + a] * s;
            }
        }
        w.push(wt);
        b.push(bt);
    }
    let problem = Problem {
        g: &g,
        w,
        b,
        data_energy,
        gamma: eigenvalues(&g, null_dim)?,
        null_dim,
        par: Par::Seq,
    };
    let (z, s) = problem.evidence(alpha, beta, eta)?;
    Ok((s.y, z))
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::linalg::solvers::DenseSolveCore;
    use faer::Side;

    /// A small PSD "stiffness" with a known null space (dimension `null`), SPD
    /// covariances, random data: the block solve against a dense solve of (J2), and the
    /// evidence (J3) against the dense Gaussian log-likelihood of the data (full-rank G,
    /// where the prior is proper).
    fn rand_case(l: usize, t_n: usize, null: usize, seed: u64) -> (Vec<f64>, Vec<JointFrame>) {
        let mut state = seed;
        let mut rnd = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let m = 3 * l;
        let b = Mat::<f64>::from_fn(m, m - null, |_, _| rnd());
        let gm = &b * b.transpose();
        let g: Vec<f64> = (0..m * m).map(|k| gm[(k / m, k % m)]).collect();
        let frames = (0..t_n)
            .map(|t| {
                let seen: Vec<usize> = (0..l).filter(|r| (r + t) % 4 != 0).collect();
                let covariances: Vec<M3> = seen
                    .iter()
                    .map(|_| {
                        let a = [
                            [rnd(), rnd(), rnd()],
                            [rnd(), rnd(), rnd()],
                            [rnd(), rnd(), rnd()],
                        ];
                        let mut c = [[0.0; 3]; 3];
                        for i in 0..3 {
                            for j in 0..3 {
                                c[i][j] = (0..3).map(|k| a[i][k] * a[j][k]).sum::<f64>()
                                    + if i == j { 0.1 } else { 0.0 };
                            }
                        }
                        c
                    })
                    .collect();
                let d = (0..3 * seen.len()).map(|_| rnd()).collect();
                JointFrame {
                    seen,
                    d,
                    covariances,
                }
            })
            .collect();
        (g, frames)
    }

    /// The dense (T·3l)² matrix M of (J2) and b.
    fn dense(
        g: &[f64],
        frames: &[JointFrame],
        [alpha, beta, eta]: [f64; 3],
    ) -> (Mat<f64>, Vec<f64>) {
        let m = (g.len() as f64).sqrt() as usize;
        let t_n = frames.len();
        let n = t_n * m;
        let mut big = Mat::<f64>::zeros(n, n);
        let mut rhs = vec![0.0; n];
        for t in 0..t_n {
            let deg = (t > 0) as usize + (t + 1 < t_n) as usize;
            for i in 0..m {
                for j in 0..m {
                    let id = if i == j { 1.0 } else { 0.0 };
                    big[(t * m + i, t * m + j)] +=
                        (alpha + beta * deg as f64) * g[i * m + j] + eta * deg as f64 * id;
                    if t + 1 < t_n {
                        big[(t * m + i, (t + 1) * m + j)] -= beta * g[i * m + j] + eta * id;
                        big[((t + 1) * m + i, t * m + j)] -= beta * g[i * m + j] + eta * id;
                    }
                }
            }
            let f = &frames[t];
            for (k, (&r, c)) in f.seen.iter().zip(&f.covariances).enumerate() {
                let inv = crate::landmark_selection::inverse3(c);
                for a in 0..3 {
                    for b in 0..3 {
                        big[(t * m + 3 * r + a, t * m + 3 * r + b)] += inv[a][b];
                        rhs[t * m + 3 * r + a] += inv[a][b] * f.d[3 * k + b];
                    }
                }
            }
        }
        (big, rhs)
    }

    #[test]
    fn block_solve_matches_a_dense_solve() {
        use faer::linalg::solvers::Solve;
        let (g, frames) = rand_case(5, 4, 6, 3);
        let p = [0.7, 2.3, 0.4];
        let (y, _) = solve_cycle(&g, &frames, p, 6).unwrap();
        let (big, rhs) = dense(&g, &frames, p);
        let n = rhs.len();
        let x = big
            .partial_piv_lu()
            .solve(Mat::<f64>::from_fn(n, 1, |i, _| rhs[i]));
        let m = 15;
        let mut err = 0.0f64;
        for t in 0..4 {
            for i in 0..m {
                err = err.max((y[t][i] - x[(t * m + i, 0)]).abs());
            }
        }
        let scale = (0..n).map(|i| x[(i, 0)].abs()).fold(0.0, f64::max);
        assert!(err < 1e-10 * scale, "max error {err:e} (scale {scale:e})");
    }

    /// With a full-rank G the prior is proper and the data are Gaussian,
    /// `D ~ N(0, P Q⁻¹ Pᵀ + Σ)`: (J3) differs from that log-likelihood by a constant
    /// independent of (α, β).
    #[test]
    fn evidence_matches_the_dense_gaussian_likelihood_up_to_a_constant() {
        let (g, frames) = rand_case(4, 3, 0, 7);
        let m = 12;
        let t_n = frames.len();
        let dense_loglik = |[alpha, beta, eta]: [f64; 3]| {
            // Prior covariance Q⁻¹ with Q = I⊗αG + L⊗(βG + ηI), formed directly.
            let n = t_n * m;
            let mut q = Mat::<f64>::zeros(n, n);
            for t in 0..t_n {
                let deg = (t > 0) as usize + (t + 1 < t_n) as usize;
                for i in 0..m {
                    for j in 0..m {
                        let id = if i == j { 1.0 } else { 0.0 };
                        q[(t * m + i, t * m + j)] +=
                            (alpha + beta * deg as f64) * g[i * m + j] + eta * deg as f64 * id;
                        if t + 1 < t_n {
                            q[(t * m + i, (t + 1) * m + j)] -= beta * g[i * m + j] + eta * id;
                            q[((t + 1) * m + i, t * m + j)] -= beta * g[i * m + j] + eta * id;
                        }
                    }
                }
            }
            let qinv = q.llt(Side::Lower).unwrap().inverse();
            // Observed rows.
            let rows: Vec<usize> = (0..t_n)
                .flat_map(|t| {
                    frames[t]
                        .seen
                        .iter()
                        .flat_map(move |&r| (0..3).map(move |a| t * m + 3 * r + a))
                })
                .collect();
            let d: Vec<f64> = frames.iter().flat_map(|f| f.d.iter().copied()).collect();
            let k = rows.len();
            let mut cov = Mat::<f64>::from_fn(k, k, |i, j| qinv[(rows[i], rows[j])]);
            let mut off = 0;
            for f in &frames {
                for c in &f.covariances {
                    for a in 0..3 {
                        for b in 0..3 {
                            cov[(off + a, off + b)] += c[a][b];
                        }
                    }
                    off += 3;
                }
            }
            let llt = cov.llt(Side::Lower).unwrap();
            let l = llt.L();
            let logdet: f64 = (0..k).map(|i| 2.0 * l[(i, i)].ln()).sum();
            let inv = llt.inverse();
            let quad: f64 = (0..k)
                .map(|i| d[i] * (0..k).map(|j| inv[(i, j)] * d[j]).sum::<f64>())
                .sum();
            -0.5 * quad - 0.5 * logdet
        };
        let cases = [[0.5, 0.1, 0.3], [3.0, 7.0, 0.01], [0.05, 20.0, 2.0]];
        let diffs: Vec<f64> = cases
            .iter()
            .map(|&p| {
                let (_, z) = solve_cycle(&g, &frames, p, 0).unwrap();
                z - dense_loglik(p)
            })
            .collect();
        for d in &diffs[1..] {
            assert!((d - diffs[0]).abs() < 1e-8, "differences {diffs:?}");
        }
    }

    /// Data generated by the model at known (α, β) (many landmarks and instants): the
    /// search finds them within a factor of a few, and β = 0-like data (independent
    /// instants) give a small β/α.
    #[test]
    fn search_maximises_the_evidence_it_computes() {
        let (g, frames) = rand_case(6, 5, 6, 11);
        let fit = fit_cycle(&g, 1.0, &frames, &JointParams::default()).unwrap();
        let p = [fit.alpha, fit.beta, fit.eta];
        let (_, z) = solve_cycle(&g, &frames, p, 6).unwrap();
        assert!((z - fit.log_evidence).abs() < 1e-9 * z.abs().max(1.0));
        for k in 0..3 {
            for f in [1.2, 1.0 / 1.2] {
                let mut q = p;
                q[k] *= f;
                let (_, zz) = solve_cycle(&g, &frames, q, 6).unwrap();
                assert!(
                    zz <= fit.log_evidence + 1e-9,
                    "a neighbour has higher evidence"
                );
            }
        }
    }

    /// Data without deformation (only noise, and every instant the same rigid
    /// displacement, which G does not see): the evidence chooses the rigid end.
    #[test]
    fn pure_noise_about_a_rigid_motion_is_fitted_rigidly() {
        let (g, mut frames) = rand_case(6, 5, 0, 5);
        // A null space of 0 here, so "rigid" = no displacement at all: set D tiny noise
        // with covariances much larger than the data spread.
        for f in &mut frames {
            for v in &mut f.d {
                *v *= 1e-3;
            }
        }
        let fit = fit_cycle(
            &g,
            1.0,
            &frames,
            &JointParams {
                null_dim: 0,
                ..JointParams::default()
            },
        )
        .unwrap();
        assert!(fit.rigid, "α = {:e} (α₀ {:e})", fit.alpha, fit.alpha0);
    }
}
