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
//!
//! Modules: `curvature` (the fit and its stencil), `taubin` (its pre-smoothing) and
//! `stretching` (the membrane stiffness and energy); the matching RMS is here.

// `!(x > 0.0)` is deliberate: it rejects NaN as well. Index loops mirror the formulas.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use crate::error::{DeformError, Result};

mod curvature;
mod stretching;
mod taubin;
#[cfg(test)]
mod tests;

pub use curvature::{
    curvature, curvature_with, Curvature, CurvatureParams, CurvatureStencil, Neighbourhood,
};
pub use stretching::{
    surface_energy, surface_stiffness, surface_stiffness_of, triangle_stretch_stiffness,
};
pub use taubin::{taubin_apply, Taubin};

/// Matching RMS error (eq. 3.28) between model landmark displacements `hu = HU` and
/// measured ones `d` (both `3l`, metres).
pub fn matching_rms(hu: &[f64], d: &[f64]) -> Result<f64> {
    if d.is_empty() || !d.len().is_multiple_of(3) {
        return Err(DeformError::OutOfRange {
            what: "matching RMS: measured displacement entries",
            value: d.len() as f64,
            expected: "3·l > 0",
        });
    }
    crate::error::check_len(
        "matching RMS: model displacement entries (one per measured entry)",
        hu.len(),
        d.len(),
    )?;
    let l = d.len() / 3;
    let ss: f64 = hu.iter().zip(d).map(|(a, b)| (a - b) * (a - b)).sum();
    Ok((ss / l as f64).sqrt())
}
