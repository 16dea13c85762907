//! The prepared θ sweep: one (θ, frame) evaluation in two 3l × 3l mat-vecs, on all the
//! landmarks of a [`LandmarkSpace`] or on any subset of them.
//!
//! **All landmarks.** With `HU = y`, eliminating `g` from `U = Φg` gives the symmetric
//! landmark-space system `(G + ΘS) y = ΘSD`, `G = F⁻¹ − cI` (positive semi-definite,
//! null space = the rigid modes at the landmarks), and then `g = ΘS(D − y) + c y`.
//! With the block Cholesky `S = LLᵀ` and the eigen-decomposition
//! `L⁻¹GL⁻ᵀ = V diag(μ) Vᵀ`:
//!
//! ```text
//! z = Θ (diag(μ) + ΘI)⁻¹ Vᵀ Lᵀ D,   y = L⁻ᵀ V z,   ½UᵀKU = ½ yᵀGy = ½ Σ_k μ_k z_k²
//! ```
//!
//! The 6 smallest μ are the rigid modes and are set to exactly 0 (they are 0 in exact
//! arithmetic).
//!
//! **A subset of the landmarks** (a video frame sees only some of them). The fit to the
//! seen landmarks `s` minimises `½UᵀKU + ½Θ(H_sU − D)ᵀS(H_sU − D)`. Its minimiser has
//! `KU ∈ range(H_sᵀ) ⊂ range(Hᵀ)`, so `K₀U = KU + cHᵀHU ∈ range(Hᵀ)` and `U = Φg`
//! still: the operator built on *all* landmarks serves every subset exactly, and a
//! cycle needs one Cholesky however its frames' landmark sets differ. In landmark
//! space the strain energy is `½yᵀGy` over all landmark displacements `y = HU`;
//! minimising over the unseen ones `y_u` gives
//!
//! ```text
//! y_u = E y_s,   E = −G_uu⁻¹ G_us,    G̃ = G_ss − G_su G_uu⁻¹ G_us   (Schur complement)
//! ```
//!
//! and the seen ones solve `(G̃ + ΘS) y_s = ΘSD`, the system above with `G̃` for `G`.
//! Then `g = ΘS̄(D̄ − y) + c y` with `S̄` zero on the unseen landmarks, i.e.
//! `g_s = ΘS(D − y_s) + c y_s`, `g_u = c y_u`. `G_uu` is positive definite when the
//! seen landmarks are at least 3 and not collinear (a rigid motion that vanishes on
//! them vanishes everywhere), which is checked. Θ uses the seen count:
//! `Θ = θ·trace(K)/(n·l_s)` (eq. 3.26 with l = the landmarks of the fit).
//!
//! (A zero weight block in [`LandmarkSpace::solve`] would express the same fit, but the
//! sweep's `S = LLᵀ` needs S positive definite, and `I + (ΘS − cI)F` on an unseen block
//! is `I − cF`, whose conditioning depends on c; the Schur complement has neither
//! problem.)

use super::landmark_space::{ascending_eigen, LandmarkSpace, Workspace};
use super::{check_displacements, check_theta, FitError};
use crate::error::Result;
use crate::landmark_selection::{check_landmark_geometry, Weights};
use faer::Mat;

/// The weights of one frame on its landmarks, prepared for a fast θ sweep (module doc).
#[derive(Clone, Debug)]
pub struct SweepWeights {
    /// Landmarks of the space used by this fit (increasing) and the others.
    seen: Vec<usize>,
    unseen: Vec<usize>,
    /// `trace(K)/(n·l_s)`: Θ = θ · scale.
    scale: f64,
    /// Lower Cholesky factor L_r of each block S_r (seen landmarks).
    l_blocks: Vec<[[f64; 3]; 3]>,
    /// V, row-major m_s × m_s (m_s = 3 l_s).
    v: Vec<f64>,
    /// μ (rigid ones 0).
    mu: Vec<f64>,
    /// E = −G_uu⁻¹G_us, row-major (3 l_u) × m_s; empty when every landmark is seen.
    extension: Vec<f64>,
}

impl SweepWeights {
    /// The landmarks (indices into the landmark space) this fit uses.
    pub fn seen(&self) -> &[usize] {
        &self.seen
    }

    /// `trace(K)/(n·l_s)`: Θ = θ · theta_scale for this fit (eq. 3.26).
    pub fn theta_scale(&self) -> f64 {
        self.scale
    }

    /// The noise projections `p_k` of [`SweepWeights::influence_trace`] for the
    /// data covariances `cov` (one 3×3 block per seen landmark, m²).
    ///
    /// The fit maps the seen displacements to `y_s = A(Θ) D` with the influence matrix
    /// `A = L⁻ᵀ V Λ Vᵀ Lᵀ`, `Λ = diag(Θ/(μ_k + Θ))` (module doc), so
    /// `tr(AΣ) = Σ_k Λ_k p_k` with `p_k = [Vᵀ (LᵀΣL⁻ᵀ) V]_kk`; `LᵀΣL⁻ᵀ` is block
    /// diagonal, so each `p_k` costs 3 l_s block products.
    pub fn noise_projections(&self, cov: &[[[f64; 3]; 3]]) -> Result<Vec<f64>> {
        let ls = self.seen.len();
        if cov.len() != ls {
            return Err(FitError::DimensionMismatch {
                what: "covariance blocks".into(),
                expected: ls,
                got: cov.len(),
            }
            .into());
        }
        let ms = 3 * ls;
        // B_r = L_rᵀ Σ_r L_r⁻ᵀ.
        let blocks: Vec<[[f64; 3]; 3]> = self
            .l_blocks
            .iter()
            .zip(cov)
            .map(|(l, c)| {
                let linv = crate::landmark_selection::inverse3(l);
                let mut b = [[0.0; 3]; 3];
                for i in 0..3 {
                    for j in 0..3 {
                        b[i][j] = (0..3)
                            .flat_map(|p| (0..3).map(move |q| (p, q)))
                            .map(|(p, q)| l[p][i] * c[p][q] * linv[j][q])
                            .sum();
                    }
                }
                b
            })
            .collect();
        let mut p = vec![0.0; ms];
        for (r, b) in blocks.iter().enumerate() {
            for (k, pk) in p.iter_mut().enumerate() {
                let v = [0, 1, 2].map(|a| self.v[(3 * r + a) * ms + k]);
                *pk += (0..3)
                    .map(|i| v[i] * (0..3).map(|j| b[i][j] * v[j]).sum::<f64>())
                    .sum::<f64>();
            }
        }
        Ok(p)
    }

    /// `tr(A(θ)Σ) = Σ_k Θ/(μ_k + Θ) p_k` for projections from
    /// [`SweepWeights::noise_projections`]: the degrees of freedom the fit spends on
    /// the noise (the rigid modes, μ = 0, count in full).
    pub fn influence_trace(&self, theta: f64, projections: &[f64]) -> f64 {
        assert_eq!(
            projections.len(),
            self.mu.len(),
            "noise projections of another fit"
        );
        let big = theta * self.scale;
        self.mu
            .iter()
            .zip(projections)
            .map(|(&mu, &p)| split_fraction(mu, big).0 * p)
            .sum()
    }

    /// `tr(AΣ)` of the rigid fit (θ → 0): the noise projections of the rigid modes.
    pub fn influence_trace_rigid(&self, projections: &[f64]) -> f64 {
        assert_eq!(
            projections.len(),
            self.mu.len(),
            "noise projections of another fit"
        );
        self.mu
            .iter()
            .zip(projections)
            .map(|(&mu, &p)| split_fraction(mu, 0.0).0 * p)
            .sum()
    }
}

/// `(Θ/(μ + Θ), μ/(μ + Θ))`: the fraction of mode k the fit keeps and the fraction
/// left in the residual; at Θ = 0 a rigid mode (μ = 0) is kept whole (the limit).
fn split_fraction(mu: f64, big: f64) -> (f64, f64) {
    if mu == 0.0 {
        (1.0, 0.0)
    } else {
        (big / (mu + big), mu / (mu + big))
    }
}

/// The dofs (3r, 3r+1, 3r+2) of landmarks `r`.
fn dofs(landmarks: &[usize]) -> Vec<usize> {
    landmarks
        .iter()
        .flat_map(|&r| [3 * r, 3 * r + 1, 3 * r + 2])
        .collect()
}

impl LandmarkSpace {
    /// G = F⁻¹ − cI, row-major 3l × 3l.
    pub fn landmark_stiffness(&self) -> &[f64] {
        &self.g_mat
    }

    /// Prepares `S` for [`LandmarkSpace::evaluate_sweep`] on all landmarks (one
    /// 3l × 3l eigen-decomposition).
    pub fn prepare_weights(&self, s: &Weights) -> Result<SweepWeights> {
        let all: Vec<usize> = (0..self.l).collect();
        self.prepare_subset(&all, s)
    }

    /// Prepares a fit to the landmarks `seen` only (strictly increasing indices into
    /// this space's landmarks; `s` has one block per seen landmark): the Schur
    /// complement of the module doc, one LU of `G_uu` and one eigen-decomposition.
    pub fn prepare_subset(&self, seen: &[usize], s: &Weights) -> Result<SweepWeights> {
        crate::error::check_strictly_increasing("landmark subset: landmark", seen, self.l)?;
        let centres: Vec<[f64; 3]> = seen.iter().map(|&r| self.centres[r]).collect();
        check_landmark_geometry(&centres)?;
        s.check(seen.len())?;
        let unseen: Vec<usize> = (0..self.l)
            .filter(|r| seen.binary_search(r).is_err())
            .collect();
        let (sd, ud) = (dofs(seen), dofs(&unseen));
        let (m, ms, mu_len) = (3 * self.l, sd.len(), ud.len());
        let g = |i: usize, j: usize| self.g_mat[i * m + j];
        let mut g_tilde: Vec<f64> = sd
            .iter()
            .flat_map(|&i| sd.iter().map(move |&j| (i, j)))
            .map(|(i, j)| g(i, j))
            .collect();
        let mut extension = Vec::new();
        if mu_len > 0 {
            let guu = Mat::<f64>::from_fn(mu_len, mu_len, |i, j| g(ud[i], ud[j]));
            let gus = Mat::<f64>::from_fn(mu_len, ms, |i, j| g(ud[i], sd[j]));
            let x = crate::dense::lu_solve(guu.as_ref(), gus.as_ref());
            extension = vec![0.0; mu_len * ms];
            for k in 0..mu_len {
                for j in 0..ms {
                    let v = x[(k, j)];
                    if !v.is_finite() {
                        return Err(FitError::Factorization(
                            "landmark subset: the unseen landmarks' stiffness G_uu is singular"
                                .into(),
                        )
                        .into());
                    }
                    extension[k * ms + j] = -v;
                }
            }
            for (i, &gi) in sd.iter().enumerate() {
                for j in 0..ms {
                    let s: f64 = (0..mu_len).map(|k| g(gi, ud[k]) * x[(k, j)]).sum();
                    g_tilde[i * ms + j] -= s;
                }
            }
        }
        let l_blocks: Vec<[[f64; 3]; 3]> = (0..seen.len()).map(|r| chol3(&s.block(r))).collect();
        // A = L⁻¹ G̃ L⁻ᵀ: X = L⁻¹G̃ (block rows), A = L⁻¹Xᵀ (G̃ symmetric).
        let apply_linv = |x: &mut [f64]| {
            for (r, lb) in l_blocks.iter().enumerate() {
                for j in 0..ms {
                    let b = [
                        x[(3 * r) * ms + j],
                        x[(3 * r + 1) * ms + j],
                        x[(3 * r + 2) * ms + j],
                    ];
                    let y0 = b[0] / lb[0][0];
                    let y1 = (b[1] - lb[1][0] * y0) / lb[1][1];
                    let y2 = (b[2] - lb[2][0] * y0 - lb[2][1] * y1) / lb[2][2];
                    x[(3 * r) * ms + j] = y0;
                    x[(3 * r + 1) * ms + j] = y1;
                    x[(3 * r + 2) * ms + j] = y2;
                }
            }
        };
        apply_linv(&mut g_tilde);
        let mut xt = vec![0.0; ms * ms];
        for i in 0..ms {
            for j in 0..ms {
                xt[i * ms + j] = g_tilde[j * ms + i];
            }
        }
        apply_linv(&mut xt);
        let a = Mat::<f64>::from_fn(ms, ms, |i, j| 0.5 * (xt[i * ms + j] + xt[j * ms + i]));
        let (lam, v) = ascending_eigen(a, "L⁻¹G̃L⁻ᵀ")?;
        // The 6 smallest are the rigid modes (0 in exact arithmetic).
        let mu: Vec<f64> = lam
            .iter()
            .enumerate()
            .map(|(k, &l)| if k < 6 { 0.0 } else { l.max(0.0) })
            .collect();
        Ok(SweepWeights {
            seen: seen.to_vec(),
            unseen,
            scale: self.scale * self.l as f64 / seen.len() as f64,
            l_blocks,
            v,
            mu,
            extension,
        })
    }

    /// Fast (θ, frame) evaluation with prepared weights. `d` holds the displacements of
    /// the seen landmarks (3 l_s). Fills `ws.hu` (= HU at *all* landmarks) and `ws.g`
    /// (3l, so `U = Φg`) and returns the RMS over the seen landmarks and the strain
    /// energy. On all landmarks, the same result as [`LandmarkSpace::evaluate`].
    pub fn evaluate_sweep(
        &self,
        theta: f64,
        sw: &SweepWeights,
        d: &[f64],
        ws: &mut Workspace,
    ) -> Result<super::landmark_space::Evaluation> {
        check_theta(theta)?;
        self.evaluate_sweep_scaled(theta * sw.scale, sw, d, ws)
    }

    /// The limit θ → 0 of [`LandmarkSpace::evaluate_sweep`]: the rigid fit, the
    /// `S`-weighted least-squares rigid motion of the seen landmarks (only the rigid
    /// modes μ = 0 keep their component, `z_k = w_k`), zero strain energy,
    /// `g = c·y` (`U = Φg` is that rigid motion at every node). The same outputs as
    /// `evaluate_sweep`.
    pub fn evaluate_rigid(
        &self,
        sw: &SweepWeights,
        d: &[f64],
        ws: &mut Workspace,
    ) -> Result<super::landmark_space::Evaluation> {
        self.evaluate_sweep_scaled(0.0, sw, d, ws)
    }

    /// `evaluate_sweep` at Θ = `big` ≥ 0 (Θ = 0: the rigid limit).
    fn evaluate_sweep_scaled(
        &self,
        big: f64,
        sw: &SweepWeights,
        d: &[f64],
        ws: &mut Workspace,
    ) -> Result<super::landmark_space::Evaluation> {
        let ls = sw.seen.len();
        check_displacements(d, ls)?;
        let (m, ms) = (3 * self.l, 3 * ls);
        if sw.mu.len() != ms || sw.seen.len() + sw.unseen.len() != self.l {
            return Err(FitError::DimensionMismatch {
                what: "prepared weights".into(),
                expected: m,
                got: sw.mu.len(),
            }
            .into());
        }
        ws.ensure(m);
        // t = Lᵀ D
        for (r, lb) in sw.l_blocks.iter().enumerate() {
            for a in 0..3 {
                ws.sd[3 * r + a] = (a..3).map(|b| lb[b][a] * d[3 * r + b]).sum();
            }
        }
        // w = Vᵀ t
        ws.tmp[..ms].iter_mut().for_each(|v| *v = 0.0);
        for i in 0..ms {
            let ti = ws.sd[i];
            let row = &sw.v[i * ms..(i + 1) * ms];
            for (zk, vik) in ws.tmp[..ms].iter_mut().zip(row) {
                *zk += vik * ti;
            }
        }
        // z = Θw/(μ+Θ) and the residual part w − z = μw/(μ+Θ) (no cancellation at
        // large Θ).
        let mut energy = 0.0;
        for k in 0..ms {
            let w = ws.tmp[k];
            let (kept, left) = split_fraction(sw.mu[k], big);
            let z = w * kept;
            ws.a[k] = w * left;
            ws.tmp[k] = z;
            energy += sw.mu[k] * z * z;
        }
        // Lᵀy = Vz (into `local`) and Lᵀ(D − y) = V(w − z) (into `sd`)
        for i in 0..ms {
            let row = &sw.v[i * ms..(i + 1) * ms];
            ws.local[i] = row.iter().zip(&ws.tmp[..ms]).map(|(a, b)| a * b).sum();
            ws.sd[i] = row.iter().zip(&ws.a[..ms]).map(|(a, b)| a * b).sum();
        }
        // g_s = ΘS(D − y_s) + c y_s = Θ L (Lᵀ(D − y_s)) + c y_s; y_s = L⁻ᵀ(Lᵀy_s).
        let mut sq = 0.0;
        for (r, lb) in sw.l_blocks.iter().enumerate() {
            let t = [ws.sd[3 * r], ws.sd[3 * r + 1], ws.sd[3 * r + 2]];
            let b = [ws.local[3 * r], ws.local[3 * r + 1], ws.local[3 * r + 2]];
            let back = |b: [f64; 3]| {
                let y2 = b[2] / lb[2][2];
                let y1 = (b[1] - lb[2][1] * y2) / lb[1][1];
                let y0 = (b[0] - lb[1][0] * y1 - lb[2][0] * y2) / lb[0][0];
                [y0, y1, y2]
            };
            let y = back(b);
            let res = back(t);
            let q = sw.seen[r];
            for a in 0..3 {
                sq += res[a] * res[a];
                let lt: f64 = (0..=a).map(|p| lb[a][p] * t[p]).sum();
                ws.local[3 * r + a] = y[a];
                ws.hu[3 * q + a] = y[a];
                ws.g[3 * q + a] = big * lt + self.c * y[a];
            }
        }
        // Unseen landmarks: y_u = E y_s, g_u = c y_u.
        for (k, &q) in sw.unseen.iter().enumerate() {
            for a in 0..3 {
                let row = &sw.extension[(3 * k + a) * ms..(3 * k + a + 1) * ms];
                let y: f64 = row.iter().zip(&ws.local[..ms]).map(|(e, y)| e * y).sum();
                ws.hu[3 * q + a] = y;
                ws.g[3 * q + a] = self.c * y;
            }
        }
        Ok(super::landmark_space::Evaluation {
            rms_landmarks_m: (sq / ls as f64).sqrt(),
            strain_energy: 0.5 * energy,
        })
    }
}

/// Lower Cholesky factor of an SPD 3×3 block.
fn chol3(s: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let l00 = s[0][0].sqrt();
    let l10 = s[1][0] / l00;
    let l20 = s[2][0] / l00;
    let l11 = (s[1][1] - l10 * l10).sqrt();
    let l21 = (s[2][1] - l20 * l10) / l11;
    let l22 = (s[2][2] - l20 * l20 - l21 * l21).sqrt();
    [[l00, 0.0, 0.0], [l10, l11, 0.0], [l20, l21, l22]]
}
