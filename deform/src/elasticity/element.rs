//! The trilinear 8-node hexahedron (hex8) for linear elasticity (thesis eq. 3.1–3.15,
//! A.2.1).
//!
//! **Reference cell** [−1, 1]³, vertex order of [`crate::mesh`] (VTK_HEXAHEDRON):
//! node `a` sits at `ξ_a = 2·HEX_CORNERS[a] − 1`. Shape functions
//!
//! ```text
//! N_a(ξ, η, ζ) = ⅛ (1 + ξ_a ξ)(1 + η_a η)(1 + ζ_a ζ)
//! ```
//!
//! Geometry is isoparametric, `x(ξ) = Σ_a N_a(ξ) x_a`, Jacobian `J_ij = ∂x_i/∂ξ_j`,
//! physical gradients `∇N_a = J⁻ᵀ ∇_ξ N_a`.
//!
//! **Stiffness.** With the displacement `u = Σ_b N_b u_b`, strain `ε = ½(∇u + ∇uᵀ)` and
//! the isotropic law `σ = λ tr(ε) I + 2μ ε` (eq. 3.1–3.13), the element energy
//! `½ ∫ σ : ε dV = ½ uₑᵀ kₑ uₑ` (eq. 3.14–3.15) gives, for local dofs `3a+i`, `3b+j`,
//!
//! ```text
//! kₑ[3a+i, 3b+j] = Σ_q w_q det J(ξ_q) · [ λ ∂_i N_a ∂_j N_b
//!                                         + μ (∂_j N_a ∂_i N_b + δ_ij ∇N_a·∇N_b) ]
//! ```
//!
//! summed over the 27 Gauss points of [`super::quadrature::gauss27`]. The same routine
//! serves the voxel fast path (one cube, computed once) and the general path (any
//! hexahedron with positive Jacobian at every Gauss point).

use super::quadrature::{gauss27, QuadPoint};
use super::Lame;
use crate::error::{DeformError, Result};
use crate::mesh::HEX_CORNERS;

/// A 24×24 element stiffness matrix, row-major, dof `3a + i` (node `a`, axis `i`).
pub type ElementMatrix = [[f64; 24]; 24];

/// Reference coordinates (±1) of the 8 vertices.
pub fn reference_vertices() -> [[f64; 3]; 8] {
    let mut v = [[0.0; 3]; 8];
    for (a, c) in HEX_CORNERS.iter().enumerate() {
        for d in 0..3 {
            v[a][d] = 2.0 * c[d] as f64 - 1.0;
        }
    }
    v
}

/// Shape function values N_a(ξ).
pub fn shape_values(xi: [f64; 3]) -> [f64; 8] {
    let r = reference_vertices();
    let mut n = [0.0; 8];
    for a in 0..8 {
        n[a] = 0.125 * (1.0 + r[a][0] * xi[0]) * (1.0 + r[a][1] * xi[1]) * (1.0 + r[a][2] * xi[2]);
    }
    n
}

/// Reference gradients ∂N_a/∂ξ_j.
pub fn shape_ref_gradients(xi: [f64; 3]) -> [[f64; 3]; 8] {
    let r = reference_vertices();
    let mut g = [[0.0; 3]; 8];
    for a in 0..8 {
        let f = [
            1.0 + r[a][0] * xi[0],
            1.0 + r[a][1] * xi[1],
            1.0 + r[a][2] * xi[2],
        ];
        g[a][0] = 0.125 * r[a][0] * f[1] * f[2];
        g[a][1] = 0.125 * f[0] * r[a][1] * f[2];
        g[a][2] = 0.125 * f[0] * f[1] * r[a][2];
    }
    g
}

/// Physical gradients ∇N_a and det J at reference point `xi` of the hexahedron with
/// vertices `x`. Errors when det J ≤ 0 (inverted or degenerate element).
pub fn shape_gradients(x: &[[f64; 3]; 8], xi: [f64; 3]) -> Result<([[f64; 3]; 8], f64)> {
    let dn = shape_ref_gradients(xi);
    let mut jac = [[0.0; 3]; 3];
    for a in 0..8 {
        for i in 0..3 {
            for j in 0..3 {
                jac[i][j] += x[a][i] * dn[a][j];
            }
        }
    }
    let det = jac[0][0] * (jac[1][1] * jac[2][2] - jac[1][2] * jac[2][1])
        - jac[0][1] * (jac[1][0] * jac[2][2] - jac[1][2] * jac[2][0])
        + jac[0][2] * (jac[1][0] * jac[2][1] - jac[1][1] * jac[2][0]);
    if !(det > 0.0 && det.is_finite()) {
        return Err(DeformError::Degenerate {
            what: "hex8 element has a non-positive Jacobian determinant",
            measured: vec![
                ("det J (m³)", det),
                ("ξ", xi[0]),
                ("η", xi[1]),
                ("ζ", xi[2]),
            ],
        });
    }
    // inv[j][i] = ∂ξ_j/∂x_i (cofactor formula).
    let inv = [
        [
            (jac[1][1] * jac[2][2] - jac[1][2] * jac[2][1]) / det,
            (jac[0][2] * jac[2][1] - jac[0][1] * jac[2][2]) / det,
            (jac[0][1] * jac[1][2] - jac[0][2] * jac[1][1]) / det,
        ],
        [
            (jac[1][2] * jac[2][0] - jac[1][0] * jac[2][2]) / det,
            (jac[0][0] * jac[2][2] - jac[0][2] * jac[2][0]) / det,
            (jac[0][2] * jac[1][0] - jac[0][0] * jac[1][2]) / det,
        ],
        [
            (jac[1][0] * jac[2][1] - jac[1][1] * jac[2][0]) / det,
            (jac[0][1] * jac[2][0] - jac[0][0] * jac[2][1]) / det,
            (jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0]) / det,
        ],
    ];
    let mut g = [[0.0; 3]; 8];
    for a in 0..8 {
        for i in 0..3 {
            g[a][i] = dn[a][0] * inv[0][i] + dn[a][1] * inv[1][i] + dn[a][2] * inv[2][i];
        }
    }
    Ok((g, det))
}

fn add_point(k: &mut ElementMatrix, g: &[[f64; 3]; 8], wdet: f64, lame: Lame) {
    let (lam, mu) = (lame.lambda, lame.mu);
    for a in 0..8 {
        for b in 0..8 {
            let dot = g[a][0] * g[b][0] + g[a][1] * g[b][1] + g[a][2] * g[b][2];
            for i in 0..3 {
                for j in 0..3 {
                    let mut v = lam * g[a][i] * g[b][j] + mu * g[a][j] * g[b][i];
                    if i == j {
                        v += mu * dot;
                    }
                    k[3 * a + i][3 * b + j] += wdet * v;
                }
            }
        }
    }
}

/// Stiffness matrix of one hexahedron with vertices `x` (VTK order), 27-point Gauss.
/// The general path; [`cube_stiffness`] is the same routine on a cube.
pub fn hex8_stiffness(x: &[[f64; 3]; 8], lame: Lame) -> Result<ElementMatrix> {
    let mut k = [[0.0; 24]; 24];
    for QuadPoint { xi, weight } in gauss27() {
        let (g, det) = shape_gradients(x, xi)?;
        add_point(&mut k, &g, weight * det, lame);
    }
    // Symmetrise exactly (the sum above is symmetric up to the order of products).
    for r in 0..24 {
        for c in r + 1..24 {
            let v = 0.5 * (k[r][c] + k[c][r]);
            k[r][c] = v;
            k[c][r] = v;
        }
    }
    Ok(k)
}

/// Vertices of the axis-aligned cube `[0, h]³` in VTK order.
pub fn cube_vertices(h: f64) -> [[f64; 3]; 8] {
    let mut v = [[0.0; 3]; 8];
    for (a, c) in HEX_CORNERS.iter().enumerate() {
        for d in 0..3 {
            v[a][d] = c[d] as f64 * h;
        }
    }
    v
}

/// The voxel element: stiffness of the cube of edge `h` (computed once per CT).
pub fn cube_stiffness(h: f64, lame: Lame) -> Result<ElementMatrix> {
    hex8_stiffness(&cube_vertices(h), lame)
}

/// Engineering strain `[εxx, εyy, εzz, 2εyz, 2εxz, 2εxy]` at reference point `xi` of
/// the element with vertices `x` and nodal displacements `u` (3 per node).
pub fn strain_at(x: &[[f64; 3]; 8], u: &[[f64; 3]; 8], xi: [f64; 3]) -> Result<[f64; 6]> {
    let (g, _) = shape_gradients(x, xi)?;
    let mut du = [[0.0; 3]; 3]; // du[i][j] = ∂u_i/∂x_j
    for a in 0..8 {
        for i in 0..3 {
            for j in 0..3 {
                du[i][j] += u[a][i] * g[a][j];
            }
        }
    }
    Ok([
        du[0][0],
        du[1][1],
        du[2][2],
        du[1][2] + du[2][1],
        du[0][2] + du[2][0],
        du[0][1] + du[1][0],
    ])
}
