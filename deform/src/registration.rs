//! Rigid registration of the CT landmarks to the stereo landmarks (thesis 3.1.3, A.1.1).
//!
//! **With correspondences** ([`kabsch`], [`umeyama`]): minimise `Σ |s R aᵢ + t − bᵢ|²`
//! over proper rotations `R` (det = +1), translations `t` (and optionally a scale `s`).
//! With centroids `ā, b̄` and centred points `a'ᵢ, b'ᵢ`, the cross-covariance
//! `H = Σ a'ᵢ b'ᵢᵀ = U S Vᵀ` (SVD, singular values descending) gives
//! `R = V diag(1, 1, d) Uᵀ` with `d = sign det(V Uᵀ)` (Kabsch 1976; Umeyama 1991): the
//! correction `d` flips the axis of the least singular value, so a reflection can
//! never come out.
//! Then `s = Σ b'ᵢ·R a'ᵢ / Σ |a'ᵢ|²` (Umeyama) or 1, and `t = b̄ − s R ā`.
//!
//! **Without correspondences** ([`register_without_correspondences`]): the thesis's
//! start (A.1.1) aligns the principal axes (eigenvectors of the covariance of each point
//! set) and the centroids, `R₀ = E_b D E_aᵀ`, `t₀ = b̄ − R₀ ā`, where the eigenvector
//! signs `D = diag(±1, ±1, ±1)` were given by the user (`rev`). Here every sign choice
//! that makes `R₀` a proper rotation (4 of the 8) is tried, each refined by ICP
//! (point-to-point: the points of the smaller set are matched to their nearest
//! neighbours in the larger (exact, by a k-d tree), as the thesis does by choosing the
//! ICP "model"; then [`kabsch`] on the pairs; repeated until the RMS stops changing), and the hypothesis
//! with the least final RMS is kept.
//!
//! **Suggested correspondence** ([`suggest_correspondence`]): after registration, the
//! one-to-one assignment of the smaller set to the larger with least total squared
//! distance (Hungarian algorithm, [`hungarian`]; kept here because the crates'
//! Kuhn–Munkres, e.g. `pathfinding`, needs integer weights). It is a *suggestion*: nearest points
//! after a rigid fit of a shape that has since deformed can be wrong, so the caller
//! shows it for review rather than using it silently.

// `!(x > 0.0)` is deliberate: it rejects NaN as well. Index loops mirror the formulas.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use crate::error::{DeformError, Result};
use nalgebra::{Matrix3, Rotation3, SymmetricEigen, UnitQuaternion, Vector3};

/// `x ↦ s R x + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidTransform {
    /// Proper rotation.
    pub rotation: Matrix3<f64>,
    /// Translation, metres.
    pub translation: Vector3<f64>,
    /// Scale (1 for a rigid transform).
    pub scale: f64,
}

impl RigidTransform {
    /// The identity.
    pub fn identity() -> Self {
        RigidTransform {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
            scale: 1.0,
        }
    }

    /// Applies the transform to a point.
    pub fn apply(&self, x: [f64; 3]) -> [f64; 3] {
        (self.rotation * Vector3::from(x) * self.scale + self.translation).into()
    }

    /// Applies the inverse of a rigid transform (`scale` 1) to a point: `Rᵀ(y − t)`.
    pub fn apply_inverse(&self, y: [f64; 3]) -> [f64; 3] {
        (self.rotation.tr_mul(&(Vector3::from(y) - self.translation))).into()
    }

    /// Angle (radians) of the rotation `R_selfᵀ R_other`.
    pub fn rotation_angle_to(&self, other: &RigidTransform) -> f64 {
        // Through the unit quaternion, whose angle is 2 atan2(|v|, |w|): accurate also
        // for tiny angles, where acos of the trace (`Rotation3::angle`) loses half the
        // digits.
        let d = Rotation3::from_matrix_unchecked(self.rotation.tr_mul(&other.rotation));
        UnitQuaternion::from_rotation_matrix(&d).angle()
    }
}

fn centroid(p: &[[f64; 3]]) -> Vector3<f64> {
    let mut c = Vector3::zeros();
    for x in p {
        c += Vector3::from(*x);
    }
    c / p.len() as f64
}

fn check_points(p: &[[f64; 3]], what: &str) -> Result<()> {
    if p.len() < 3 {
        return Err(DeformError::Invalid(format!(
            "rigid registration: {what} has {} points, at least 3 non-collinear are needed",
            p.len()
        )));
    }
    if let Some(i) = p.iter().position(|x| x.iter().any(|v| !v.is_finite())) {
        return Err(DeformError::Invalid(format!(
            "rigid registration: {what} point {i} is not finite: {:?}",
            p[i]
        )));
    }
    Ok(())
}

/// Centroid, covariance eigenvalues (ascending) and eigenvectors (columns, in the same
/// order) of a point set.
pub fn pca_frame(p: &[[f64; 3]]) -> Result<(Vector3<f64>, Vector3<f64>, Matrix3<f64>)> {
    check_points(p, "point set")?;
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
    if weights.len() != source.len() {
        return Err(DeformError::Invalid(format!(
            "weighted rigid registration: {} weights for {} points",
            weights.len(),
            source.len()
        )));
    }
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
            return Err(DeformError::Invalid(
                "weighted rigid registration: the weights do not fix the rigid motion".into(),
            ));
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
    if source.len() != target.len() {
        return Err(DeformError::Invalid(format!(
            "rigid registration: {} source points but {} target points",
            source.len(),
            target.len()
        )));
    }
    check_points(source, "source")?;
    check_points(target, "target")?;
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
        return Err(DeformError::Invalid(
            "rigid registration: the source points are collinear (rotation undetermined)".into(),
        ));
    }
    // H = U S Vᵀ (singular values descending); R = V diag(1, 1, d) Uᵀ with
    // d = sign det(V Uᵀ), so the least-determined axis flips instead of a reflection.
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(DeformError::Invalid(
            "rigid registration: the SVD of the cross-covariance failed".into(),
        ));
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
    check_points(source, "source")?;
    check_points(target, "target")?;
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
    check_points(source, "source")?;
    check_points(target, "target")?;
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
    let mut best = best.ok_or_else(|| {
        DeformError::Invalid("rigid registration: no proper sign hypothesis".into())
    })?;
    best.hypothesis_rms_m = all;
    Ok(best)
}

/// Optimal assignment for a `rows × cols` cost matrix (row major), `rows ≤ cols`:
/// `result[r]` is the column of row `r`, minimising the total cost (Hungarian algorithm
/// with potentials, O(rows² · cols)).
pub fn hungarian(cost: &[f64], rows: usize, cols: usize) -> Result<Vec<usize>> {
    if rows > cols || cost.len() != rows * cols {
        return Err(DeformError::Invalid(format!(
            "assignment: cost matrix {rows}×{cols} (len {}) must have rows ≤ cols",
            cost.len()
        )));
    }
    if cost.iter().any(|c| !c.is_finite()) {
        return Err(DeformError::Invalid("assignment: non-finite cost".into()));
    }
    // 1-based potentials formulation (rows = "workers", cols = "jobs").
    let inf = f64::INFINITY;
    let mut u = vec![0.0; rows + 1];
    let mut v = vec![0.0; cols + 1];
    let mut p = vec![0usize; cols + 1]; // p[j] = row assigned to column j (1-based)
    let mut way = vec![0usize; cols + 1];
    for i in 1..=rows {
        p[0] = i;
        let mut j0 = 0usize;
        let mut minv = vec![inf; cols + 1];
        let mut used = vec![false; cols + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = inf;
            let mut j1 = 0usize;
            for j in 1..=cols {
                if !used[j] {
                    let cur = cost[(i0 - 1) * cols + (j - 1)] - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=cols {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![0usize; rows];
    for j in 1..=cols {
        if p[j] != 0 {
            out[p[j] - 1] = j - 1;
        }
    }
    Ok(out)
}

/// One suggested pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SuggestedMatch {
    /// Index into the source (CT) landmarks.
    pub source: usize,
    /// Index into the target (observed) landmarks.
    pub target: usize,
    /// Distance after registration, metres.
    pub distance_m: f64,
}

/// A correspondence table proposed by optimal assignment: **a suggestion for review**,
/// never an established correspondence.
#[derive(Clone, Debug, PartialEq)]
pub struct SuggestedCorrespondence {
    /// Always `true`: marks the table as a suggestion.
    pub is_suggestion: bool,
    /// One pair per point of the smaller set, ordered by that set's index.
    pub matches: Vec<SuggestedMatch>,
    /// RMS of the pair distances, metres.
    pub rms_m: f64,
}

/// Optimal one-to-one assignment (least total squared distance) between `T(source)`
/// and `target` (see the module doc).
pub fn suggest_correspondence(
    source: &[[f64; 3]],
    target: &[[f64; 3]],
    transform: &RigidTransform,
) -> Result<SuggestedCorrespondence> {
    if source.is_empty() || target.is_empty() {
        return Err(DeformError::Invalid(
            "suggested correspondence: empty point set".into(),
        ));
    }
    let st: Vec<[f64; 3]> = source.iter().map(|x| transform.apply(*x)).collect();
    let source_rows = st.len() <= target.len();
    let (rows, cols) = if source_rows {
        (st.len(), target.len())
    } else {
        (target.len(), st.len())
    };
    let mut cost = vec![0.0; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            let (a, b) = if source_rows {
                (st[r], target[c])
            } else {
                (st[c], target[r])
            };
            let d = (Vector3::from(a) - Vector3::from(b)).norm();
            cost[r * cols + c] = d * d;
        }
    }
    let assign = hungarian(&cost, rows, cols)?;
    let mut ss = 0.0;
    let matches: Vec<SuggestedMatch> = assign
        .iter()
        .enumerate()
        .map(|(r, &c)| {
            let (s, t) = if source_rows { (r, c) } else { (c, r) };
            let d = (Vector3::from(st[s]) - Vector3::from(target[t])).norm();
            ss += d * d;
            SuggestedMatch {
                source: s,
                target: t,
                distance_m: d,
            }
        })
        .collect();
    let rms_m = (ss / matches.len() as f64).sqrt();
    Ok(SuggestedCorrespondence {
        is_suggestion: true,
        matches,
        rms_m,
    })
}

/// Landmarks observed in one frame: (observed id, position in the camera frame, metres).
#[derive(Clone, Debug, PartialEq)]
pub struct FrameObservation {
    /// Frame number.
    pub frame: usize,
    /// Observed landmarks.
    pub points: Vec<(String, [f64; 3])>,
}

/// Displacements of one frame, in the **CT frame** (the frame of the mesh the fit uses).
#[derive(Clone, Debug, PartialEq)]
pub struct FrameDisplacement {
    /// Frame number.
    pub frame: usize,
    /// CT landmark index of each displacement (the rows of H), in observation order.
    pub landmarks: Vec<usize>,
    /// `D` (3 per landmark, metres): `T⁻¹(observed) − CT landmark`.
    pub d: Vec<f64>,
    /// Why the frame was skipped (fewer than 3 landmarks), if it was.
    pub skipped: Option<String>,
}

/// Result of [`landmark_displacements`].
#[derive(Clone, Debug, PartialEq)]
pub struct Displacements {
    /// CT → camera transform fitted on the reference frame.
    pub transform: RigidTransform,
    /// The reference (most upright) frame.
    pub reference_frame: usize,
    /// RMS residual of the registration on the reference frame, metres.
    pub reference_rms_m: f64,
    /// One entry per input frame, in input order.
    pub frames: Vec<FrameDisplacement>,
}

/// Landmark displacements per frame (thesis 3.1.3, A.1): register the CT landmarks to
/// the reference (most upright) frame with the given correspondence (observed id → CT
/// landmark index; [`kabsch`]), then for every frame `D = T⁻¹(observed) − CT landmark`
/// for the landmarks seen in it, i.e. the displacement expressed in the CT frame (a
/// covariance Σ of an observed point becomes `Rᵀ Σ R` there).
///
/// Errors: an observed id absent from the correspondence table (naming id and frame),
/// a CT index out of range, a duplicate id in a frame, a reference frame that is missing
/// or has fewer than 3 landmarks. Other frames with fewer than 3 landmarks are returned
/// with `skipped` set and no displacements.
pub fn landmark_displacements(
    ct: &[[f64; 3]],
    frames: &[FrameObservation],
    correspondence: &std::collections::HashMap<String, usize>,
    reference_frame: usize,
) -> Result<Displacements> {
    landmark_displacements_weighted(ct, frames, correspondence, reference_frame, None)
}

/// [`landmark_displacements`] with the registration weighted: `reference_weights` holds
/// one 3×3 weight per observed point of the reference frame (in its `points` order,
/// e.g. the inverse stereo covariances in the camera frame) and the registration is
/// [`kabsch_weighted`] instead of [`kabsch`]; `None` is [`landmark_displacements`].
pub fn landmark_displacements_weighted(
    ct: &[[f64; 3]],
    frames: &[FrameObservation],
    correspondence: &std::collections::HashMap<String, usize>,
    reference_frame: usize,
    reference_weights: Option<&[[[f64; 3]; 3]]>,
) -> Result<Displacements> {
    let mut resolved: Vec<Vec<(usize, [f64; 3])>> = Vec::with_capacity(frames.len());
    for f in frames {
        let mut seen = std::collections::HashSet::new();
        let mut v = Vec::with_capacity(f.points.len());
        for (id, p) in &f.points {
            let &k = correspondence.get(id).ok_or_else(|| {
                DeformError::Invalid(format!(
                    "frame {}: observed landmark `{id}` is not in the correspondence table",
                    f.frame
                ))
            })?;
            if k >= ct.len() {
                return Err(DeformError::Invalid(format!(
                    "frame {}: landmark `{id}` maps to CT landmark {k}, but the CT model has {}",
                    f.frame,
                    ct.len()
                )));
            }
            if !seen.insert(k) {
                return Err(DeformError::Invalid(format!(
                    "frame {}: CT landmark {k} observed twice (id `{id}`)",
                    f.frame
                )));
            }
            if p.iter().any(|x| !x.is_finite()) {
                return Err(DeformError::Invalid(format!(
                    "frame {}: landmark `{id}` has a non-finite position",
                    f.frame
                )));
            }
            v.push((k, *p));
        }
        resolved.push(v);
    }
    let r = frames
        .iter()
        .position(|f| f.frame == reference_frame)
        .ok_or_else(|| {
            DeformError::Invalid(format!(
                "reference frame {reference_frame} is not among the frames"
            ))
        })?;
    if resolved[r].len() < 3 {
        return Err(DeformError::Invalid(format!(
            "reference frame {reference_frame} has {} usable landmarks, at least 3 are needed",
            resolved[r].len()
        )));
    }
    let a: Vec<[f64; 3]> = resolved[r].iter().map(|&(k, _)| ct[k]).collect();
    let b: Vec<[f64; 3]> = resolved[r].iter().map(|&(_, p)| p).collect();
    let transform = match reference_weights {
        None => kabsch(&a, &b)?,
        Some(w) => {
            if w.len() != frames[r].points.len() {
                return Err(DeformError::Invalid(format!(
                    "reference frame {reference_frame}: {} registration weights for {} points",
                    w.len(),
                    frames[r].points.len()
                )));
            }
            kabsch_weighted(&a, &b, w)?
        }
    };
    let reference_rms_m = (a
        .iter()
        .zip(&b)
        .map(|(x, y)| {
            let d = (Vector3::from(transform.apply(*x)) - Vector3::from(*y)).norm();
            d * d
        })
        .sum::<f64>()
        / a.len() as f64)
        .sqrt();
    let out = frames
        .iter()
        .zip(&resolved)
        .map(|(f, v)| {
            if v.len() < 3 {
                return FrameDisplacement {
                    frame: f.frame,
                    landmarks: Vec::new(),
                    d: Vec::new(),
                    skipped: Some(format!(
                        "frame {}: {} usable landmarks, at least 3 are needed",
                        f.frame,
                        v.len()
                    )),
                };
            }
            let mut d = Vec::with_capacity(3 * v.len());
            for &(k, p) in v {
                let q = Vector3::from(transform.apply_inverse(p));
                d.extend_from_slice((q - Vector3::from(ct[k])).as_slice());
            }
            FrameDisplacement {
                frame: f.frame,
                landmarks: v.iter().map(|&(k, _)| k).collect(),
                d,
                skipped: None,
            }
        })
        .collect();
    Ok(Displacements {
        transform,
        reference_frame,
        reference_rms_m,
        frames: out,
    })
}

/// Separates the rigid part of landmark displacements: the proper rigid motion
/// `Q(x) = R x + t` that best maps `points` onto `points + d` ([`kabsch`]), and the
/// residual displacements in the moving frame, `Rᵀ(x + d − t) − x`, written over `d`
/// (3 per point). A shape fitted to the residuals as `X + U` is then placed as
/// `Q(X + U)`; distances and rotation-invariant measures are the same in either frame.
/// Errors as [`kabsch`] (fewer than 3 points, collinear points, non-finite input).
pub fn separate_rigid_motion(points: &[[f64; 3]], d: &mut [f64]) -> Result<RigidTransform> {
    if d.len() != 3 * points.len() {
        return Err(DeformError::Invalid(format!(
            "rigid motion: {} displacement values for {} points",
            d.len(),
            points.len()
        )));
    }
    let moved: Vec<[f64; 3]> = points
        .iter()
        .zip(d.chunks_exact(3))
        .map(|(x, u)| (Vector3::from(*x) + Vector3::new(u[0], u[1], u[2])).into())
        .collect();
    let q = kabsch(points, &moved)?;
    for ((x, y), u) in points.iter().zip(&moved).zip(d.chunks_exact_mut(3)) {
        u.copy_from_slice((Vector3::from(q.apply_inverse(*y)) - Vector3::from(*x)).as_slice());
    }
    Ok(q)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3 as V;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// ~60 landmark-like points on the front of an obliquely cut horn (metres):
    /// height 0–22 mm, radius 7 → 2 mm, azimuth ±110°, the dots of issue 2's phantom.
    fn horn_points(n: usize, seed: u64) -> Vec<[f64; 3]> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let z: f64 = rng.random_range(0.0..0.022);
                let phi: f64 = rng.random_range(-1.9..1.9);
                let r = 0.007 - 0.005 * z / 0.022;
                [r * phi.cos() + 0.002 * z / 0.022, 0.8 * r * phi.sin(), z]
            })
            .collect()
    }

    /// A finite rigid motion plus a small non-rigid field: the motion is recovered, the
    /// residual is the non-rigid field seen in the moving frame, and Q(x + residual)
    /// gives back the moved points exactly.
    #[test]
    fn separate_rigid_motion_recovers_a_finite_rotation() {
        let x = horn_points(40, 3);
        let q = RigidTransform {
            rotation: Rotation3::new(V::new(0.1, 0.4, -0.2)).into_inner(), // 0.46 rad = 26°
            translation: V::new(1e-3, -2e-3, 0.5e-3),
            scale: 1.0,
        };
        let wobble = |p: [f64; 3]| {
            [
                2e-6 * (900.0 * p[2]).sin(),
                0.0,
                1e-6 * (700.0 * p[0]).cos(),
            ]
        };
        let moved: Vec<[f64; 3]> = x
            .iter()
            .map(|p| q.apply((V::from(*p) + V::from(wobble(*p))).into()))
            .collect();
        let mut d: Vec<f64> = x
            .iter()
            .zip(&moved)
            .flat_map(|(a, b)| <[f64; 3]>::from(V::from(*b) - V::from(*a)))
            .collect();
        let got = separate_rigid_motion(&x, &mut d).unwrap();
        let angle_error = got.rotation_angle_to(&q);
        // The wobble (≤ 2 µm on a 20 mm horn) tilts the best fit by at most ~1e-4 rad.
        assert!(angle_error < 2e-4, "{angle_error}");
        for ((p, u), m) in x.iter().zip(d.chunks_exact(3)).zip(&moved) {
            let back = got.apply((V::from(*p) + V::new(u[0], u[1], u[2])).into());
            assert!(
                (V::from(back) - V::from(*m)).norm() < 1e-15,
                "{back:?} vs {m:?}"
            );
            // the residual is the small field, not the 26° rotation (up to 10 mm)
            assert!(V::new(u[0], u[1], u[2]).norm() < 2e-5, "{u:?}");
        }
        // A pure rigid motion leaves no residual.
        let mut d: Vec<f64> = x
            .iter()
            .flat_map(|p| <[f64; 3]>::from(V::from(q.apply(*p)) - V::from(*p)))
            .collect();
        separate_rigid_motion(&x, &mut d).unwrap();
        assert!(d.iter().all(|v| v.abs() < 1e-15), "{d:?}");
        assert!(separate_rigid_motion(&x, &mut d[..5].to_vec()).is_err());
    }

    fn known() -> RigidTransform {
        RigidTransform {
            rotation: Rotation3::new(V::new(0.7, -1.1, 0.4)).into_inner(),
            translation: V::new(0.012, -0.03, 0.61),
            scale: 1.0,
        }
    }

    #[test]
    fn kabsch_recovers_known_transform() {
        let src = horn_points(60, 1);
        let t0 = known();
        let tgt: Vec<[f64; 3]> = src.iter().map(|x| t0.apply(*x)).collect();
        let t = kabsch(&src, &tgt).unwrap();
        let ang = t.rotation_angle_to(&t0);
        let dt = (t.translation - t0.translation).norm();
        eprintln!("kabsch: rotation error {ang:e} rad, translation error {dt:e} m");
        assert!(ang < 1e-9 && dt < 1e-9);
        assert!((t.rotation.determinant() - 1.0).abs() < 1e-12);
        // Umeyama with scale recovers a scale too.
        let tgt2: Vec<[f64; 3]> = src
            .iter()
            .map(|x| (t0.rotation * V::from(*x) * 1.3 + t0.translation).into())
            .collect();
        let t2 = umeyama(&src, &tgt2, true).unwrap();
        let ang2 = t2.rotation_angle_to(&t0);
        assert!(
            (t2.scale - 1.3).abs() < 1e-12 && ang2 < 1e-9,
            "scale {} angle {ang2:e}",
            t2.scale
        );
    }

    /// Issue 15: the weighted registration. Isotropic equal weights give Kabsch; with
    /// strongly anisotropic weights (σ 10× larger along one axis, as the stereo depth)
    /// and noise drawn from those covariances, it is optimal (no nearby rotation or
    /// translation has a lower weighted cost, checked by perturbation) and recovers the
    /// known transform better than Kabsch does.
    #[test]
    fn weighted_registration_is_optimal_and_beats_kabsch_on_anisotropic_noise() {
        let src = horn_points(60, 4);
        let t0 = known();
        let tgt: Vec<[f64; 3]> = src.iter().map(|x| t0.apply(*x)).collect();
        let iso = vec![[[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]]; src.len()];
        let a = kabsch_weighted(&src, &tgt, &iso).unwrap();
        assert!(a.rotation_angle_to(&t0) < 1e-9 && (a.translation - t0.translation).norm() < 1e-9);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let (lateral, depth) = (0.1e-3, 1.0e-3);
        let weights = vec![
            [
                [1.0 / (lateral * lateral), 0.0, 0.0],
                [0.0, 1.0 / (lateral * lateral), 0.0],
                [0.0, 0.0, 1.0 / (depth * depth)]
            ];
            src.len()
        ];
        let (mut err_w, mut err_k) = (0.0, 0.0);
        for trial in 0..10 {
            let noisy: Vec<[f64; 3]> = tgt
                .iter()
                .map(|p| {
                    let g = |s: f64, rng: &mut ChaCha8Rng| {
                        // sum of 12 uniforms: near-normal, unit variance
                        s * ((0..12).map(|_| rng.random_range(0.0..1.0)).sum::<f64>() - 6.0)
                    };
                    [
                        p[0] + g(lateral, &mut rng),
                        p[1] + g(lateral, &mut rng),
                        p[2] + g(depth, &mut rng),
                    ]
                })
                .collect();
            let w = kabsch_weighted(&src, &noisy, &weights).unwrap();
            let k = kabsch(&src, &noisy).unwrap();
            let rms = |t: &RigidTransform| {
                (src.iter()
                    .map(|x| (V::from(t.apply(*x)) - V::from(t0.apply(*x))).norm_squared())
                    .sum::<f64>()
                    / src.len() as f64)
                    .sqrt()
            };
            err_w += rms(&w);
            err_k += rms(&k);
            if trial == 0 {
                let cost = |t: &RigidTransform| -> f64 {
                    src.iter()
                        .zip(&noisy)
                        .zip(&weights)
                        .map(|((a, b), wm)| {
                            let r = V::from(t.apply(*a)) - V::from(*b);
                            r.dot(&(Matrix3::from_row_slice(wm.as_flattened()) * r))
                        })
                        .sum()
                };
                let c0 = cost(&w);
                for k in 0..6 {
                    for sgn in [-1.0, 1.0] {
                        let mut v = V::zeros();
                        let mut p = w;
                        if k < 3 {
                            v[k] = sgn * 1e-5;
                            p.rotation = Rotation3::new(v) * w.rotation;
                        } else {
                            p.translation[k - 3] += sgn * 1e-7;
                        }
                        assert!(cost(&p) >= c0, "perturbation {k} {sgn} lowers the cost");
                    }
                }
            }
        }
        eprintln!(
            "mean point error: weighted {:.4e} m, Kabsch {:.4e} m",
            err_w / 10.0,
            err_k / 10.0
        );
        assert!(err_w < err_k, "weighted {err_w:e} vs Kabsch {err_k:e}");
        assert!(kabsch_weighted(&src, &tgt, &iso[1..]).is_err());
    }

    #[test]
    fn kabsch_never_reflects() {
        // Mirror image target: the best proper rotation, not the reflection.
        let src = horn_points(30, 2);
        let tgt: Vec<[f64; 3]> = src.iter().map(|x| [-x[0], x[1], x[2]]).collect();
        let t = kabsch(&src, &tgt).unwrap();
        assert!((t.rotation.determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn too_few_or_collinear_points_are_errors() {
        let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        assert!(kabsch(&p, &p).is_err());
        let line: Vec<[f64; 3]> = (0..5).map(|i| [i as f64, 0.0, 0.0]).collect();
        assert!(kabsch(&line, &line).is_err());
    }

    /// PCA + ICP without correspondences: target is a shuffled subset (50 of 60) with
    /// 20 µm noise; random sign flips of both eigenvector frames.
    #[test]
    fn pca_icp_recovers_transform_under_sign_flips() {
        let src = horn_points(60, 3);
        let t0 = known();
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        let mut idx: Vec<usize> = (0..60).collect();
        for i in (1..idx.len()).rev() {
            idx.swap(i, rng.random_range(0..=i));
        }
        let noise = 20e-6;
        let tgt: Vec<[f64; 3]> = idx[..50]
            .iter()
            .map(|&i| {
                let n: [f64; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0) * noise);
                (V::from(t0.apply(src[i])) + V::from(n)).into()
            })
            .collect();
        let (_, _, es) = pca_frame(&src).unwrap();
        let (_, _, et) = pca_frame(&tgt).unwrap();
        let mut worst = (0.0f64, 0.0f64);
        for trial in 0..8 {
            let flip = |e: &Matrix3<f64>, code: u32| {
                let mut f = *e;
                for k in 0..3 {
                    if code >> k & 1 == 1 {
                        f.column_mut(k).neg_mut();
                    }
                }
                f
            };
            let (fs, ft) = (flip(&es, rng.random_range(0..8)), flip(&et, trial));
            let reg = register_from_frames(&src, &tgt, &fs, &ft, &IcpParams::default()).unwrap();
            let ang = reg.transform.rotation_angle_to(&t0).to_degrees();
            // Translation error measured at the landmarks' centroid (the origin of the
            // CT frame is arbitrary, so its lever arm is not meaningful).
            let c = centroid(&src).into();
            let dt = (V::from(reg.transform.apply(c)) - V::from(t0.apply(c))).norm();
            worst = (worst.0.max(ang), worst.1.max(dt));
        }
        eprintln!(
            "PCA+ICP worst over 8 flips: {:.4}°, {:.2e} m at the centroid",
            worst.0, worst.1
        );
        assert!(worst.0 < 0.5 && worst.1 < 1e-4);
    }

    #[test]
    fn hungarian_matches_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for (rows, cols) in [(4, 4), (4, 6), (5, 5), (1, 3)] {
            let cost: Vec<f64> = (0..rows * cols)
                .map(|_| rng.random_range(0.0..10.0))
                .collect();
            let a = hungarian(&cost, rows, cols).unwrap();
            let total: f64 = a.iter().enumerate().map(|(r, &c)| cost[r * cols + c]).sum();
            // Brute force over injective maps rows → cols.
            fn rec(
                r: usize,
                rows: usize,
                cols: usize,
                used: &mut Vec<bool>,
                acc: f64,
                cost: &[f64],
                best: &mut f64,
            ) {
                if r == rows {
                    *best = best.min(acc);
                    return;
                }
                for c in 0..cols {
                    if !used[c] {
                        used[c] = true;
                        rec(
                            r + 1,
                            rows,
                            cols,
                            used,
                            acc + cost[r * cols + c],
                            cost,
                            best,
                        );
                        used[c] = false;
                    }
                }
            }
            let mut best = f64::INFINITY;
            rec(0, rows, cols, &mut vec![false; cols], 0.0, &cost, &mut best);
            assert!(
                (total - best).abs() < 1e-12,
                "{rows}x{cols}: {total} vs {best}"
            );
        }
    }

    #[test]
    fn suggested_correspondence_recovers_permutation() {
        let src = horn_points(40, 7);
        let t0 = known();
        let perm: Vec<usize> = (0..40).map(|i| (i * 7 + 3) % 40).collect();
        let tgt: Vec<[f64; 3]> = perm.iter().map(|&i| t0.apply(src[i])).collect();
        let reg = register_without_correspondences(&src, &tgt, &IcpParams::default()).unwrap();
        let s = suggest_correspondence(&src, &tgt, &reg.transform).unwrap();
        assert!(s.is_suggestion);
        for m in &s.matches {
            assert_eq!(perm[m.target], m.source);
        }
    }

    #[test]
    fn displacements_per_frame_in_ct_frame() {
        let ct = horn_points(20, 11);
        let t0 = known();
        let ids: Vec<String> = (0..20).map(|i| format!("obs{i}")).collect();
        let corr: std::collections::HashMap<String, usize> = ids
            .iter()
            .cloned()
            .enumerate()
            .map(|(i, s)| (s, i))
            .collect();
        // Frame 0: rigidly moved CT; frame 1: CT displaced by a known field, then moved.
        let disp = |x: [f64; 3]| [1e-4 * x[2] / 0.022, 0.0, -5e-5];
        let f0 = FrameObservation {
            frame: 0,
            points: (0..20).map(|i| (ids[i].clone(), t0.apply(ct[i]))).collect(),
        };
        let f1 = FrameObservation {
            frame: 1,
            points: (0..15)
                .map(|i| {
                    (
                        ids[i].clone(),
                        t0.apply((V::from(ct[i]) + V::from(disp(ct[i]))).into()),
                    )
                })
                .collect(),
        };
        let f2 = FrameObservation {
            frame: 2,
            points: vec![(ids[0].clone(), t0.apply(ct[0]))],
        };
        let out = landmark_displacements(&ct, &[f0, f1, f2.clone()], &corr, 0).unwrap();
        assert!(out.reference_rms_m < 1e-12);
        let fr = &out.frames[1];
        assert_eq!(fr.landmarks.len(), 15);
        for (j, &k) in fr.landmarks.iter().enumerate() {
            let want = disp(ct[k]);
            for a in 0..3 {
                assert!((fr.d[3 * j + a] - want[a]).abs() < 1e-12);
            }
        }
        assert!(out.frames[2]
            .skipped
            .as_ref()
            .unwrap()
            .contains("at least 3"));
        // Unknown id: an error naming it.
        let bad = FrameObservation {
            frame: 3,
            points: vec![("nope".into(), [0.0; 3])],
        };
        let e = landmark_displacements(&ct, &[bad], &corr, 3)
            .unwrap_err()
            .to_string();
        assert!(e.contains("nope") && e.contains("correspondence"), "{e}");
        // Reference frame with < 3 landmarks: an error.
        assert!(landmark_displacements(&ct, &[f2], &corr, 2).is_err());
    }
}
