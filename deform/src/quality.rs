//! Deformation quality measures (thesis 3.3, A.3.4, A.4.2): matching RMS, curvature of
//! the surface, and the surface stretching energy.
//!
//! **Matching RMS** (eq. 3.28): `e = sqrt((HU − D)ᵀ(HU − D) / l)` for `l` landmarks.
//!
//! **Curvature** (A.3.4, `getcurv.m`). At each vertex `p`:
//! 1. the vertex normal `n` is the mean of the unit normals of the triangles at `p`,
//!    each weighted by the inverse distance from `p` to the triangle's centroid;
//! 2. the neighbourhood is the 3-ring (vertices within 3 edges, `p` itself excluded), or
//!    — because a fixed ring shrinks in physical size as the mesh is refined and the fit
//!    then sees more of the mesh noise — the vertices within a fixed physical radius
//!    `r` of `p` that are connected to `p` through such vertices (so the far face of a
//!    thin wall is not picked up);
//! 3. in a frame with origin `p` and z along `n`, the cubic without constant term
//!    `z = a₁x + a₂y + a₃x² + a₄xy + a₅y² + a₆x³ + a₇x²y + a₈xy² + a₉y³` is fitted by
//!    weighted least squares with Gaussian weights `W = exp(−s²/h²)` (eq. 3.29; `s` the
//!    distance to `p`, `h` one third of the farthest neighbour's distance). `getcurv.m`
//!    codes `exp(−s/h²)`; we follow eq. 3.29;
//! 4. the principal curvatures of the graph at the origin follow from the first and
//!    second fundamental forms (`f_x = a₁, f_y = a₂, f_xx = 2a₃, f_xy = a₄, f_yy = 2a₅`):
//!    `H = (E N − 2F M + G L) / (2(EG − F²))`, `K = (LN − M²)/(EG − F²)`,
//!    `κ_max,min = H ± sqrt(H² − K)` (thesis: `k_max = H + sqrt(H² − K)`).
//!
//! **Variants** ([`CurvatureParams`]). [`CurvatureParams::thesis`] (the default, and
//! what [`CurvatureStencil::new`] / [`curvature`] use) is the thesis measure above. The
//! options, for surfaces extracted from voxels:
//! - `neighbourhood: Radius(r)`, `weight_width` (thesis ⅓ of the farthest neighbour;
//!   1 makes the weights nearly flat over the radius), `degree: 4` (adds the quartic
//!   terms, removing the O((r/R)²) truncation bias of a wide fit);
//! - `taubin`: Taubin λ|μ pre-smoothing of the positions, a fixed linear operator
//!   (umbrella, connectivity-only weights) applied to each position set in
//!   [`CurvatureStencil::evaluate`], so the deformed shapes of the θ sweep all see the
//!   same filter; non-shrinking (tested: volume within 0.3 % where λ-only steps lose 16 %);
//! - on the extraction side, [`crate::surface::MarchingParams`] `smoothing_sigma_voxels`
//!   and `blur_correction` (the ½ level set of the blurred indicator moved back out by
//!   `(σh)²(κ₁ + κ₂)/2`).
//!
//! **Accuracy on voxel data (issue 4), and why the thesis measure stays the default.**
//! Marching on a voxelised ball leaves terraces of width ~√(R h) whose curvature is of
//! order 1/R at every resolution; Gaussian smoothing of the indicator reduces but does
//! not remove them (radial s.d. 0.06 h at σ = 1). The per-vertex error is unbiased in
//! the mean curvature H (within ±1.7 % with the blur correction) but κ_max =
//! H + |κ₁ − κ₂|/2 is biased up by the noise in |κ₁ − κ₂| on an umbilic surface
//! (mean ≈ 0.9 × RMS). Measured mean k_max error / per-vertex RMS at R/h = 10 / 20 / 40
//! (BENCHMARKS.md): thesis 3-ring on the default σ = 1 surface +39 / +74 / +119 %,
//! 60 / 118 / 224 %; radius 0.3 R, width-ρ weights, σ = 2.5 blur-corrected surface
//! +5.2 / +6.4 / +3.4 %, 8.7 / 10.1 / 5.3 %; radius 0.5 R quartic at R/h = 10 +3.9 %,
//! 8.7 %. Taubin pre-smoothing hardly helps: the terraces lie inside its pass band
//! (3-ring after 10 / 50 / 200 pairs: +41 / +36 / +31 % at R/h = 10, +76 / +70 / +65 %
//! at R/h = 20). No variant reaches the issue's 3 % on the spheres
//! (the cylinder does: k_max·R = 0.988, k_min·R = +0.001 at R/h = 10 with the radius
//! 0.5 R quartic), and the wide ones cost 10–100× the thesis 3-ring at 100 k vertices
//! (radius 0.3 R at R/h = 40: ~80 s), so none meets the bar for replacing the thesis
//! measure as the θ-selection default, which stays [`CurvatureParams::thesis`]. (Whether
//! the thesis measure's bias changes the θ ranking has not been measured.) Use a wide
//! variant where absolute curvature values are wanted.
//!
//! **Sign convention**: with the normals pointing out of the tissue, a convex surface
//! has *positive* curvature (a sphere of radius R: κ₁ = κ₂ = 1/R), i.e. κ is measured
//! positive when the surface bends away from its outward normal. `κ_max` is the
//! algebraically larger principal curvature; the smoothness measure is its mean over
//! the vertices where the fit is defined.
//!
//! **Surface stretching energy** (eq. 3.30–3.45, A.4.2 `mkesrfsys.m`, α = I). For each
//! triangle, `u` along edge 1→2, `w` its normal, `v = w × u`; with linear shape
//! functions the in-plane displacements `ε = û·d`, `η = v̂·d` give constant strains
//! `[∂ε/∂u, ∂η/∂v] = B d` (B: 2 × 9), and
//!
//! ```text
//! E = ½ Σ_triangles ∫ [ε_u, η_v] α [ε_u, η_v]ᵀ dA = ½ Dᵀ K_srf D,   K_srf = Σ A_t B_tᵀ α B_t
//! ```
//!
//! (the thesis's 3-point Gauss rule integrates the constant integrand exactly). Only
//! the normal in-plane strains enter, as in the thesis (no shear term): the energy is
//! zero for translations and for infinitesimal rotations. K_srf is assembled on the
//! hex mesh's dofs (`3·node + axis`) from the boundary triangles ([`crate::surface::quads`]),
//! so it can be projected into landmark space, `UᵀK_srfU = gᵀ(ΦᵀK_srfΦ)g`.

// `!(x > 0.0)` is deliberate: it rejects NaN as well. Index loops mirror the formulas.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use crate::error::{DeformError, Result};
use crate::surface::{QuadSurface, TriSurface};
use nalgebra::Vector3;
use rayon::prelude::*;

/// Matching RMS error (eq. 3.28) between model landmark displacements `hu = HU` and
/// measured ones `d` (both `3l`, metres).
pub fn matching_rms(hu: &[f64], d: &[f64]) -> Result<f64> {
    if hu.len() != d.len() || d.is_empty() || !d.len().is_multiple_of(3) {
        return Err(DeformError::Invalid(format!(
            "matching RMS: {} model and {} measured displacement entries (expected equal, 3·l > 0)",
            hu.len(),
            d.len()
        )));
    }
    let l = d.len() / 3;
    let ss: f64 = hu.iter().zip(d).map(|(a, b)| (a - b) * (a - b)).sum();
    Ok((ss / l as f64).sqrt())
}

/// The neighbourhood of a vertex used for the curvature fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Neighbourhood {
    /// Vertices within this many edges (thesis: 3).
    Rings(usize),
    /// Vertices within this Euclidean distance (metres), connected to the centre
    /// through vertices also within it.
    Radius(f64),
}

impl Default for Neighbourhood {
    fn default() -> Self {
        Neighbourhood::Rings(3)
    }
}

/// Principal curvatures per vertex.
#[derive(Clone, Debug, PartialEq)]
pub struct Curvature {
    /// Maximum principal curvature per vertex, 1/m (NaN where the fit is undefined).
    pub k_max: Vec<f64>,
    /// Minimum principal curvature per vertex, 1/m (NaN where undefined).
    pub k_min: Vec<f64>,
    /// Mean of `k_max` over the vertices where it is defined, 1/m.
    pub mean_k_max: f64,
    /// Vertices where the fit was undefined (fewer than 9 neighbours or singular).
    pub undefined: usize,
}

/// Taubin λ|μ smoothing of the vertex positions (Taubin 1995): `2·iterations` umbrella
/// steps `p ← p + f (mean(neighbours) − p)`, alternately `f = λ > 0` (shrinking) and
/// `f = μ < −λ` (inflating). Each step is `I + f L` with the fixed umbrella operator
/// `L` (uniform weights 1/degree, from the connectivity only), so the whole filter is
/// one fixed linear operator of the positions: the same for every deformed shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Taubin {
    /// Number of λ|μ pairs (0: no smoothing).
    pub iterations: usize,
    /// Shrinking factor, `0 < λ < 1`.
    pub lambda: f64,
    /// Inflating factor, `μ < −λ`.
    pub mu: f64,
}

impl Taubin {
    /// No smoothing.
    pub const NONE: Taubin = Taubin {
        iterations: 0,
        lambda: 0.5,
        mu: -0.53,
    };
}

/// Parameters of the curvature measure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvatureParams {
    /// Fit neighbourhood.
    pub neighbourhood: Neighbourhood,
    /// Width of the Gaussian fit weights `exp(−s²/w²)`, as a fraction of the farthest
    /// neighbour's distance (thesis eq. 3.29: ⅓).
    pub weight_width: f64,
    /// Pre-smoothing of the positions before the fit (thesis: none).
    pub taubin: Taubin,
    /// Degree of the fitted polynomial: 3 (thesis) or 4 (adds the quartic terms, which
    /// removes the O((ρ/R)²) truncation bias of a wide fit).
    pub degree: usize,
}

impl CurvatureParams {
    /// The thesis measure (A.3.4): 3-ring, weights of width ⅓, no pre-smoothing.
    pub fn thesis() -> Self {
        CurvatureParams {
            neighbourhood: Neighbourhood::Rings(3),
            weight_width: 1.0 / 3.0,
            taubin: Taubin::NONE,
            degree: 3,
        }
    }
}

impl Default for CurvatureParams {
    fn default() -> Self {
        Self::thesis()
    }
}

/// Neighbour lists of every vertex, fixed on the rest surface and reused for every
/// deformed position set with the same connectivity (one stencil for all θ, frames).
#[derive(Clone, Debug, PartialEq)]
pub struct CurvatureStencil {
    /// Triangles (shared connectivity).
    pub triangles: Vec<[usize; 3]>,
    /// Neighbourhood of each vertex (excluding the vertex).
    pub neighbours: Vec<Vec<usize>>,
    /// Triangles incident to each vertex.
    pub vertex_triangles: Vec<Vec<usize>>,
    /// Edge neighbours of each vertex (the umbrella operator of the pre-smoothing).
    pub edge_neighbours: Vec<Vec<usize>>,
    /// The measure's parameters.
    pub params: CurvatureParams,
}

impl CurvatureStencil {
    /// Builds the neighbourhoods on `surface` (its positions define a `Radius`
    /// neighbourhood) for the thesis fit (weights of width ⅓, no pre-smoothing).
    pub fn new(surface: &TriSurface, nb: Neighbourhood) -> Result<Self> {
        Self::with_params(
            surface,
            CurvatureParams {
                neighbourhood: nb,
                ..CurvatureParams::thesis()
            },
        )
    }

    /// Builds the stencil of the measure `params` on `surface`. A `Radius`
    /// neighbourhood is taken on the positions of `surface` after the pre-smoothing.
    pub fn with_params(surface: &TriSurface, params: CurvatureParams) -> Result<Self> {
        let nb = params.neighbourhood;
        match nb {
            Neighbourhood::Rings(k) if k >= 1 => {}
            Neighbourhood::Radius(r) if r > 0.0 && r.is_finite() => {}
            _ => {
                return Err(DeformError::Invalid(format!(
                    "curvature: neighbourhood {nb:?} must be ≥ 1 ring or a positive radius"
                )))
            }
        }
        if !(params.weight_width > 0.0 && params.weight_width.is_finite()) {
            return Err(DeformError::Invalid(format!(
                "curvature: weight width {} must be positive",
                params.weight_width
            )));
        }
        if !(params.degree == 3 || params.degree == 4) {
            return Err(DeformError::Invalid(format!(
                "curvature: polynomial degree {} (expected 3 or 4)",
                params.degree
            )));
        }
        let t = params.taubin;
        if t.iterations > 0 && !(t.lambda > 0.0 && t.lambda < 1.0 && t.mu < -t.lambda) {
            return Err(DeformError::Invalid(format!(
                "curvature: Taubin λ = {}, μ = {} (expected 0 < λ < 1, μ < −λ)",
                t.lambda, t.mu
            )));
        }
        let adj = surface.vertex_neighbours();
        let smoothed;
        let verts: &[[f64; 3]] = if t.iterations > 0 {
            smoothed = taubin_apply(&adj, &surface.vertices, t);
            &smoothed
        } else {
            &surface.vertices
        };
        let n = surface.vertices.len();
        let neighbours: Vec<Vec<usize>> = (0..n)
            .into_par_iter()
            .map_init(
                || (vec![u32::MAX; n], Vec::new()),
                |(mark, frontier): &mut (Vec<u32>, Vec<usize>), v| {
                    let stamp = v as u32;
                    mark[v] = stamp;
                    let mut out = Vec::new();
                    frontier.clear();
                    frontier.push(v);
                    let p = verts[v];
                    let mut ring = 0;
                    while !frontier.is_empty() {
                        if let Neighbourhood::Rings(k) = nb {
                            if ring == k {
                                break;
                            }
                        }
                        let mut next = Vec::new();
                        for &a in frontier.iter() {
                            for &b in &adj[a] {
                                if mark[b] == stamp {
                                    continue;
                                }
                                mark[b] = stamp;
                                if let Neighbourhood::Radius(r) = nb {
                                    if (Vector3::from(verts[b]) - Vector3::from(p)).norm() > r {
                                        continue;
                                    }
                                }
                                out.push(b);
                                next.push(b);
                            }
                        }
                        *frontier = next;
                        ring += 1;
                    }
                    out.sort_unstable();
                    out
                },
            )
            .collect();
        let mut vertex_triangles = vec![Vec::new(); n];
        for (t, tri) in surface.triangles.iter().enumerate() {
            for &v in tri {
                vertex_triangles[v].push(t);
            }
        }
        Ok(CurvatureStencil {
            triangles: surface.triangles.clone(),
            neighbours,
            vertex_triangles,
            edge_neighbours: if t.iterations > 0 { adj } else { Vec::new() },
            params,
        })
    }

    /// The pre-smoothed positions the fit sees (`positions` itself without smoothing).
    pub fn smoothed_positions(&self, positions: &[[f64; 3]]) -> Vec<[f64; 3]> {
        if self.params.taubin.iterations == 0 {
            return positions.to_vec();
        }
        taubin_apply(&self.edge_neighbours, positions, self.params.taubin)
    }

    /// Principal curvatures at `positions` (same vertex count as the rest surface).
    pub fn evaluate(&self, positions: &[[f64; 3]]) -> Result<Curvature> {
        let n = self.neighbours.len();
        if positions.len() != n {
            return Err(DeformError::Invalid(format!(
                "curvature: {} positions for a stencil of {n} vertices",
                positions.len()
            )));
        }
        let positions = self.fit_positions(positions);
        let res = self.curvatures_at(&positions, (0..n).into_par_iter());
        let (sum, cnt) = finite_sum(res.iter().map(|r| r.0));
        if cnt == 0 {
            return Err(DeformError::Invalid(
                "curvature: the fit failed at every vertex (surface too small?)".into(),
            ));
        }
        Ok(Curvature {
            k_max: res.iter().map(|r| r.0).collect(),
            k_min: res.iter().map(|r| r.1).collect(),
            mean_k_max: sum / cnt as f64,
            undefined: n - cnt,
        })
    }

    /// Mean maximum principal curvature over the vertices `sample` only (indices into
    /// the stencil's surface; every vertex keeps its full neighbourhood), 1/m: the same
    /// per-vertex fit as [`CurvatureStencil::evaluate`], for a mean estimated on a
    /// subset of a large surface. Vertices whose fit is undefined are skipped.
    pub fn mean_k_max_at(&self, positions: &[[f64; 3]], sample: &[usize]) -> Result<f64> {
        let n = self.neighbours.len();
        if positions.len() != n || sample.iter().any(|&v| v >= n) {
            return Err(DeformError::Invalid(format!(
                "curvature: {} positions / sample indices for a stencil of {n} vertices",
                positions.len()
            )));
        }
        let positions = self.fit_positions(positions);
        // Per-vertex values in parallel, summed in sample order (thread-count independent).
        let k = self.curvatures_at(&positions, sample.par_iter().copied());
        let (sum, cnt) = finite_sum(k.into_iter().map(|k| k.0));
        if cnt == 0 {
            return Err(DeformError::Invalid(
                "curvature: the fit failed at every sampled vertex".into(),
            ));
        }
        Ok(sum / cnt as f64)
    }

    /// `(k_max, k_min)` at each of `vertices`, in parallel, in their order.
    ///
    /// On an x86-64 CPU with AVX2 and FMA the per-vertex fit runs as a second copy compiled
    /// for those features ([`Self::vertex_curvature_avx2`], chosen at run time; the
    /// portable build targets SSE2 only). It performs the same operations in the same
    /// order — Rust never contracts `a·b + c` into a fused multiply-add and never
    /// reorders a floating-point sum — so its values are bit-identical to the portable
    /// copy's (test `avx2_curvature_is_bit_identical_to_the_portable_fit`); only the
    /// vectors are wider.
    fn curvatures_at<I>(&self, positions: &[[f64; 3]], vertices: I) -> Vec<(f64, f64)>
    where
        I: IndexedParallelIterator<Item = usize>,
    {
        #[cfg(target_arch = "x86_64")]
        if has_avx2_fma() {
            // SAFETY: the CPU has the features the function is compiled for (just checked).
            return vertices
                .map(|v| unsafe { self.vertex_curvature_avx2(positions, v) })
                .collect();
        }
        vertices
            .map(|v| self.vertex_curvature(positions, v))
            .collect()
    }

    /// [`Self::vertex_curvature`] compiled for AVX2 + FMA.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA ([`has_avx2_fma`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn vertex_curvature_avx2(&self, pos: &[[f64; 3]], v: usize) -> (f64, f64) {
        self.vertex_curvature(pos, v)
    }

    /// The positions the per-vertex fits read: Taubin-smoothed when the parameters ask
    /// for it, else the input itself.
    fn fit_positions<'a>(&self, positions: &'a [[f64; 3]]) -> std::borrow::Cow<'a, [[f64; 3]]> {
        if self.params.taubin.iterations > 0 {
            std::borrow::Cow::Owned(self.smoothed_positions(positions))
        } else {
            std::borrow::Cow::Borrowed(positions)
        }
    }

    #[inline(always)]
    fn vertex_normal(&self, pos: &[[f64; 3]], v: usize) -> Option<Vector3<f64>> {
        let p = Vector3::from(pos[v]);
        let mut nsum = Vector3::zeros();
        for &t in &self.vertex_triangles[v] {
            let [a, b, c] = self.triangles[t].map(|i| pos[i]);
            let [a, b, c] = [a, b, c].map(Vector3::from);
            let fnr = (b - a).cross(&(c - a));
            let l = fnr.norm();
            if !(l > 0.0) {
                continue;
            }
            let cen = (a + b + c) * (1.0 / 3.0);
            let dcen = (p - cen).norm();
            if !(dcen > 0.0) {
                continue;
            }
            nsum += fnr / l / dcen;
        }
        let l = nsum.norm();
        (l > 0.0).then(|| nsum * (1.0 / l))
    }

    // Always inlined, so that the AVX2 copy compiles the whole fit for its features.
    #[inline(always)]
    fn vertex_curvature(&self, pos: &[[f64; 3]], v: usize) -> (f64, f64) {
        let nb = &self.neighbours[v];
        if nb.len() < if self.params.degree == 4 { 14 } else { 9 } {
            return (f64::NAN, f64::NAN);
        }
        let Some(z) = self.vertex_normal(pos, v) else {
            return (f64::NAN, f64::NAN);
        };
        // Any unit x ⟂ z, y = z × x.
        let a = if z[0].abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let x = {
            let t = a - z * a.dot(&z);
            t * (1.0 / t.norm())
        };
        let y = z.cross(&x);
        let p = Vector3::from(pos[v]);
        let rho = nb
            .iter()
            .map(|&j| (Vector3::from(pos[j]) - p).norm())
            .fold(0.0f64, f64::max);
        if !(rho > 0.0) {
            return (f64::NAN, f64::NAN);
        }
        let h = self.params.weight_width; // in units of rho
        let m = if self.params.degree == 4 { 14 } else { 9 };
        let mut ata = [0.0; 196];
        let mut atb = [0.0; 14];
        // Neighbours in batches: local coordinates first, then the Gaussian weights in
        // one vectorised exp, then the normal equations.
        const BATCH: usize = 32;
        let (mut lx, mut ly, mut lz, mut w) =
            ([0.0; BATCH], [0.0; BATCH], [0.0; BATCH], [0.0; BATCH]);
        let inv_h2 = 1.0 / (h * h);
        for chunk in nb.chunks(BATCH) {
            let len = chunk.len();
            for (q, &j) in chunk.iter().enumerate() {
                let d = (Vector3::from(pos[j]) - p) * (1.0 / rho);
                (lx[q], ly[q], lz[q]) = (d.dot(&x), d.dot(&y), d.dot(&z));
                w[q] = -(lx[q] * lx[q] + ly[q] * ly[q] + lz[q] * lz[q]) * inv_h2;
            }
            exp_nonpositive_in_place(&mut w[..len]);
            for q in 0..len {
                let (lx, ly, lz, w) = (lx[q], ly[q], lz[q], w[q]);
                let (x2, y2) = (lx * lx, ly * ly);
                let phi = [
                    lx,
                    ly,
                    x2,
                    lx * ly,
                    y2,
                    x2 * lx,
                    x2 * ly,
                    lx * y2,
                    y2 * ly,
                    x2 * x2,
                    x2 * lx * ly,
                    x2 * y2,
                    lx * y2 * ly,
                    y2 * y2,
                ];
                if m == 9 {
                    accumulate_normal_equations::<9>(&mut ata, &mut atb, &phi, w, lz);
                } else {
                    accumulate_normal_equations::<14>(&mut ata, &mut atb, &phi, w, lz);
                }
            }
        }
        // Tiny relative ridge: keeps degenerate (e.g. coplanar-line) neighbourhoods solvable
        // without changing well-posed fits (1e-12 of the diagonal).
        let tr: f64 = (0..m).map(|r| ata[r * (m + 1)]).sum::<f64>() / m as f64;
        for r in 0..m {
            ata[r * (m + 1)] += 1e-12 * tr;
        }
        let solved = if m == 9 {
            solve_spd::<9>(&ata, &mut atb)
        } else {
            solve_spd::<14>(&ata, &mut atb)
        };
        if !solved {
            return (f64::NAN, f64::NAN);
        }
        let (fx, fy) = (atb[0], atb[1]);
        let (fxx, fxy, fyy) = (2.0 * atb[2], atb[3], 2.0 * atb[4]);
        let (e, f, g) = (1.0 + fx * fx, fx * fy, 1.0 + fy * fy);
        let wn = (1.0 + fx * fx + fy * fy).sqrt();
        let (l, m, nn) = (fxx / wn, fxy / wn, fyy / wn);
        let den = e * g - f * f;
        // Outward-normal convention: convex = positive, hence the minus sign.
        let hm = -(e * nn - 2.0 * f * m + g * l) / (2.0 * den);
        let k = (l * nn - m * m) / den;
        let disc = (hm * hm - k).max(0.0).sqrt();
        ((hm + disc) / rho, (hm - disc) / rho)
    }
}

/// Solves the normal equations `ata x = atb` (`M×M` row major in `ata`, symmetric
/// positive definite) by nalgebra's Cholesky on the stack, `x` written over `atb[..M]`;
/// `false` when `ata` is not numerically positive definite.
#[inline(always)]
fn solve_spd<const M: usize>(ata: &[f64], atb: &mut [f64]) -> bool {
    let a = nalgebra::SMatrix::<f64, M, M>::from_row_slice(&ata[..M * M]);
    let Some(c) = a.cholesky() else {
        return false;
    };
    let x = c.solve(&nalgebra::SVector::<f64, M>::from_column_slice(&atb[..M]));
    atb[..M].copy_from_slice(x.as_slice());
    true
}

/// `e^x` in place for a batch of exponents `x ≤ 0` (Gaussian weights), written so the
/// loop vectorises: Cody–Waite reduction `x = k ln 2 + r`, |r| ≤ ln2/2, the degree-13
/// Taylor polynomial of `e^r` (truncation < 2e-16 relative), and `2^k` from the exponent
/// bits. Agrees with `f64::exp` to a few ulp on [−708, 0]; below −708 (where `e^x` is
/// subnormal, < 3e-308) it returns 0. Any NaN or positive input gives NaN, so misuse
/// cannot pass silently.
#[inline(always)]
fn exp_nonpositive_in_place(x: &mut [f64]) {
    // ln 2 split as in fdlibm: the high part has 32 trailing zero bits, so k·LN2_HI is
    // exact for |k| < 2²⁰.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    const INV_LN2: f64 = std::f64::consts::LOG2_E;
    // 1/n! for n = 13 … 1
    const C: [f64; 13] = [
        1.0 / 6_227_020_800.0,
        1.0 / 479_001_600.0,
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
    ];
    // Round to nearest by the 1.5·2⁵² trick (no libm call, so the loop vectorises on
    // baseline x86-64): the integer k then sits in the low mantissa bits of `shifted`.
    const SHIFT: f64 = 6_755_399_441_055_744.0; // 1.5 · 2^52
    for v in x.iter_mut() {
        let xv = *v;
        let in_range = (-708.0..=0.0).contains(&xv);
        let xc = if in_range { xv } else { 0.0 };
        let shifted = xc * INV_LN2 + SHIFT;
        let k = shifted - SHIFT;
        let r = (xc - k * LN2_HI) - k * LN2_LO;
        let mut p = C[0];
        for c in &C[1..] {
            p = p * r + c;
        }
        let e = p * r + 1.0;
        let k_int = shifted.to_bits().wrapping_sub(SHIFT.to_bits()) as i64;
        let two_k = f64::from_bits(((k_int + 1023) as u64) << 52);
        *v = if in_range {
            e * two_k
        } else if xv < -708.0 {
            0.0
        } else {
            f64::NAN
        };
    }
}

/// Curvature of a surface at its own positions (see the module doc), thesis fit.
pub fn curvature(surface: &TriSurface, nb: Neighbourhood) -> Result<Curvature> {
    CurvatureStencil::new(surface, nb)?.evaluate(&surface.vertices)
}

/// Curvature of a surface at its own positions with the measure `params`.
pub fn curvature_with(surface: &TriSurface, params: CurvatureParams) -> Result<Curvature> {
    CurvatureStencil::with_params(surface, params)?.evaluate(&surface.vertices)
}

/// Applies the Taubin filter `t` with umbrella neighbours `adj` to `positions`.
pub fn taubin_apply(adj: &[Vec<usize>], positions: &[[f64; 3]], t: Taubin) -> Vec<[f64; 3]> {
    let mut cur = positions.to_vec();
    let mut next = cur.clone();
    for it in 0..2 * t.iterations {
        let f = if it % 2 == 0 { t.lambda } else { t.mu };
        next.par_iter_mut().enumerate().for_each(|(v, out)| {
            let p = cur[v];
            let nb = &adj[v];
            if nb.is_empty() {
                *out = p;
                return;
            }
            let mut m = [0.0; 3];
            for &j in nb {
                for d in 0..3 {
                    m[d] += cur[j][d];
                }
            }
            let inv = 1.0 / nb.len() as f64;
            *out = std::array::from_fn(|d| p[d] + f * (m[d] * inv - p[d]));
        });
        std::mem::swap(&mut cur, &mut next);
    }
    cur
}

/// A symmetric sparse matrix on mesh dofs: compressed columns holding **both**
/// triangles with sorted row indices (the layout of the elastic model's `SymCsc`, so
/// the arrays convert directly).
#[derive(Clone, Debug, PartialEq)]
pub struct SparseSym {
    /// Dimension (3 × mesh nodes).
    pub n: usize,
    /// Column pointers, `n + 1`.
    pub col_ptr: Vec<usize>,
    /// Row indices, sorted per column.
    pub row_idx: Vec<usize>,
    /// Values.
    pub val: Vec<f64>,
}

impl SparseSym {
    /// `y = A x`.
    pub fn mul_vec(&self, x: &[f64]) -> Vec<f64> {
        (0..self.n)
            .into_par_iter()
            .map(|c| {
                (self.col_ptr[c]..self.col_ptr[c + 1])
                    .map(|p| self.val[p] * x[self.row_idx[p]])
                    .sum()
            })
            .collect()
    }

    /// `xᵀ A x`.
    pub fn quadratic_form(&self, x: &[f64]) -> f64 {
        self.mul_vec(x).iter().zip(x).map(|(a, b)| a * b).sum()
    }

    /// The same matrix as the elastic model's sparse type, for the landmark-space
    /// projection `ΦᵀK_srfΦ` (`deform::fit::LandmarkSpace::project`).
    pub fn to_sym_csc(&self) -> Result<crate::elasticity::assembly::SymCsc> {
        crate::elasticity::assembly::SymCsc::from_parts(
            self.n,
            self.col_ptr.clone(),
            self.row_idx.clone(),
            self.val.clone(),
        )
    }

    /// Entry `(row, col)` (0 when not stored).
    pub fn get(&self, row: usize, col: usize) -> f64 {
        let s = &self.row_idx[self.col_ptr[col]..self.col_ptr[col + 1]];
        s.binary_search(&row)
            .map_or(0.0, |k| self.val[self.col_ptr[col] + k])
    }
}

/// Element stretching stiffness (9 × 9, row major, dofs `3·local + axis`) of the
/// triangle `x` (eq. 3.40–3.44, α = I), and its area.
pub fn triangle_stretch_stiffness(x: [[f64; 3]; 3]) -> Option<([f64; 81], f64)> {
    let [x0, x1, x2] = x.map(Vector3::from);
    let e12 = x1 - x0;
    let l12 = e12.norm();
    let nrm = e12.cross(&(x2 - x0));
    let ln = nrm.norm();
    if !(l12 > 0.0 && ln > 0.0) {
        return None;
    }
    let u = e12 * (1.0 / l12);
    let w = nrm * (1.0 / ln);
    let v = w.cross(&u);
    let c: [[f64; 2]; 3] = [x0, x1, x2].map(|p| [u.dot(&(p - x0)), v.dot(&(p - x0))]);
    let a2 = (c[1][0] - c[0][0]) * (c[2][1] - c[0][1]) - (c[2][0] - c[0][0]) * (c[1][1] - c[0][1]);
    let area = 0.5 * a2;
    let dndu = [
        (c[1][1] - c[2][1]) / a2,
        (c[2][1] - c[0][1]) / a2,
        (c[0][1] - c[1][1]) / a2,
    ];
    let dndv = [
        (c[2][0] - c[1][0]) / a2,
        (c[0][0] - c[2][0]) / a2,
        (c[1][0] - c[0][0]) / a2,
    ];
    let mut b = [[0.0; 9]; 2];
    for a in 0..3 {
        for d in 0..3 {
            b[0][3 * a + d] = dndu[a] * u[d];
            b[1][3 * a + d] = dndv[a] * v[d];
        }
    }
    let mut k = [0.0; 81];
    for i in 0..9 {
        for j in 0..9 {
            k[i * 9 + j] = area * (b[0][i] * b[0][j] + b[1][i] * b[1][j]);
        }
    }
    Some((k, area))
}

/// `K_srf` on `node_count` mesh nodes from triangles over mesh nodes: `positions[v]` and
/// `nodes[v]` are the position and mesh node of triangle vertex `v`. Degenerate
/// (zero-area) triangles are skipped.
pub fn surface_stiffness(
    positions: &[[f64; 3]],
    triangles: &[[usize; 3]],
    nodes: &[usize],
    node_count: usize,
) -> Result<SparseSym> {
    if positions.len() != nodes.len() {
        return Err(DeformError::Invalid(format!(
            "surface stiffness: {} positions but {} node ids",
            positions.len(),
            nodes.len()
        )));
    }
    if let Some(&bad) = nodes.iter().find(|&&n| n >= node_count) {
        return Err(DeformError::Invalid(format!(
            "surface stiffness: node {bad} ≥ node count {node_count}"
        )));
    }
    // Node adjacency (sorted, with self) from the triangles.
    let mut nbr: Vec<Vec<usize>> = vec![Vec::new(); node_count];
    for t in triangles {
        for &a in t {
            for &b in t {
                nbr[nodes[a]].push(nodes[b]);
            }
        }
    }
    for l in nbr.iter_mut() {
        l.sort_unstable();
        l.dedup();
    }
    let mut start = vec![0usize; node_count + 1];
    for a in 0..node_count {
        start[a + 1] = start[a] + nbr[a].len();
    }
    let mut blocks = vec![[[0.0f64; 3]; 3]; start[node_count]];
    for t in triangles {
        let Some((k, _)) = triangle_stretch_stiffness(t.map(|v| positions[v])) else {
            continue;
        };
        for (la, &va) in t.iter().enumerate() {
            let a = nodes[va];
            for (lb, &vb) in t.iter().enumerate() {
                let b = nodes[vb];
                let pos = start[a] + nbr[a].binary_search(&b).expect("adjacency");
                for i in 0..3 {
                    for j in 0..3 {
                        blocks[pos][i][j] += k[(3 * la + i) * 9 + 3 * lb + j];
                    }
                }
            }
        }
    }
    // Column 3a+i holds rows 3b+j with value K[3b+j][3a+i] = block(a,b)[i][j] (symmetry).
    let n = 3 * node_count;
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::with_capacity(9 * start[node_count]);
    let mut val = Vec::with_capacity(9 * start[node_count]);
    col_ptr.push(0);
    for a in 0..node_count {
        for i in 0..3 {
            for (q, &b) in nbr[a].iter().enumerate() {
                for j in 0..3 {
                    row_idx.push(3 * b + j);
                    val.push(blocks[start[a] + q][i][j]);
                }
            }
            col_ptr.push(row_idx.len());
        }
    }
    Ok(SparseSym {
        n,
        col_ptr,
        row_idx,
        val,
    })
}

/// `K_srf` of a boundary-triangle surface of a hex mesh with `node_count` nodes.
pub fn surface_stiffness_of(quads: &QuadSurface, node_count: usize) -> Result<SparseSym> {
    surface_stiffness(
        &quads.surface.vertices,
        &quads.surface.triangles,
        &quads.nodes,
        node_count,
    )
}

/// Stretching energy `½ UᵀK_srfU` (eq. 3.45).
pub fn surface_energy(k_srf: &SparseSym, u: &[f64]) -> Result<f64> {
    if u.len() != k_srf.n {
        return Err(DeformError::Invalid(format!(
            "surface energy: displacement has {} entries, K_srf is {}×{}",
            u.len(),
            k_srf.n,
            k_srf.n
        )));
    }
    Ok(0.5 * k_srf.quadratic_form(u))
}

#[cfg(test)]
#[path = "quality_tests.rs"]
mod tests;

/// `AᵀA += w φφᵀ`, `Aᵀb += w φ z` for the first `M` basis functions: the full square
/// (both triangles, fixed size so the rows vectorise) rather than the upper triangle.
#[inline(always)]
fn accumulate_normal_equations<const M: usize>(
    ata: &mut [f64; 196],
    atb: &mut [f64; 14],
    phi: &[f64; 14],
    w: f64,
    z: f64,
) {
    for r in 0..M {
        let wr = w * phi[r];
        atb[r] += wr * z;
        let row: &mut [f64; M] = (&mut ata[r * M..r * M + M]).try_into().expect("M columns");
        for c in 0..M {
            row[c] += wr * phi[c];
        }
    }
}

/// Whether this CPU runs the AVX2 + FMA copy of the curvature fit.
#[cfg(target_arch = "x86_64")]
fn has_avx2_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// Sum and count of the finite values, in iteration order.
fn finite_sum(values: impl Iterator<Item = f64>) -> (f64, usize) {
    values
        .filter(|k| k.is_finite())
        .fold((0.0, 0), |(s, c), k| (s + k, c + 1))
}
