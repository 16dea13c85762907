//! Curvature of a triangle surface (thesis A.3.4, `getcurv.m`; the derivation is in the
//! doc of [`super`]): the per-vertex quadric fit on a neighbourhood, its prepared
//! stencil with an AVX2/FMA path (the optional pre-smoothing is in `taubin.rs`).

use super::taubin::{taubin_apply, Taubin};
use crate::error::{DeformError, Result};
use crate::surface::TriSurface;
use nalgebra::Vector3;
use rayon::prelude::*;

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
            Neighbourhood::Rings(k) => {
                return Err(DeformError::OutOfRange {
                    what: "curvature: neighbourhood rings",
                    value: k as f64,
                    expected: "≥ 1",
                })
            }
            Neighbourhood::Radius(r) => {
                return Err(DeformError::OutOfRange {
                    what: "curvature: neighbourhood radius (m)",
                    value: r,
                    expected: "positive and finite",
                })
            }
        }
        if !(params.weight_width > 0.0 && params.weight_width.is_finite()) {
            return Err(DeformError::OutOfRange {
                what: "curvature: weight width",
                value: params.weight_width,
                expected: "positive and finite",
            });
        }
        if !(params.degree == 3 || params.degree == 4) {
            return Err(DeformError::OutOfRange {
                what: "curvature: polynomial degree",
                value: params.degree as f64,
                expected: "3 or 4",
            });
        }
        let t = params.taubin;
        if t.iterations > 0 && !(t.lambda > 0.0 && t.lambda < 1.0) {
            return Err(DeformError::OutOfRange {
                what: "curvature: Taubin λ",
                value: t.lambda,
                expected: "0 < λ < 1",
            });
        }
        if t.iterations > 0 && !(t.mu < -t.lambda) {
            return Err(DeformError::OutOfRange {
                what: "curvature: Taubin μ",
                value: t.mu,
                expected: "μ < −λ",
            });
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
        crate::error::check_len(
            "curvature: positions (one per stencil vertex)",
            positions.len(),
            n,
        )?;
        let positions = self.fit_positions(positions);
        let res = self.curvatures_at(&positions, (0..n).into_par_iter());
        let (sum, cnt) = finite_sum(res.iter().map(|r| r.0));
        if cnt == 0 {
            return Err(DeformError::NoSolution {
                what: "curvature: the fit failed at every vertex (surface too small?)",
                searched: vec![("vertices", n as f64)],
            });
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
        crate::error::check_len(
            "curvature: positions (one per stencil vertex)",
            positions.len(),
            n,
        )?;
        crate::error::check_indices("curvature: sample vertex", sample, n)?;
        let positions = self.fit_positions(positions);
        // Per-vertex values in parallel, summed in sample order (thread-count independent).
        let k = self.curvatures_at(&positions, sample.par_iter().copied());
        let (sum, cnt) = finite_sum(k.into_iter().map(|k| k.0));
        if cnt == 0 {
            return Err(DeformError::NoSolution {
                what: "curvature: the fit failed at every sampled vertex",
                searched: vec![("sampled vertices", sample.len() as f64)],
            });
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
    pub(super) unsafe fn vertex_curvature_avx2(&self, pos: &[[f64; 3]], v: usize) -> (f64, f64) {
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
    pub(super) fn vertex_curvature(&self, pos: &[[f64; 3]], v: usize) -> (f64, f64) {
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
pub(super) fn exp_nonpositive_in_place(x: &mut [f64]) {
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
pub(super) fn has_avx2_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// Sum and count of the finite values, in iteration order.
fn finite_sum(values: impl Iterator<Item = f64>) -> (f64, usize) {
    values
        .filter(|k| k.is_finite())
        .fold((0.0, 0), |(s, c), k| (s + k, c + 1))
}
