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
//! of the data), then a coordinate search in all three down to `params.tolerance`
//! decades (each direction's step doubled after a gain, halved after none; a gain is a
//! rise of more than `params.min_gain` nats, so flat directions are left alone). Nothing
//! here reads the truth; only the noise model (Σ, hence the pixel σ) enters.
//!
//! **One α per instant (J5).** One shared α over-regularises the most bent instants
//! and under-regularises the nearly rigid ones. With `params.per_instant_alpha` the
//! prior's first term is `½ Σ_t α_t y_tᵀGy_t` (M_tt of (J2) with α_t), and per
//! eigenvalue γ_j of G, Q is the T × T tridiagonal `A_j = γ_j diag(α) + (βγ_j + η) L`,
//! so the prior term of (J3) becomes
//!
//! ```text
//! ½ Σ_{j ≥ null} log det A_j + ½ Σ_{j < null} ((T − 1) log η + log T)                  (J5)
//! ```
//!
//! (log det A_j by the LDLᵀ recursion, O(T) per j; for γ_j = 0, A_j = ηL, whose
//! non-zero eigenvalues multiply to η^{T−1}·T); for equal α_t it is (J3). After the
//! search with one α, a coordinate search over every α_t, β and η. This is the model
//! comparison per instant: an α_t at the top of its range means the evidence prefers
//! instant t rigid (to within `10^−(range top)` of the deformation modes' weight), and
//! [`JointFit::rigid_instants`] says so; [`JointFit::rigid`] when every instant is.
//!
//! **Finite rigid motion per instant (moving frames).** The null space of G holds the
//! *linearised* rigid motions: a rotation by ψ moves a point at distance r off its
//! circle by ≈ rψ²/2, which (J1) can follow only by straining the ear (0.44 mm at
//! r = 20 mm for a 12° tilt). [`fit_cycle_moving`] therefore gives each instant a proper
//! rigid motion `Q_t(x) = R_t x + τ_t` and reads (J1) in the moving frames:
//!
//! ```text
//! x + D_t = Q_t(x + P_t y_t) + e_t,   i.e.   D'_t = R_tᵀ(x + D_t − τ_t) − x = P_t y_t + R_tᵀe_t,
//! Σ'_t = R_tᵀ Σ_t R_t                                                                   (J4)
//! ```
//!
//! with `y_t` the deformation (and residual motion) in the frame of `Q_t`. For a given
//! `Q` the change of coordinates is a rotation and shift of each observation, so the
//! Gaussian likelihood, and with it (J3) of the moved data, is that of the model (J4):
//! the evidences of different `Q` compare the same data. `Q` is found by fixed-point
//! passes: `Q_t ← Q_t ∘ K_t` with `K_t` the proper rigid motion that best maps the
//! landmarks `x` onto the fitted `x + y_t` (all l, unweighted Kabsch), then (J1) on the
//! moved data with (α, β, η) searched again from the previous choice; pass 0 is the
//! linearised fit (`Q = I`). The passes stop when `K` moves no landmark by more than
//! `tolerance_m` or after `max_passes`, and the pass with the largest evidence is kept,
//! so the linearised fit stays the answer where the data prefer it.

use super::FitError;
use crate::error::{DeformError, Result};
use crate::registration::{kabsch, RigidTransform};
use crate::smallmat::{add, dist, mul, mul_v, sub, transpose, M3, V3};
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
    /// One strain-energy weight α_t per instant, each chosen by the evidence (J5;
    /// default `true`); `false`: one α shared by the cycle (J1).
    pub per_instant_alpha: bool,
    /// The least rise of log Z (J3), nats, for which the search moves (default 10⁻⁴).
    /// Smaller gains are statistically void (a Bayes factor of 1.0001) and, where the
    /// evidence is flat in some α_t (an instant with no strain in its data), of the
    /// order of log Z's rounding, which differs between CPUs; moving on them made the
    /// chosen α_t depend on the machine.
    pub min_gain: f64,
}

impl Default for JointParams {
    fn default() -> Self {
        JointParams {
            log10_range: [-6.0, 8.0],
            grid_step: 2.0,
            tolerance: 0.02,
            null_dim: 6,
            par: Par::Seq,
            per_instant_alpha: true,
            min_gain: 1e-4,
        }
    }
}

/// Result of [`fit_cycle`].
#[derive(Clone, Debug)]
pub struct JointFit {
    /// The geometric mean of the α_t (units of G⁻¹·Σ⁻¹, i.e. absolute; the shared α
    /// when `per_instant_alpha` is off).
    pub alpha: f64,
    /// α_t of each instant (J5).
    pub alphas: Vec<f64>,
    /// Chosen β (units of α).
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
    /// Every α_t at the top of its range: the data do not support a deformation at any
    /// instant (the rigid fit).
    pub rigid: bool,
    /// Per instant: α_t at the top of its range, the evidence prefers that instant rigid
    /// (to within `10^−(range top)` of the deformation modes' weight).
    pub rigid_instants: Vec<bool>,
    /// β or η at an end of its range, or an α_t at the bottom of its range (the range,
    /// not the data, bounded it; α_t at the top is the rigid choice).
    pub at_range_end: bool,
    /// Evaluations of (J3).
    pub evaluations: usize,
    /// The choice in the search's coordinates: `log₁₀(α_t/α₀)` per instant, then
    /// `log₁₀(β/α₀)`, `log₁₀(η/η₀)`.
    pub decades: Vec<f64>,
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

    fn solve(&self, alphas: &[f64], beta: f64, eta: f64) -> Result<Solved> {
        let (t_n, m) = (self.w.len(), self.m());
        let mut l_blocks: Vec<Mat<f64>> = Vec::with_capacity(t_n);
        // X_t = L_t⁻¹ M_t,t+1 = −β L_t⁻¹ G
        let mut x_blocks: Vec<Mat<f64>> = Vec::with_capacity(t_n);
        let mut log_det = 0.0;
        for t in 0..t_n {
            let deg = (t > 0) as usize + (t + 1 < t_n) as usize;
            let alpha = alphas[t];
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

    /// log Z of (J3) and the solution, for one α per instant (J5).
    fn evidence(&self, alphas: &[f64], beta: f64, eta: f64) -> Result<(f64, Solved)> {
        let s = self.solve(alphas, beta, eta)?;
        let t_n = self.w.len();
        // J(Y*) = ½DᵀWD − ½bᵀY*.
        let j_min = self.data_energy - 0.5 * s.by;
        // log det′ Q: in G's eigenbasis Q is, per γ_j, the T × T tridiagonal
        // A_j = γ_j diag(α) + (βγ_j + η) L. For γ_j = 0 (j < null) A_j = ηL, whose
        // non-zero eigenvalues multiply to η^{T−1}·T (the chain's spanning trees times T);
        // otherwise log det A_j by the LDLᵀ recursion.
        let mut prior = 0.0;
        for (j, &gam) in self.gamma.iter().enumerate() {
            if j < self.null_dim {
                if t_n > 1 {
                    prior += (t_n - 1) as f64 * eta.ln() + (t_n as f64).ln();
                }
                continue;
            }
            let cj = beta * gam + eta;
            let mut d_prev = 0.0;
            for t in 0..t_n {
                let deg = (t > 0) as usize + (t + 1 < t_n) as usize;
                let diag = alphas[t] * gam + cj * deg as f64;
                let d = if t == 0 {
                    diag
                } else {
                    diag - cj * cj / d_prev
                };
                prior += d.ln();
                d_prev = d;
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
    fit_cycle_from(g_mat, c, frames, params, None)
}

/// [`fit_cycle`], the search started at `start` (decades, as [`JointFit::decades`]) when
/// given: only the compass search, from a step of `grid_step / 4` (a warm start from a
/// nearby problem, [`fit_cycle_moving`]).
fn fit_cycle_from(
    g_mat: &[f64],
    c: f64,
    frames: &[JointFrame],
    params: &JointParams,
    start: Option<&[f64]>,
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
        && params.min_gain >= 0.0
        && params.min_gain.is_finite()
        && params.null_dim < m;
    if !valid {
        return Err(DeformError::Invalid(format!(
            "joint fit: need a range lo < hi (got {lo}, {hi}), grid step and tolerance > 0 \
             (got {}, {}), a finite least gain ≥ 0 (got {}) and a null space smaller than \
             {m} (got {})",
            params.grid_step, params.tolerance, params.min_gain, params.null_dim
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
    let t_n = frames.len();
    let eta0 = weight_sum / weight_count as f64;
    // Parameters in decades: p = [log₁₀(α_0/α₀) … log₁₀(α_{T−1}/α₀), log₁₀(β/α₀),
    // log₁₀(η/η₀)]; a single instant has no steps, so β = η = 0 there.
    let values = |p: &[f64]| -> (Vec<f64>, f64, f64) {
        let alphas = p[..t_n].iter().map(|v| alpha0 * 10f64.powf(*v)).collect();
        if single {
            (alphas, 0.0, 0.0)
        } else {
            (
                alphas,
                alpha0 * 10f64.powf(p[t_n]),
                eta0 * 10f64.powf(p[t_n + 1]),
            )
        }
    };
    let mut evaluations = 0usize;
    let mut eval = |p: &[f64]| -> Result<f64> {
        evaluations += 1;
        let (a, b, e) = values(p);
        Ok(problem.evidence(&a, b, e)?.0)
    };
    let n_p = t_n + 2;
    // Search directions: the shared α (all α_t together), or each α_t; then β and η.
    let shared_dirs: Vec<Vec<usize>> = if single {
        vec![vec![0]]
    } else {
        vec![(0..t_n).collect(), vec![t_n], vec![t_n + 1]]
    };
    let instant_dirs: Vec<Vec<usize>> = if single {
        vec![vec![0]]
    } else {
        (0..n_p).map(|k| vec![k]).collect()
    };
    let (tolerance, lo_hi, max_step) = (params.tolerance, (lo, hi), params.grid_step);
    // A point replaces the best only if it raises (J3) by more than `min_gain`: on ties
    // the point found first stays, whatever the rounding.
    let gain = params.min_gain;
    // Coordinate search with one step per direction: a step that raises (J3) is taken
    // and doubled (at most `grid_step`), one that does not (either sign) is halved; the
    // search stops when every step is below `tolerance`.
    let compass = |eval: &mut dyn FnMut(&[f64]) -> Result<f64>,
                   best: &mut (f64, Vec<f64>),
                   dirs: &[Vec<usize>],
                   step: f64|
     -> Result<()> {
        let (lo, hi) = lo_hi;
        let mut steps = vec![step; dirs.len()];
        while steps.iter().any(|&h| h >= tolerance) {
            for (dir, h) in dirs.iter().zip(steps.iter_mut()) {
                if *h < tolerance {
                    continue;
                }
                let mut moved = false;
                for sign in [1.0, -1.0] {
                    let mut p = best.1.clone();
                    for &k in dir {
                        p[k] = (p[k] + sign * *h).clamp(lo, hi);
                    }
                    if p == best.1 {
                        continue;
                    }
                    let z = eval(&p)?;
                    if z > best.0 + gain {
                        *best = (z, p);
                        moved = true;
                        break;
                    }
                }
                *h = if moved {
                    (2.0 * *h).min(max_step)
                } else {
                    0.5 * *h
                };
            }
        }
        Ok(())
    };
    let steps = ((hi - lo) / params.grid_step).round().max(1.0) as usize;
    let axis: Vec<f64> = (0..=steps)
        .map(|i| lo + (hi - lo) * i as f64 / steps as f64)
        .collect();
    let point = |a: f64, b: f64, e: f64| -> Vec<f64> {
        let mut p = vec![a; n_p];
        p[t_n] = b;
        p[t_n + 1] = e;
        p
    };
    let mut best = (f64::NEG_INFINITY, point(lo, lo, lo));
    match start {
        Some(p0) => {
            // A warm start: compass search from there (per instant if asked).
            let p: Vec<f64> = p0.iter().map(|v| v.clamp(lo, hi)).collect();
            best = (eval(&p)?, p);
            let dirs = if params.per_instant_alpha {
                &instant_dirs
            } else {
                &shared_dirs
            };
            compass(&mut eval, &mut best, dirs, 0.25 * params.grid_step)?;
        }
        None => {
            // 1. Grid over (α, β) at the lowest η; 2. grid over η there; 3. compass
            // search with one α; 4. per instant, a compass search over every α_t.
            for &a in &axis {
                for &b in if single { &axis[..1] } else { &axis[..] } {
                    let p = point(a, b, lo);
                    let z = eval(&p)?;
                    if z > best.0 + gain {
                        best = (z, p);
                    }
                }
            }
            if !single {
                for &e in &axis[1..] {
                    let mut p = best.1.clone();
                    p[t_n + 1] = e;
                    let z = eval(&p)?;
                    if z > best.0 + gain {
                        best = (z, p);
                    }
                }
            }
            compass(&mut eval, &mut best, &shared_dirs, 0.5 * params.grid_step)?;
            if params.per_instant_alpha && !single {
                compass(&mut eval, &mut best, &instant_dirs, 0.25 * params.grid_step)?;
            }
        }
    }
    let (alphas, beta, eta) = values(&best.1);
    let (log_evidence, solved) = problem.evidence(&alphas, beta, eta)?;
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
    let rigid_instants: Vec<bool> = best.1[..t_n].iter().map(|&v| v >= hi - edge).collect();
    let at_end = |v: f64| v <= lo + edge || v >= hi - edge;
    let alpha = (alphas.iter().map(|a| a.ln()).sum::<f64>() / t_n as f64).exp();
    Ok(JointFit {
        alpha,
        alphas,
        beta,
        eta,
        alpha0,
        log_evidence,
        y: solved.y,
        g: gc,
        rigid: rigid_instants.iter().all(|&r| r),
        rigid_instants,
        at_range_end: (!single && (at_end(best.1[t_n]) || at_end(best.1[t_n + 1])))
            || best.1[..t_n].iter().any(|&v| v <= lo + edge),
        evaluations: evaluations + 1,
        decades: best.1,
    })
}

/// Parameters of [`fit_cycle_moving`]. `Default` is the documented default.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MovingParams {
    /// The search of each pass (default [`JointParams::default`]).
    pub joint: JointParams,
    /// Passes after the linearised one (default 3).
    pub max_passes: usize,
    /// Stop when a pass's rigid update moves no landmark by more than this, m
    /// (default 10⁻⁶, far below the stereo noise).
    pub tolerance_m: f64,
}

impl Default for MovingParams {
    fn default() -> Self {
        MovingParams {
            joint: JointParams::default(),
            max_passes: 3,
            tolerance_m: 1e-6,
        }
    }
}

/// Result of [`fit_cycle_moving`].
#[derive(Clone, Debug)]
pub struct MovingFit {
    /// The kept pass's joint fit; its `y` and `g` are in the moving frames.
    pub fit: JointFit,
    /// `Q_t` of each instant (J4): the fitted shape of instant t is `Q_t(X + Φ g_t)`.
    pub motions: Vec<RigidTransform>,
    /// log Z (J3) of the linearised fit (pass 0, `Q = I`).
    pub log_evidence_linearised: f64,
    /// The pass kept (0: the linearised fit) and the passes made after pass 0.
    pub kept_pass: usize,
    pub passes: usize,
    /// The last rigid update moved no landmark by more than `tolerance_m`.
    pub converged: bool,
}

/// `a ∘ b`: x ↦ a(b(x)) (both rigid).
fn compose(a: &RigidTransform, b: &RigidTransform) -> RigidTransform {
    RigidTransform {
        rotation: mul(&a.rotation, &b.rotation),
        translation: add(mul_v(&a.rotation, b.translation), a.translation),
        scale: 1.0,
    }
}

/// The observations of one instant in the moving frame of `q` (J4).
fn to_moving(f: &JointFrame, q: &RigidTransform, points: &[V3]) -> JointFrame {
    let rt = transpose(&q.rotation);
    let mut d = Vec::with_capacity(f.d.len());
    for (k, &r) in f.seen.iter().enumerate() {
        let x = points[r];
        let seen_at = add(x, [f.d[3 * k], f.d[3 * k + 1], f.d[3 * k + 2]]);
        d.extend_from_slice(&sub(mul_v(&rt, sub(seen_at, q.translation)), x));
    }
    let covariances = f
        .covariances
        .iter()
        .map(|c| mul(&rt, &mul(c, &q.rotation)))
        .collect();
    JointFrame {
        seen: f.seen.clone(),
        d,
        covariances,
    }
}

/// The joint fit of a cycle with a finite rigid motion per instant (module doc, J4).
/// `points` are the l landmark positions of the landmark space (CT frame, metres, in its
/// order), the rest as [`fit_cycle`].
pub fn fit_cycle_moving(
    g_mat: &[f64],
    c: f64,
    points: &[V3],
    frames: &[JointFrame],
    params: &MovingParams,
) -> Result<MovingFit> {
    let l = points.len();
    if g_mat.len() != 9 * l * l {
        return Err(FitError::DimensionMismatch {
            what: "joint fit (moving frames): landmark stiffness G for the landmark points".into(),
            expected: 9 * l * l,
            got: g_mat.len(),
        }
        .into());
    }
    if !(params.tolerance_m > 0.0 && params.tolerance_m.is_finite()) {
        return Err(DeformError::Invalid(format!(
            "joint fit (moving frames): tolerance_m must be > 0, got {}",
            params.tolerance_m
        )));
    }
    let mut fit = fit_cycle(g_mat, c, frames, &params.joint)?;
    let log_evidence_linearised = fit.log_evidence;
    let mut motions = vec![RigidTransform::identity(); frames.len()];
    let mut kept = (fit.clone(), motions.clone(), 0usize);
    let (mut passes, mut converged) = (0usize, false);
    loop {
        let mut moved = 0.0f64;
        for (q, y) in motions.iter_mut().zip(&fit.y) {
            let fitted: Vec<V3> = points
                .iter()
                .enumerate()
                .map(|(r, x)| add(*x, [y[3 * r], y[3 * r + 1], y[3 * r + 2]]))
                .collect();
            let k = kabsch(points, &fitted)?;
            moved = points
                .iter()
                .map(|x| dist(k.apply(*x), *x))
                .fold(moved, f64::max);
            *q = compose(q, &k);
        }
        if moved <= params.tolerance_m {
            converged = true;
            break;
        }
        if passes == params.max_passes {
            break;
        }
        let moving: Vec<JointFrame> = frames
            .iter()
            .zip(&motions)
            .map(|(f, q)| to_moving(f, q, points))
            .collect();
        fit = fit_cycle_from(g_mat, c, &moving, &params.joint, Some(&fit.decades))?;
        passes += 1;
        if fit.log_evidence > kept.0.log_evidence + params.joint.min_gain {
            kept = (fit.clone(), motions.clone(), passes);
        }
    }
    let (fit, motions, kept_pass) = kept;
    Ok(MovingFit {
        fit,
        motions,
        log_evidence_linearised,
        kept_pass,
        passes,
        converged,
    })
}

/// Solves (J2) for given α_t (one per instant), β, η without the evidence search (for
/// tests and reports): the landmark displacements y_t of all landmarks and log Z (J3).
pub fn solve_cycle(
    g_mat: &[f64],
    frames: &[JointFrame],
    alphas: &[f64],
    [beta, eta]: [f64; 2],
    null_dim: usize,
) -> Result<(Vec<Vec<f64>>, f64)> {
    if alphas.len() != frames.len() {
        return Err(FitError::DimensionMismatch {
            what: "joint fit: one α per instant".into(),
            expected: frames.len(),
            got: alphas.len(),
        }
        .into());
    }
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
    let (z, s) = problem.evidence(alphas, beta, eta)?;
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
        alphas: &[f64],
        [beta, eta]: [f64; 2],
    ) -> (Mat<f64>, Vec<f64>) {
        let m = (g.len() as f64).sqrt() as usize;
        let t_n = frames.len();
        let n = t_n * m;
        let mut big = Mat::<f64>::zeros(n, n);
        let mut rhs = vec![0.0; n];
        for t in 0..t_n {
            let deg = (t > 0) as usize + (t + 1 < t_n) as usize;
            let alpha = alphas[t];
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
        let alphas = [0.7, 0.2, 1.9, 0.05];
        let (y, _) = solve_cycle(&g, &frames, &alphas, [2.3, 0.4], 6).unwrap();
        let (big, rhs) = dense(&g, &frames, &alphas, [2.3, 0.4]);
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
        let dense_loglik = |alphas: &[f64], [beta, eta]: [f64; 2]| {
            // Prior covariance Q⁻¹ with Q = I⊗αG + L⊗(βG + ηI), formed directly.
            let n = t_n * m;
            let mut q = Mat::<f64>::zeros(n, n);
            for t in 0..t_n {
                let deg = (t > 0) as usize + (t + 1 < t_n) as usize;
                let alpha = alphas[t];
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
        // One α shared, then one per instant (J5).
        let cases: [([f64; 3], [f64; 2]); 5] = [
            ([0.5; 3], [0.1, 0.3]),
            ([3.0; 3], [7.0, 0.01]),
            ([0.05; 3], [20.0, 2.0]),
            ([0.5, 4.0, 0.02], [0.1, 0.3]),
            ([30.0, 0.2, 1.0], [2.0, 0.05]),
        ];
        let diffs: Vec<f64> = cases
            .iter()
            .map(|(a, p)| {
                let (_, z) = solve_cycle(&g, &frames, a, *p, 0).unwrap();
                z - dense_loglik(a, *p)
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
        for per_instant_alpha in [false, true] {
            let params = JointParams {
                per_instant_alpha,
                ..JointParams::default()
            };
            let fit = fit_cycle(&g, 1.0, &frames, &params).unwrap();
            let (_, z) = solve_cycle(&g, &frames, &fit.alphas, [fit.beta, fit.eta], 6).unwrap();
            assert!((z - fit.log_evidence).abs() < 1e-9 * z.abs().max(1.0));
            // Neighbours: every α_t (all together when shared), β and η by ±20 %.
            let mut dirs: Vec<Vec<usize>> = if per_instant_alpha {
                (0..frames.len()).map(|t| vec![t]).collect()
            } else {
                vec![(0..frames.len()).collect()]
            };
            dirs.push(vec![frames.len()]);
            dirs.push(vec![frames.len() + 1]);
            let [lo, hi] = params.log10_range;
            for dir in &dirs {
                // Only neighbours inside the search range (an α_t at an end stays there).
                let inside = dir
                    .iter()
                    .all(|&k| fit.decades[k] > lo + 0.1 && fit.decades[k] < hi - 0.1);
                if !inside {
                    continue;
                }
                for f in [1.2, 1.0 / 1.2] {
                    let (mut a, mut p) = (fit.alphas.clone(), [fit.beta, fit.eta]);
                    for &k in dir {
                        if k < a.len() {
                            a[k] *= f;
                        } else {
                            p[k - a.len()] *= f;
                        }
                    }
                    let (_, zz) = solve_cycle(&g, &frames, &a, p, 6).unwrap();
                    // The search moves only on gains above `min_gain`; and with every
                    // α_t near the rigid end the evidence is flat in β to ~1e-9
                    // relative, below the compass's 0.02-decade step.
                    assert!(
                        zz <= fit.log_evidence
                            + params.min_gain
                            + 1e-7 * fit.log_evidence.abs().max(1.0),
                        "a neighbour has higher evidence (per instant: {per_instant_alpha}): {zz} > {} at {dir:?}, decades {:?}", fit.log_evidence, fit.decades
                    );
                }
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
    /// The landmark stiffness of a complete spring network on `points` (energy
    /// ½ Σ_{i<j} (e_ij·(u_i − u_j))², e_ij the unit vector from i to j): symmetric PSD
    /// with exactly the 6 linearised rigid motions as null space (non-coplanar points).
    fn spring_stiffness(points: &[V3]) -> Vec<f64> {
        let l = points.len();
        let m = 3 * l;
        let mut g = vec![0.0; m * m];
        for i in 0..l {
            for j in i + 1..l {
                let d = sub(points[j], points[i]);
                let n = crate::smallmat::norm(d);
                let e = [d[0] / n, d[1] / n, d[2] / n];
                for a in 0..3 {
                    for b in 0..3 {
                        let k = e[a] * e[b];
                        g[(3 * i + a) * m + 3 * i + b] += k;
                        g[(3 * j + a) * m + 3 * j + b] += k;
                        g[(3 * i + a) * m + 3 * j + b] -= k;
                        g[(3 * j + a) * m + 3 * i + b] -= k;
                    }
                }
            }
        }
        g
    }

    /// A cycle that is a pure finite rotation (up to 30°) of 10 landmarks, every one seen,
    /// with small isotropic noise. The linearised fit must strain the landmarks to follow
    /// a finite rotation (its error grows as rψ²/2); the moving-frame fit (J4) recovers
    /// each instant's rotation, fits the landmarks to the noise level, and its evidence
    /// is the larger.
    #[test]
    fn moving_frames_follow_a_finite_rotation_that_the_linearised_fit_strains_for() {
        let mut state = 17u64;
        let mut rnd = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let points: Vec<V3> = (0..10).map(|_| [rnd(), rnd(), rnd()]).collect();
        let g = spring_stiffness(&points);
        let sigma = 1e-3;
        let t_n = 5;
        let truth: Vec<RigidTransform> = (0..t_n)
            .map(|t| {
                let psi =
                    30f64.to_radians() * (std::f64::consts::PI * t as f64 / 4.0).sin().powi(2);
                RigidTransform {
                    rotation: crate::smallmat::rodrigues([0.0, psi, 0.0]),
                    translation: [0.1 * psi, 0.0, 0.0],
                    scale: 1.0,
                }
            })
            .collect();
        let frames: Vec<JointFrame> = truth
            .iter()
            .map(|q| {
                let d = points
                    .iter()
                    .flat_map(|x| {
                        let p = q.apply(*x);
                        [0, 1, 2].map(|a| p[a] - x[a] + sigma * 3f64.sqrt() * 2.0 * rnd())
                    })
                    .collect();
                JointFrame {
                    seen: (0..points.len()).collect(),
                    d,
                    covariances: vec![
                        [
                            [sigma * sigma, 0.0, 0.0],
                            [0.0, sigma * sigma, 0.0],
                            [0.0, 0.0, sigma * sigma]
                        ];
                        points.len()
                    ],
                }
            })
            .collect();
        let rms_to_truth = |shape: &dyn Fn(usize, usize) -> V3| -> f64 {
            let mut s = 0.0;
            for (t, q) in truth.iter().enumerate() {
                for (r, x) in points.iter().enumerate() {
                    s += dist(shape(t, r), q.apply(*x)).powi(2);
                }
            }
            (s / (t_n * points.len()) as f64).sqrt()
        };
        let lin = fit_cycle(&g, 1.0, &frames, &JointParams::default()).unwrap();
        let lin_err = rms_to_truth(&|t, r| {
            let y = &lin.y[t];
            add(points[r], [y[3 * r], y[3 * r + 1], y[3 * r + 2]])
        });
        let mov = fit_cycle_moving(&g, 1.0, &points, &frames, &MovingParams::default()).unwrap();
        let mov_err = rms_to_truth(&|t, r| {
            let y = &mov.fit.y[t];
            mov.motions[t].apply(add(points[r], [y[3 * r], y[3 * r + 1], y[3 * r + 2]]))
        });
        assert!(mov.kept_pass > 0 && mov.converged, "{mov:?}");
        assert!(
            mov.fit.log_evidence > mov.log_evidence_linearised + 10.0,
            "log Z moving {} against linearised {}",
            mov.fit.log_evidence,
            mov.log_evidence_linearised
        );
        // Noise level: σ per coordinate, so √3 σ per point before any averaging.
        assert!(
            mov_err < sigma * 3f64.sqrt(),
            "moving-frame error {mov_err:e}"
        );
        assert!(
            lin_err > mov_err,
            "linearised {lin_err:e}, moving {mov_err:e}"
        );
        // The linearised fit follows the finite rotation by straining; the moving-frame
        // fit's instants are (nearly) unstrained.
        let strain = |y: &[Vec<f64>]| -> f64 {
            let m = 3 * points.len();
            y.iter()
                .map(|y| {
                    (0..m)
                        .map(|i| y[i] * (0..m).map(|j| g[i * m + j] * y[j]).sum::<f64>())
                        .sum::<f64>()
                })
                .sum()
        };
        let (s_lin, s_mov) = (strain(&lin.y), strain(&mov.fit.y));
        assert!(
            s_mov < 0.1 * s_lin,
            "strain energy: moving {s_mov:e}, linearised {s_lin:e}"
        );
        for (q, t) in mov.motions.iter().zip(&truth) {
            let w = crate::smallmat::rodrigues_inv(&mul(&transpose(&t.rotation), &q.rotation));
            assert!(crate::smallmat::norm(w) < 3e-3, "rotation error {w:?}");
        }
    }
}
