//! Small dense linear algebra used by the geometry modules (stereo, registration,
//! surfaces, quality): 3-vectors, 3×3 matrices, Rodrigues' formula, a cyclic Jacobi
//! eigensolver for small symmetric matrices, and a Cholesky solve for small SPD systems.
//!
//! Everything here is allocation-free or allocates only `n×n` scratch; none of it is
//! meant for large matrices.

// `!(x > 0.0)` is deliberate: it rejects NaN as well. Index loops mirror the formulas.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

/// A 3-vector.
pub type V3 = [f64; 3];
/// A 3×3 matrix, row major: `m[row][col]`.
pub type M3 = [[f64; 3]; 3];

/// The identity.
pub const I3: M3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

#[inline]
pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline]
pub fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}
#[inline]
pub fn dist(a: V3, b: V3) -> f64 {
    norm(sub(a, b))
}

/// `m · v`.
#[inline]
pub fn mul_v(m: &M3, v: V3) -> V3 {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

/// `mᵀ · v`.
#[inline]
pub fn mul_tv(m: &M3, v: V3) -> V3 {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}

/// `a · b`.
pub fn mul(a: &M3, b: &M3) -> M3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    c
}

/// `aᵀ`.
pub fn transpose(a: &M3) -> M3 {
    let mut t = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            t[i][j] = a[j][i];
        }
    }
    t
}

/// Determinant.
pub fn det(r: &M3) -> f64 {
    r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0])
}

/// Rotation matrix of a rotation vector (axis · angle), Rodrigues' formula
/// `R = I + sin θ [k]× + (1 − cos θ) [k]×²`.
pub fn rodrigues(w: V3) -> M3 {
    let th = norm(w);
    if th < 1e-300 {
        return I3;
    }
    let k = scale(w, 1.0 / th);
    let (s, c) = th.sin_cos();
    let kx = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]];
    let kx2 = mul(&kx, &kx);
    let mut r = I3;
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] += s * kx[i][j] + (1.0 - c) * kx2[i][j];
        }
    }
    r
}

/// Rotation vector of a rotation matrix (inverse of [`rodrigues`]). Accurate for
/// angles in `[0, π)`; uses `atan2(sin, cos)` of the angle.
pub fn rodrigues_inv(r: &M3) -> V3 {
    let v = [r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]];
    let s = 0.5 * norm(v);
    let c = 0.5 * (r[0][0] + r[1][1] + r[2][2] - 1.0);
    let th = s.atan2(c);
    if s < 1e-12 {
        if c > 0.0 {
            return scale(v, 0.5); // small angle: θ k ≈ v / 2
        }
        // θ ≈ π: axis from the diagonal of (R + I) / 2 = k kᵀ.
        let mut k = [
            ((r[0][0] + 1.0) * 0.5).max(0.0).sqrt(),
            ((r[1][1] + 1.0) * 0.5).max(0.0).sqrt(),
            ((r[2][2] + 1.0) * 0.5).max(0.0).sqrt(),
        ];
        if r[0][1] < 0.0 {
            k[1] = -k[1];
        }
        if r[0][2] < 0.0 {
            k[2] = -k[2];
        }
        return scale(k, std::f64::consts::PI);
    }
    scale(v, th / (2.0 * s))
}

/// Eigen-decomposition of a small symmetric matrix (`n×n`, row major in `a`) by
/// cyclic Jacobi rotations. Returns eigenvalues in ascending order and the matching
/// eigenvectors as the columns of a row-major `n×n` matrix.
pub fn sym_eigen(a: &[f64], n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut m = a.to_vec();
    let mut v = vec![0.0; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    for _sweep in 0..100 {
        let mut off = 0.0;
        let mut diag = 0.0;
        for i in 0..n {
            diag += m[i * n + i] * m[i * n + i];
            for j in (i + 1)..n {
                off += m[i * n + j] * m[i * n + j];
            }
        }
        if off <= 1e-32 * diag || off == 0.0 {
            break;
        }
        for p in 0..n {
            for q in (p + 1)..n {
                let apq = m[p * n + q];
                if apq == 0.0 {
                    continue;
                }
                let app = m[p * n + p];
                let aqq = m[q * n + q];
                let theta = (aqq - app) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let akp = m[k * n + p];
                    let akq = m[k * n + q];
                    m[k * n + p] = c * akp - s * akq;
                    m[k * n + q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let apk = m[p * n + k];
                    let aqk = m[q * n + k];
                    m[p * n + k] = c * apk - s * aqk;
                    m[q * n + k] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let vkp = v[k * n + p];
                    let vkq = v[k * n + q];
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| m[i * n + i].total_cmp(&m[j * n + j]));
    let vals = order.iter().map(|&i| m[i * n + i]).collect();
    let mut vecs = vec![0.0; n * n];
    for (newc, &oldc) in order.iter().enumerate() {
        for r in 0..n {
            vecs[r * n + newc] = v[r * n + oldc];
        }
    }
    (vals, vecs)
}

/// Eigen-decomposition of a symmetric 3×3 matrix: ascending eigenvalues and a matrix
/// whose *columns* are the unit eigenvectors.
pub fn sym_eigen3(a: &M3) -> (V3, M3) {
    let flat: Vec<f64> = a.iter().flatten().copied().collect();
    let (vals, vecs) = sym_eigen(&flat, 3);
    let mut e = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            e[i][j] = vecs[i * 3 + j];
        }
    }
    ([vals[0], vals[1], vals[2]], e)
}

/// Solves `a x = b` in place for a small symmetric positive definite `a` (`n×n`, row
/// major; overwritten by its Cholesky factor). Returns `false` when `a` is not
/// numerically positive definite.
#[inline(always)]
pub fn cholesky_solve(a: &mut [f64], b: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if !(d > 0.0) {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in (j + 1)..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i * n + k] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in (i + 1)..n {
            s -= a[k * n + i] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    true
}

/// `e^x` in place for a batch of exponents `x ≤ 0` (Gaussian weights), written so the
/// loop vectorises: Cody–Waite reduction `x = k ln 2 + r`, |r| ≤ ln2/2, the degree-13
/// Taylor polynomial of `e^r` (truncation < 2e-16 relative), and `2^k` from the exponent
/// bits. Agrees with `f64::exp` to a few ulp on [−708, 0]; below −708 (where `e^x` is
/// subnormal, < 3e-308) it returns 0. Any NaN or positive input gives NaN, so misuse
/// cannot pass silently.
#[inline(always)]
pub fn exp_nonpositive_in_place(x: &mut [f64]) {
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

/// Inverse of a 2×2 matrix (`None` when singular).
pub fn inv2(m: [[f64; 2]; 2]) -> Option<[[f64; 2]; 2]> {
    let d = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    if d == 0.0 || !d.is_finite() {
        return None;
    }
    Some([[m[1][1] / d, -m[0][1] / d], [-m[1][0] / d, m[0][0] / d]])
}

#[cfg(test)]
mod tests {

    #[test]
    fn batched_exp_matches_libm_to_a_few_ulp() {
        let mut xs: Vec<f64> = (0..200_001)
            .map(|i| -708.0 * i as f64 / 200_000.0)
            .collect();
        xs.extend([0.0, -1e-300, -0.5 * std::f64::consts::LN_2, -1e-8]);
        let mut e = xs.clone();
        exp_nonpositive_in_place(&mut e);
        let worst = xs
            .iter()
            .zip(&e)
            .map(|(x, y)| (y / x.exp() - 1.0).abs())
            .fold(0.0f64, f64::max);
        assert!(worst < 1e-15, "max relative error {worst:e}");
        let mut odd = [-800.0, 1.0, f64::NAN];
        exp_nonpositive_in_place(&mut odd);
        assert_eq!(odd[0], 0.0);
        assert!(odd[1].is_nan() && odd[2].is_nan());
    }

    use super::*;

    #[test]
    fn rodrigues_round_trip_and_orthonormal() {
        for w in [[0.1, -0.2, 0.3], [1e-9, 0.0, 2e-9], [0.0, 3.0, 0.0]] {
            let r = rodrigues(w);
            let rtr = mul(&transpose(&r), &r);
            for i in 0..3 {
                for j in 0..3 {
                    assert!((rtr[i][j] - I3[i][j]).abs() < 1e-15);
                }
            }
            assert!((det(&r) - 1.0).abs() < 1e-14);
            let w2 = rodrigues_inv(&r);
            assert!(dist(w, w2) < 1e-14, "{w:?} {w2:?}");
        }
        // Rotation of x by 90° about z is y (an independent check of the sign).
        let r = rodrigues([0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        assert!(dist(mul_v(&r, [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0]) < 1e-15);
    }

    #[test]
    fn jacobi_eigen_of_known_matrix() {
        // Q diag(1,2,5) Qᵀ with Q a known rotation.
        let q = rodrigues([0.3, -0.5, 0.2]);
        let d = [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 5.0]];
        let a = mul(&mul(&q, &d), &transpose(&q));
        let (vals, e) = sym_eigen3(&a);
        assert!((vals[0] - 1.0).abs() < 1e-13 && (vals[1] - 2.0).abs() < 1e-13);
        assert!((vals[2] - 5.0).abs() < 1e-13);
        for c in 0..3 {
            let ec = [e[0][c], e[1][c], e[2][c]];
            let qc = [q[0][c], q[1][c], q[2][c]];
            assert!((dot(ec, qc).abs() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn cholesky_solves_spd() {
        let mut a = vec![4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0];
        let x = [1.0, -2.0, 3.0];
        let a0 = a.clone();
        let mut b: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|j| a0[i * 3 + j] * x[j]).sum())
            .collect();
        assert!(cholesky_solve(&mut a, &mut b, 3));
        for i in 0..3 {
            assert!((b[i] - x[i]).abs() < 1e-14);
        }
    }
}
