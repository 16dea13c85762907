//! Registration without correspondences (thesis A.1.1): principal-axis frames as the
//! start, refined by point-to-point ICP with nearest neighbours from a k-d tree.

use super::kabsch::kabsch;
use super::{centroid, check_points, RigidTransform};
use crate::error::{DeformError, Result};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// Centroid, covariance eigenvalues (ascending) and eigenvectors (columns, in the same
/// order) of a point set.
pub fn pca_frame(p: &[[f64; 3]]) -> Result<(Vector3<f64>, Vector3<f64>, Matrix3<f64>)> {
    check_points(p, "rigid registration: point set")?;
    let c = centroid(p);
    let mut cov = Matrix3::zeros();
    for x in p {
        let d = Vector3::from(*x) - c;
        cov += d * d.transpose() / p.len() as f64;
    }
    // nalgebra returns the eigenpairs unordered.
    let e = SymmetricEigen::new(cov);
    let mut order = [0, 1, 2];
    order.sort_by(|&i, &j| e.eigenvalues[i].total_cmp(&e.eigenvalues[j]));
    let vals = Vector3::from(order.map(|i| e.eigenvalues[i]));
    let vecs = Matrix3::from_columns(&order.map(|i| e.eigenvectors.column(i).into_owned()));
    Ok((c, vals, vecs))
}

/// Parameters of the ICP refinement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IcpParams {
    /// Iteration limit per hypothesis (default 200).
    pub max_iterations: usize,
    /// Stop when the RMS changes by less than this fraction of itself (default 1e-12)
    /// or the nearest-neighbour pairs repeat.
    pub rel_tolerance: f64,
}

impl Default for IcpParams {
    fn default() -> Self {
        IcpParams {
            max_iterations: 200,
            rel_tolerance: 1e-12,
        }
    }
}

/// Result of [`register_without_correspondences`].
#[derive(Clone, Debug, PartialEq)]
pub struct Registration {
    /// The best transform, `target ≈ T(source)`.
    pub transform: RigidTransform,
    /// Nearest-neighbour RMS distance at the end of ICP, metres.
    pub rms_m: f64,
    /// ICP iterations of the kept hypothesis.
    pub iterations: usize,
    /// Eigenvector signs `D` of the kept hypothesis.
    pub signs: [f64; 3],
    /// Final RMS of every hypothesis tried (same order as tried).
    pub hypothesis_rms_m: Vec<f64>,
}

/// Nearest-neighbour pairs `(source index, target index)` between the transformed
/// source and the target, from the smaller set into the larger (a k-d tree over the
/// larger set, exact nearest neighbour).
fn nearest_pairs(src_t: &[[f64; 3]], target: &[[f64; 3]]) -> (Vec<(usize, usize)>, f64) {
    let from_target = target.len() <= src_t.len();
    let (queries, set) = if from_target {
        (target, src_t)
    } else {
        (src_t, target)
    };
    let tree = kiddo::ImmutableKdTree::<f64, 3>::new_from_slice(set)
        .expect("k-d tree: its only error is more than 2³² points");
    let mut pairs = Vec::with_capacity(queries.len());
    let mut ss = 0.0;
    for (k, x) in queries.iter().enumerate() {
        let i = tree
            .query(x)
            .nearest_one::<kiddo::SquaredEuclidean<f64>>()
            .execute()
            .item as usize;
        // The squared distance as the pairs' own difference, not the tree's sum.
        ss += (Vector3::from(*x) - Vector3::from(set[i])).norm_squared();
        pairs.push(if from_target { (i, k) } else { (k, i) });
    }
    let rms = (ss / pairs.len() as f64).sqrt();
    (pairs, rms)
}

/// ICP from `start`: returns the transform, the final RMS and the iteration count.
pub fn icp(
    source: &[[f64; 3]],
    target: &[[f64; 3]],
    start: RigidTransform,
    params: &IcpParams,
) -> Result<(RigidTransform, f64, usize)> {
    let mut t = start;
    let mut last_pairs = Vec::new();
    let mut last_rms = f64::INFINITY;
    for it in 0..params.max_iterations {
        let src_t: Vec<[f64; 3]> = source.iter().map(|x| t.apply(*x)).collect();
        let (pairs, rms) = nearest_pairs(&src_t, target);
        if pairs == last_pairs || (last_rms - rms).abs() <= params.rel_tolerance * rms {
            return Ok((t, rms, it));
        }
        let a: Vec<[f64; 3]> = pairs.iter().map(|&(i, _)| source[i]).collect();
        let b: Vec<[f64; 3]> = pairs.iter().map(|&(_, j)| target[j]).collect();
        t = match kabsch(&a, &b) {
            Ok(t) => t,
            // Many points matched to few (degenerate pairing): keep the last transform.
            Err(_) => return Ok((t, rms, it)),
        };
        last_pairs = pairs;
        last_rms = rms;
    }
    let src_t: Vec<[f64; 3]> = source.iter().map(|x| t.apply(*x)).collect();
    let (_, rms) = nearest_pairs(&src_t, target);
    Ok((t, rms, params.max_iterations))
}

/// PCA start with every proper sign hypothesis, each refined by ICP; the best is kept
/// (see the module doc). `target ≈ T(source)`; the two sets need not have the same
/// size or order.
pub fn register_without_correspondences(
    source: &[[f64; 3]],
    target: &[[f64; 3]],
    params: &IcpParams,
) -> Result<Registration> {
    check_points(source, "rigid registration: source points")?;
    check_points(target, "rigid registration: target points")?;
    let (_, _, es) = pca_frame(source)?;
    let (_, _, et) = pca_frame(target)?;
    register_from_frames(source, target, &es, &et, params)
}

/// As [`register_without_correspondences`], with given principal-axis frames (columns),
/// whose signs are arbitrary: used by tests to flip them at random.
pub fn register_from_frames(
    source: &[[f64; 3]],
    target: &[[f64; 3]],
    frame_source: &Matrix3<f64>,
    frame_target: &Matrix3<f64>,
    params: &IcpParams,
) -> Result<Registration> {
    check_points(source, "rigid registration: source points")?;
    check_points(target, "rigid registration: target points")?;
    let (ca, cb) = (centroid(source), centroid(target));
    let mut best: Option<Registration> = None;
    let mut all = Vec::new();
    for code in 0..8u32 {
        let signs: [f64; 3] = std::array::from_fn(|k| if code >> k & 1 == 1 { -1.0 } else { 1.0 });
        // R0 = E_t D E_sᵀ
        let r0 =
            frame_target * Matrix3::from_diagonal(&Vector3::from(signs)) * frame_source.transpose();
        if r0.determinant() < 0.0 {
            continue;
        }
        let start = RigidTransform {
            rotation: r0,
            translation: cb - r0 * ca,
            scale: 1.0,
        };
        let (t, rms, iterations) = icp(source, target, start, params)?;
        all.push(rms);
        if best.as_ref().is_none_or(|b| rms < b.rms_m) {
            best = Some(Registration {
                transform: t,
                rms_m: rms,
                iterations,
                signs,
                hypothesis_rms_m: Vec::new(),
            });
        }
    }
    let mut best = best.ok_or_else(|| DeformError::NoSolution {
        what: "rigid registration: no proper sign hypothesis",
        searched: vec![("hypotheses", all.len() as f64)],
    })?;
    best.hypothesis_rms_m = all;
    Ok(best)
}
