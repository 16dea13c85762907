//! The landmark-space operator: an exact, cheap θ sweep (DESIGN.md, "The θ sweep is
//! almost free").
//!
//! `K` is singular (6 rigid modes), but with three non-collinear landmarks
//!
//! ```text
//! K₀ = K + c HᵀH,      c = c_factor · trace(K)/(n·l)   (default c_factor = 1)
//! ```
//!
//! is SPD: a rigid motion `r` has `Kr = 0` and `Hr ≠ 0`. We choose `c` equal to Θ at
//! θ = 1 (eq. 3.26), so that `K₀` has the conditioning of a typical fit matrix, and at
//! θ = 1 with `S = I` the correction below vanishes. Any `c > 0` gives the same result
//! in exact arithmetic.
//!
//! Built once per CT model and landmark set: one sparse Cholesky of `K₀` (ordering
//! from [`super::ordering`]), `Φ = K₀⁻¹Hᵀ` (3n × 3l, one block solve), `F = HΦ` (3l × 3l,
//! symmetric positive definite). For any (Θ, D, S), writing the fit matrix as
//! `K + ΘHᵀSH = K₀ + HᵀCH` with `C = ΘS − cI`, the Woodbury identity gives exactly
//!
//! ```text
//! U = Φ g,   g = (I + C F)⁻¹ Θ S D,   HU = F g
//! ```
//!
//! (from `K₀U + HᵀCHU = ΘHᵀSD` ⇒ `U = Φ(ΘSD − C·HU)`, so `U = Φg` with
//! `g = ΘSD − CFg`). The strain energy is a 3l-dimensional quadratic form too: with
//! `K₀Φ = Hᵀ`, `ΦᵀKΦ = ΦᵀK₀Φ − cΦᵀHᵀHΦ = F − cF²`, so
//!
//! ```text
//! ½ UᵀKU = ½ gᵀ (F − cF²) g,   and for any symmetric M:  UᵀMU = gᵀ (ΦᵀMΦ) g.
//! ```
//!
//! Per (θ, frame) the cost is forming `I + CF` (3·(3l)² flops), one dense LU
//! ((3l)³/3) and two mat-vecs — independent of the mesh size. Full `U` is formed only on
//!
//! Beside the operator: the exact rigid block of `F` and the landmark stiffness
//! (`rigid`), the projection `ΦᵀMΦ` of a mesh matrix (`projection`) and the small
//! dense kernels of the 3l-dimensional solve (`dense`).

mod dense;
mod projection;
mod rigid;

use super::cholesky::SparseCholesky;
use super::ordering::nested_dissection_dofs;
use super::penalty::upper_with_hts_h;
use super::{check_displacements, check_theta, theta_scale, FitError};
use crate::elasticity::SymCsc;
use crate::error::Result;
use crate::landmark_selection::{LandmarkSelection, Weights};
use crate::mesh::HexMesh;
use dense::{lu_solve_in_place, mat_vec};
use faer::{Mat, Par};
use rayon::prelude::*;
use rigid::{deflate_rigid, landmark_stiffness};

pub(in crate::fit) use dense::ascending_eigen;
pub use projection::quadratic_form;

/// Fill-reducing ordering for the Cholesky of `K₀`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Ordering {
    /// Geometric nested dissection on the voxel grid ([`super::ordering`]). Default.
    #[default]
    NestedDissection,
    /// faer's approximate minimum degree.
    Amd,
}

/// Parameters of [`LandmarkSpace::build`].
#[derive(Clone, Copy, Debug)]
pub struct LandmarkSpaceParams {
    /// `c = c_factor · trace(K)/(n·l)` (default 1; must be > 0).
    pub c_factor: f64,
    /// Ordering of the sparse Cholesky (default nested dissection).
    pub ordering: Ordering,
    /// Parallelism of the factorisation and block solve. The default, `Par::Seq`,
    /// factorises sequentially and solves the 3l columns in fixed blocks spread over
    /// the current rayon pool, so Φ and F are bit-identical for any thread count;
    /// `Par::rayon(t)` uses faer's parallel kernels, whose sums split into `t` parts
    /// (faster factorisation, last bits depend on `t`).
    pub par: Par,
}

impl Default for LandmarkSpaceParams {
    fn default() -> Self {
        LandmarkSpaceParams {
            c_factor: 1.0,
            ordering: Ordering::NestedDissection,
            par: Par::Seq,
        }
    }
}

/// Sizes of the build, for reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BuildInfo {
    /// Dofs (3n).
    pub dofs: usize,
    /// Landmarks l.
    pub landmarks: usize,
    /// Stored values of the Cholesky factor of K₀.
    pub factor_len: usize,
    /// Seconds in the sparse factorisation (symbolic + numeric).
    pub factor_s: f64,
    /// Seconds in the 3l-column block solve and forming F.
    pub solve_s: f64,
}

/// The operator of the module doc: Φ, F, F − cF², c and the θ scale.
#[derive(Debug)]
pub struct LandmarkSpace {
    phi: Mat<f64>,
    /// F = HΦ, row-major m×m (m = 3l), symmetrised.
    f: Vec<f64>,
    /// F − cF², row-major.
    energy: Vec<f64>,
    /// G = F⁻¹ − cI (landmark-space stiffness, PSD, null space = HR), row-major.
    pub(super) g_mat: Vec<f64>,
    pub(super) c: f64,
    pub(super) scale: f64,
    pub(super) l: usize,
    /// Landmark element centres, metres (for the geometry check of landmark subsets).
    pub(super) centres: Vec<[f64; 3]>,
    info: BuildInfo,
}

/// A solution in landmark space: `U = Φg`, `HU = Fg`.
#[derive(Clone, Debug, PartialEq)]
pub struct LandmarkFit {
    /// The coefficients g (3l).
    pub g: Vec<f64>,
    /// The model landmark displacements HU (3l).
    pub hu: Vec<f64>,
}

/// Cheap per-(θ, frame) quality numbers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evaluation {
    /// `sqrt(Σ_r |(HU − D)_r|² / l)`, metres: RMS landmark mismatch.
    pub rms_landmarks_m: f64,
    /// Strain energy `½ UᵀKU`.
    pub strain_energy: f64,
}

/// Scratch reused across θ values and frames (no allocation per evaluation).
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    pub(super) a: Vec<f64>,
    piv: Vec<usize>,
    pub(super) sd: Vec<f64>,
    /// g of the last solve.
    pub g: Vec<f64>,
    /// HU of the last solve.
    pub hu: Vec<f64>,
    pub(super) tmp: Vec<f64>,
    pub(super) local: Vec<f64>,
}

impl Workspace {
    pub(super) fn ensure(&mut self, m: usize) {
        if self.g.len() != m {
            self.a = vec![0.0; m * m];
            self.piv = vec![0; m];
            self.sd = vec![0.0; m];
            self.g = vec![0.0; m];
            self.hu = vec![0.0; m];
            self.tmp = vec![0.0; m];
            self.local = vec![0.0; m];
        }
    }
}

impl LandmarkSpace {
    /// Builds the operator for stiffness `k` of `mesh` and landmarks `h`.
    pub fn build(
        mesh: &HexMesh,
        k: &SymCsc,
        h: &LandmarkSelection,
        params: LandmarkSpaceParams,
    ) -> Result<Self> {
        let l = h.len();
        if l < 3 {
            return Err(FitError::TooFewLandmarks { count: l }.into());
        }
        if k.n != 3 * mesh.node_count() || h.node_count != mesh.node_count() {
            return Err(FitError::DimensionMismatch {
                what: "stiffness / landmark selection vs mesh dofs".into(),
                expected: 3 * mesh.node_count(),
                got: k.n,
            }
            .into());
        }
        if !(params.c_factor.is_finite() && params.c_factor > 0.0) {
            return Err(crate::DeformError::OutOfRange {
                what: "landmark space: c_factor",
                value: params.c_factor,
                expected: "positive and finite",
            });
        }
        let scale = theta_scale(k, l);
        let c = params.c_factor * scale;
        let t0 = std::time::Instant::now();
        let order = match params.ordering {
            Ordering::NestedDissection => Some(nested_dissection_dofs(mesh)),
            Ordering::Amd => None,
        };
        let k0_upper = upper_with_hts_h(k, h, &Weights::Identity, c);
        let chol = SparseCholesky::from_upper(k.n, k0_upper, order.as_deref(), params.par)?;
        let factor_s = t0.elapsed().as_secs_f64();
        let t1 = std::time::Instant::now();
        let m = 3 * l;
        let mut phi = Mat::<f64>::zeros(k.n, m);
        for (r, row) in h.rows.iter().enumerate() {
            for d in 0..3 {
                for &(p, w) in row {
                    phi[(3 * p + d, 3 * r + d)] += w;
                }
            }
        }
        chol.solve_in_place(phi.as_mut(), params.par);
        let factor_len = chol.factor_len();
        drop(chol);
        // F = HΦ, symmetrised.
        let mut f = vec![0.0; m * m];
        for col in 0..m {
            let phic = phi.col_as_slice(col);
            for (r, row) in h.rows.iter().enumerate() {
                for d in 0..3 {
                    f[(3 * r + d) * m + col] = row.iter().map(|&(p, w)| w * phic[3 * p + d]).sum();
                }
            }
        }
        for i in 0..m {
            for j in i + 1..m {
                let v = 0.5 * (f[i * m + j] + f[j * m + i]);
                f[i * m + j] = v;
                f[j * m + i] = v;
            }
        }
        let pfp = deflate_rigid(&mut f, m, mesh, h, c);
        let g_mat = landmark_stiffness(&pfp, m, c)?;
        let mut energy = f.clone();
        for i in 0..m {
            for j in 0..m {
                let mut s = 0.0;
                for q in 0..m {
                    s += f[i * m + q] * f[q * m + j];
                }
                energy[i * m + j] -= c * s;
            }
        }
        let solve_s = t1.elapsed().as_secs_f64();
        Ok(LandmarkSpace {
            phi,
            f,
            energy,
            g_mat,
            c,
            scale,
            l,
            centres: h.centres.clone(),
            info: BuildInfo {
                dofs: k.n,
                landmarks: l,
                factor_len,
                factor_s,
                solve_s,
            },
        })
    }

    /// Number of landmarks l.
    pub fn landmark_count(&self) -> usize {
        self.l
    }

    /// The shift c of K₀ = K + cHᵀH.
    pub fn c(&self) -> f64 {
        self.c
    }

    /// `trace(K)/(n·l)`: Θ = θ · theta_scale (eq. 3.26).
    pub fn theta_scale(&self) -> f64 {
        self.scale
    }

    /// Build sizes and timings.
    pub fn info(&self) -> BuildInfo {
        self.info
    }

    /// Φ = K₀⁻¹Hᵀ (3n × 3l).
    pub fn phi(&self) -> &Mat<f64> {
        &self.phi
    }

    /// F = HΦ, row-major 3l × 3l.
    pub fn f(&self) -> &[f64] {
        &self.f
    }

    /// Solves for (θ, S, D) into `ws.g` and `ws.hu` (no allocation once `ws` is sized).
    pub fn solve_into(&self, theta: f64, s: &Weights, d: &[f64], ws: &mut Workspace) -> Result<()> {
        check_theta(theta)?;
        check_displacements(d, self.l)?;
        s.check(self.l)?;
        let m = 3 * self.l;
        let big = self.assemble_into(theta, s, ws);
        s.apply(d, &mut ws.sd);
        for v in &mut ws.sd {
            *v *= big;
        }
        ws.g.copy_from_slice(&ws.sd);
        lu_solve_in_place(&mut ws.a, m, &mut ws.piv, &mut ws.g)?;
        mat_vec(&self.f, m, &ws.g, &mut ws.hu);
        Ok(())
    }

    /// Solves for (θ, S, D) and returns g and HU.
    pub fn solve(&self, theta: f64, s: &Weights, d: &[f64]) -> Result<LandmarkFit> {
        let mut ws = Workspace::default();
        self.solve_into(theta, s, d, &mut ws)?;
        Ok(LandmarkFit { g: ws.g, hu: ws.hu })
    }

    /// RMS landmark mismatch and strain energy for (θ, S, D), reusing `ws`.
    pub fn evaluate(
        &self,
        theta: f64,
        s: &Weights,
        d: &[f64],
        ws: &mut Workspace,
    ) -> Result<Evaluation> {
        self.solve_into(theta, s, d, ws)?;
        let m = 3 * self.l;
        let mut sq = 0.0;
        for i in 0..m {
            sq += (ws.hu[i] - d[i]).powi(2);
        }
        mat_vec(&self.energy, m, &ws.g, &mut ws.tmp);
        let e: f64 = ws.g.iter().zip(&ws.tmp).map(|(a, b)| a * b).sum();
        Ok(Evaluation {
            rms_landmarks_m: (sq / self.l as f64).sqrt(),
            strain_energy: 0.5 * e,
        })
    }

    /// Strain energy `½ gᵀ(F − cF²)g` of the solution `U = Φg`.
    pub fn strain_energy(&self, g: &[f64]) -> f64 {
        let m = 3 * self.l;
        let mut t = vec![0.0; m];
        mat_vec(&self.energy, m, g, &mut t);
        0.5 * g.iter().zip(&t).map(|(a, b)| a * b).sum::<f64>()
    }

    /// `U = Φ g` into `out` (3n); parallel over row blocks, fixed summation order.
    pub fn displacement(&self, g: &[f64], out: &mut [f64]) {
        let m = 3 * self.l;
        assert_eq!(g.len(), m);
        assert_eq!(out.len(), self.phi.nrows());
        const CHUNK: usize = 8192;
        out.par_chunks_mut(CHUNK).enumerate().for_each(|(ci, u)| {
            u.fill(0.0);
            let r0 = ci * CHUNK;
            for (k, &gk) in g.iter().enumerate() {
                let col = &self.phi.col_as_slice(k)[r0..r0 + u.len()];
                for (ui, pi) in u.iter_mut().zip(col) {
                    *ui += gk * pi;
                }
            }
        });
    }

    /// 2-norm condition number of `I + (ΘS − cI)F` (dense SVD; for reports).
    pub fn condition_number(&self, theta: f64, s: &Weights) -> Result<f64> {
        let m = 3 * self.l;
        check_theta(theta)?;
        s.check(self.l)?;
        let mut ws = Workspace::default();
        // The matrix solve_into factorises, then its singular values.
        self.assemble_into(theta, s, &mut ws);
        let a = Mat::<f64>::from_fn(m, m, |i, j| ws.a[i * m + j]);
        let sv = crate::dense::singular_values(a.as_ref())
            .map_err(|e| FitError::Factorization(format!("SVD: {e:?}")))?;
        let max = sv.iter().cloned().fold(0.0f64, f64::max);
        let min = sv.iter().cloned().fold(f64::INFINITY, f64::min);
        Ok(max / min)
    }

    /// The system matrix `A = I + (ΘS − cI) F` into `ws.a` (row block r uses S_r only);
    /// returns Θ = θ · scale. The arguments are checked by the callers.
    fn assemble_into(&self, theta: f64, s: &Weights, ws: &mut Workspace) -> f64 {
        let m = 3 * self.l;
        ws.ensure(m);
        let big = theta * self.scale;
        for r in 0..self.l {
            let sr = s.block(r);
            for a in 0..3 {
                let row = 3 * r + a;
                let cr = [
                    big * sr[a][0] - if a == 0 { self.c } else { 0.0 },
                    big * sr[a][1] - if a == 1 { self.c } else { 0.0 },
                    big * sr[a][2] - if a == 2 { self.c } else { 0.0 },
                ];
                let f0 = &self.f[(3 * r) * m..(3 * r + 1) * m];
                let f1 = &self.f[(3 * r + 1) * m..(3 * r + 2) * m];
                let f2 = &self.f[(3 * r + 2) * m..(3 * r + 3) * m];
                let out = &mut ws.a[row * m..(row + 1) * m];
                for j in 0..m {
                    out[j] = cr[0] * f0[j] + cr[1] * f1[j] + cr[2] * f2[j];
                }
                out[row] += 1.0;
            }
        }
        big
    }
}
