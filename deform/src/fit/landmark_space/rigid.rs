//! The rigid modes in the landmark space: the exact rigid block of `F`, and the
//! landmark stiffness `G = F⁻¹ − cI` with those modes dropped.

use super::super::FitError;
use super::ascending_eigen;
use crate::error::Result;
use crate::landmark_selection::LandmarkSelection;
use crate::mesh::HexMesh;
use faer::Mat;

/// Replaces the rigid block of the computed `F` by its exact value.
///
/// For a rigid motion `r` (`Kr = 0`), `K₀r = cHᵀHr`, so `Φ(Hr) = r/c` and
/// `F(Hr) = Hr/c` exactly. With `Q` an orthonormal basis of `range(HR)` (R: the six
/// rigid modes) and `P = I − QQᵀ`, the exact `F` equals `QQᵀ/c + PFP`. Using this form
/// removes the rounding of `I − cF` on `range(HR)`, which the solve would otherwise
/// amplify by `c/Θ` at small θ, and makes the strain energy of rigid fits exactly 0.
pub(super) fn deflate_rigid(
    f: &mut [f64],
    m: usize,
    mesh: &HexMesh,
    h: &LandmarkSelection,
    c: f64,
) -> Vec<f64> {
    let n = mesh.node_count() as f64;
    let mut centre = [0.0; 3];
    for x in &mesh.nodes {
        for d in 0..3 {
            centre[d] += x[d] / n;
        }
    }
    let mut ext = 0.0f64;
    for x in &h.centres {
        for d in 0..3 {
            ext = ext.max((x[d] - centre[d]).abs());
        }
    }
    let ext = if ext > 0.0 { ext } else { 1.0 };
    // HR: the rigid modes evaluated at the rows' weighted node centroids (exact: the
    // modes are affine and each row's weights sum to 1).
    let mut q = vec![vec![0.0; m]; 6];
    for (r, x) in h.centres.iter().enumerate() {
        let y = [
            (x[0] - centre[0]) / ext,
            (x[1] - centre[1]) / ext,
            (x[2] - centre[2]) / ext,
        ];
        for d in 0..3 {
            q[d][3 * r + d] = 1.0;
        }
        // ω = e_k: ω × y
        q[3][3 * r + 1] = -y[2];
        q[3][3 * r + 2] = y[1];
        q[4][3 * r] = y[2];
        q[4][3 * r + 2] = -y[0];
        q[5][3 * r] = -y[1];
        q[5][3 * r + 1] = y[0];
    }
    // Modified Gram–Schmidt, twice.
    for _ in 0..2 {
        for a in 0..6 {
            for b in 0..a {
                let dot: f64 = (0..m).map(|i| q[a][i] * q[b][i]).sum();
                for i in 0..m {
                    q[a][i] -= dot * q[b][i];
                }
            }
            let nrm = q[a].iter().map(|v| v * v).sum::<f64>().sqrt();
            for v in &mut q[a] {
                *v /= nrm;
            }
        }
    }
    // PFP = F − Q(QᵀF) − (FQ)Qᵀ + Q(QᵀFQ)Qᵀ
    let mut pfp = vec![0.0; m * m];
    let fq: Vec<Vec<f64>> = q
        .iter()
        .map(|qa| {
            (0..m)
                .map(|i| (0..m).map(|j| f[i * m + j] * qa[j]).sum())
                .collect()
        })
        .collect();
    let mut qfq = [[0.0; 6]; 6];
    for a in 0..6 {
        for b in 0..6 {
            qfq[a][b] = (0..m).map(|i| q[a][i] * fq[b][i]).sum();
        }
    }
    for i in 0..m {
        for j in 0..m {
            let mut v = f[i * m + j];
            for a in 0..6 {
                v -= q[a][i] * fq[a][j] + fq[a][i] * q[a][j];
                for b in 0..6 {
                    v += q[a][i] * qfq[a][b] * q[b][j];
                }
            }
            pfp[i * m + j] = v;
        }
    }
    for i in 0..m {
        for j in i + 1..m {
            let v = 0.5 * (pfp[i * m + j] + pfp[j * m + i]);
            pfp[i * m + j] = v;
            pfp[j * m + i] = v;
        }
    }
    for i in 0..m {
        for j in 0..m {
            let mut v = pfp[i * m + j];
            for qa in &q {
                v += qa[i] * qa[j] / c;
            }
            f[i * m + j] = v;
        }
    }
    pfp
}

/// `G = F⁻¹ − cI = (PFP)⁺ − cP` from the eigen-decomposition of `PFP`, whose 6
/// smallest eigenvalues belong to `range(HR)` (exactly zero in exact arithmetic) and
/// are dropped: `G = Σ_{k ≥ 6} (1/λ_k − c) w_k w_kᵀ`.
pub(super) fn landmark_stiffness(pfp: &[f64], m: usize, c: f64) -> Result<Vec<f64>> {
    let a = Mat::<f64>::from_fn(m, m, |i, j| pfp[i * m + j]);
    let (lam, w) = ascending_eigen(a, "F")?;
    let mut g = vec![0.0; m * m];
    for k in 6..m {
        if lam[k].is_nan() || lam[k] <= 0.0 {
            return Err(FitError::Factorization(format!(
                "F is not positive definite off the rigid modes (eigenvalue {:e})",
                lam[k]
            ))
            .into());
        }
        let gk = (1.0 / lam[k] - c).max(0.0);
        for i in 0..m {
            let wi = gk * w[i * m + k];
            for j in 0..m {
                g[i * m + j] += wi * w[j * m + k];
            }
        }
    }
    Ok(g)
}
