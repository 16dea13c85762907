//! Gauss–Legendre quadrature on the reference cell [−1, 1]³ (thesis A.2.1).
//!
//! The 1-D 3-point rule has nodes 0, ±√(3/5) and weights 8/9, 5/9, 5/9; it integrates
//! polynomials of degree ≤ 5 exactly. The 27-point rule is its tensor product,
//! `∫ f dξ dη dζ ≈ Σ_{i,j,k} w_i w_j w_k f(ξ_i, ξ_j, ξ_k)`.
//!
//! For an undistorted (affine) hexahedron the stiffness integrand is a polynomial of
//! degree ≤ 2 in each reference coordinate, so 2×2×2 and 27 points give the same
//! matrix to round-off; the extra points matter only for distorted (general) hexes.

/// Nodes of the 1-D 3-point Gauss–Legendre rule on [−1, 1].
pub const GAUSS3_POINTS: [f64; 3] = [-0.774_596_669_241_483_4, 0.0, 0.774_596_669_241_483_4];
/// Weights of the 1-D 3-point Gauss–Legendre rule (sum 2).
pub const GAUSS3_WEIGHTS: [f64; 3] = [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0];

/// One quadrature point: reference coordinates and weight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuadPoint {
    /// (ξ, η, ζ) in [−1, 1]³.
    pub xi: [f64; 3],
    /// Product weight w_i w_j w_k (the 27 weights sum to 8, the cell volume).
    pub weight: f64,
}

/// The 27-point tensor Gauss rule, ξ index fastest.
pub fn gauss27() -> [QuadPoint; 27] {
    let mut out = [QuadPoint {
        xi: [0.0; 3],
        weight: 0.0,
    }; 27];
    for k in 0..3 {
        for j in 0..3 {
            for i in 0..3 {
                out[i + 3 * (j + 3 * k)] = QuadPoint {
                    xi: [GAUSS3_POINTS[i], GAUSS3_POINTS[j], GAUSS3_POINTS[k]],
                    weight: GAUSS3_WEIGHTS[i] * GAUSS3_WEIGHTS[j] * GAUSS3_WEIGHTS[k],
                };
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ∫_{[−1,1]³} ξ⁴ η² ζ⁰ = (2/5)(2/3)(2) exactly (degree ≤ 5 per axis).
    #[test]
    fn integrates_degree_five_exactly() {
        let q = gauss27();
        let sum_w: f64 = q.iter().map(|p| p.weight).sum();
        assert!((sum_w - 8.0).abs() < 1e-14);
        let v: f64 = q
            .iter()
            .map(|p| p.weight * p.xi[0].powi(4) * p.xi[1].powi(2))
            .sum();
        assert!((v - 0.4 * (2.0 / 3.0) * 2.0).abs() < 1e-14);
        let odd: f64 = q.iter().map(|p| p.weight * p.xi[2].powi(5)).sum();
        assert!(odd.abs() < 1e-15);
    }
}
