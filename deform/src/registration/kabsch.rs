//! Rigid (and similarity) transforms with known correspondences: Kabsch and Umeyama by
//! the SVD of the cross-covariance, and the covariance-weighted fit (module doc of
//! [`super`]).

use super::icp::pca_frame;
use super::{centroid, check_points, RigidTransform};
use crate::error::{DeformError, Result};
use nalgebra::{Matrix3, Rotation3, Vector3};

/// Rigid transform with known correspondences: `target[i] ≈ R source[i] + t`.
pub fn kabsch(source: &[[f64; 3]], target: &[[f64; 3]]) -> Result<RigidTransform> {
    umeyama(source, target, false)
}

/// Rigid transform with known correspondences and a 3×3 weight per pair: the proper
/// `(R, t)` minimising `Σ_i (R a_i + t − b_i)ᵀ W_i (R a_i + t − b_i)` (`W_i` symmetric
/// positive semi-definite, e.g. the inverse stereo covariance of `b_i`). With
/// anisotropic weights there is no closed form: Gauss–Newton from [`kabsch`], updating
/// `R ← exp([ω]×) R`, `t ← t + δt` with the 6×6 normal equations of the linearised
/// residual `ω × (R a_i) + δt`, until the step moves no point by more than 10⁻¹² of the
/// points' extent (at most 100 steps; the cost never rises: a step that would raise
/// it is halved). Errors as [`kabsch`], and for a weight count that differs from the
/// points'.
pub fn kabsch_weighted(
    source: &[[f64; 3]],
    target: &[[f64; 3]],
    weights: &[[[f64; 3]; 3]],
) -> Result<RigidTransform> {
    crate::error::check_len(
        "weighted rigid registration: weights (one per point)",
        weights.len(),
        source.len(),
    )?;
    let mut tr = kabsch(source, target)?;
    // The weights are row-major plain data; as matrices once.
    let weights: Vec<Matrix3<f64>> = weights
        .iter()
        .map(|w| Matrix3::from_row_slice(w.as_flattened()))
        .collect();
    let extent = source
        .iter()
        .map(|a| (Vector3::from(*a) - centroid(source)).norm())
        .fold(0.0f64, f64::max)
        .max(1e-300);
    let cost = |tr: &RigidTransform| -> f64 {
        source
            .iter()
            .zip(target)
            .zip(&weights)
            .map(|((a, b), w)| {
                let r = tr.rotation * Vector3::from(*a) + tr.translation - Vector3::from(*b);
                r.dot(&(w * r))
            })
            .sum()
    };
    let mut current = cost(&tr);
    for _ in 0..100 {
        let mut n = nalgebra::Matrix6::<f64>::zeros();
        let mut rhs = nalgebra::Vector6::<f64>::zeros();
        for ((a, b), w) in source.iter().zip(target).zip(&weights) {
            let q = tr.rotation * Vector3::from(*a);
            let r = q + tr.translation - Vector3::from(*b);
            // J = [−[q]× | I].
            let mut j = nalgebra::Matrix3x6::<f64>::zeros();
            j.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&(-q.cross_matrix()));
            j.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&Matrix3::identity());
            n += j.transpose() * (w * j);
            rhs -= j.transpose() * (w * r);
        }
        let nm = faer::Mat::<f64>::from_fn(6, 6, |i, k| n[(i, k)]);
        let bm = faer::Mat::<f64>::from_fn(6, 1, |i, _| rhs[i]);
        let x = crate::dense::lu_solve(nm.as_ref(), bm.as_ref());
        let mut step: [f64; 6] = std::array::from_fn(|i| x[(i, 0)]);
        if step.iter().any(|v| !v.is_finite()) {
            return Err(DeformError::Degenerate {
                what: "weighted rigid registration: the weights do not fix the rigid motion \
                       (singular normal equations)",
                measured: vec![("points", source.len() as f64)],
            });
        }
        let mut accepted = false;
        for _ in 0..30 {
            let w = Vector3::new(step[0], step[1], step[2]);
            let cand = RigidTransform {
                rotation: Rotation3::from_scaled_axis(w).matrix() * tr.rotation,
                translation: tr.translation + Vector3::new(step[3], step[4], step[5]),
                scale: 1.0,
            };
            let c = cost(&cand);
            if c <= current {
                tr = cand;
                current = c;
                accepted = true;
                break;
            }
            step.iter_mut().for_each(|v| *v *= 0.5);
        }
        let moved = (step[0].powi(2) + step[1].powi(2) + step[2].powi(2)).sqrt() * extent
            + (step[3].powi(2) + step[4].powi(2) + step[5].powi(2)).sqrt();
        if !accepted || moved <= 1e-12 * extent {
            break;
        }
    }
    Ok(tr)
}

/// Similarity (`with_scale`) or rigid transform with known correspondences (see the
/// module doc). Errors for fewer than 3 pairs, mismatched lengths, non-finite input or
/// collinear points.
pub fn umeyama(
    source: &[[f64; 3]],
    target: &[[f64; 3]],
    with_scale: bool,
) -> Result<RigidTransform> {
    crate::error::check_len(
        "rigid registration: target points (one per source point)",
        target.len(),
        source.len(),
    )?;
    check_points(source, "rigid registration: source points")?;
    check_points(target, "rigid registration: target points")?;
    let (ca, cb) = (centroid(source), centroid(target));
    let mut h = Matrix3::zeros();
    let mut saa = 0.0;
    for (a, b) in source.iter().zip(target) {
        let (a, b) = (Vector3::from(*a) - ca, Vector3::from(*b) - cb);
        saa += a.dot(&a);
        h += a * b.transpose();
    }
    // Collinearity: the source scatter must span a plane.
    let (_, vals, _) = pca_frame(source)?;
    if !(vals[1] > 1e-12 * vals[2]) {
        return Err(DeformError::Degenerate {
            what: "rigid registration: the source points are collinear (rotation undetermined)",
            measured: vec![
                ("second scatter eigenvalue (m²)", vals[1]),
                ("largest scatter eigenvalue (m²)", vals[2]),
            ],
        });
    }
    // H = U S Vᵀ (singular values descending); R = V diag(1, 1, d) Uᵀ with
    // d = sign det(V Uᵀ), so the least-determined axis flips instead of a reflection.
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(DeformError::Degenerate {
            what: "rigid registration: the SVD of the cross-covariance failed",
            measured: vec![("points", source.len() as f64)],
        });
    };
    let d = (v_t.transpose() * u.transpose()).determinant().signum();
    let r = v_t.transpose() * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let s = if with_scale {
        let mut num = 0.0;
        for (a, b) in source.iter().zip(target) {
            num += (Vector3::from(*b) - cb).dot(&(r * (Vector3::from(*a) - ca)));
        }
        num / saa
    } else {
        1.0
    };
    Ok(RigidTransform {
        rotation: r,
        translation: cb - r * ca * s,
        scale: s,
    })
}
