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
//! (deg_t = number of neighbours of t in the chain), solved by block elimination in G's
//! eigenbasis, where the coupling blocks are diagonal (`evidence.rs`, E1–E2), in
//! `T·O((3l)³)`; a search step in one α_t costs one block factor (`twisted.rs`, T1). The
//! unseen landmarks of an instant are unknowns like the others (their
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

mod evidence;
mod moving;
mod search;
mod twisted;

pub use moving::{fit_cycle_moving, MovingFit, MovingParams};

use super::FitError;
use crate::error::Result;
use evidence::{Hyper, Problem};
use faer::{Mat, Par};

/// One instant of the cycle, as the joint fit sees it.
#[derive(Clone, Debug)]
pub struct JointFrame {
    /// Landmarks seen (strictly increasing indices into the landmark space, ≥ 3).
    pub seen: Vec<usize>,
    /// Their displacements (3 per seen landmark), metres.
    pub d: Vec<f64>,
    /// Their covariances (one 3×3 block per seen landmark, m², SPD).
    pub covariances: Vec<[[f64; 3]; 3]>,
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

/// Inverse of an SPD 3×3 block, or `None`.
fn inverse_spd3(c: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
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

/// The data side of (J2) for every instant, with the numbers the search needs.
struct DataTerms {
    /// `W_t = P_tᵀΣ_t⁻¹P_t` (m×m, nonzero on the seen landmarks' 3×3 blocks).
    w: Vec<Mat<f64>>,
    /// `b_t = P_tᵀΣ_t⁻¹D_t`.
    b: Vec<Vec<f64>>,
    /// `½ Σ_t D_tᵀΣ_t⁻¹D_t`, the data term of J at Y = 0.
    data_energy: f64,
    /// Mean diagonal weight of the data, `Σ diag(Σ⁻¹) / count` (α₀'s numerator).
    mean_weight: f64,
}

/// [`DataTerms`] of `frames` in landmark space of dimension `m`; a covariance that is
/// not positive definite is an error naming the instant and the landmark.
fn data_terms(m: usize, frames: &[JointFrame]) -> Result<DataTerms> {
    let mut w = Vec::with_capacity(frames.len());
    let mut b = Vec::with_capacity(frames.len());
    let mut data_energy = 0.0;
    let (mut weight_sum, mut weight_count) = (0.0, 0usize);
    for (t, f) in frames.iter().enumerate() {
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
    Ok(DataTerms {
        w,
        b,
        data_energy,
        mean_weight: weight_sum / weight_count as f64,
    })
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
    search::fit_cycle_from(g_mat, c, frames, params, None)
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
    let DataTerms {
        w, b, data_energy, ..
    } = data_terms(m, frames)?;
    let problem = Problem::new(&g, &w, &b, data_energy, null_dim, Par::Seq)?;
    let (z, y) = problem.solve(Hyper { alphas, beta, eta })?;
    Ok((y, z))
}

#[cfg(test)]
mod tests;
