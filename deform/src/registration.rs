//! Rigid registration of the CT landmarks to the stereo landmarks (thesis 3.1.3, A.1.1).
//!
//! **With correspondences** ([`kabsch`], [`umeyama`]): minimise `Σ |s R aᵢ + t − bᵢ|²`
//! over proper rotations `R` (det = +1), translations `t` (and optionally a scale `s`).
//! With centroids `ā, b̄` and centred points `a'ᵢ, b'ᵢ`, `R` is the rotation of the unit
//! quaternion `q` that maximises `qᵀ N q`, where `N` (4×4, symmetric) is built from
//! `M = Σ a'ᵢ b'ᵢᵀ` (Horn 1987, "closed-form solution of absolute orientation using unit
//! quaternions"): the eigenvector of the largest eigenvalue. This equals the Kabsch /
//! Umeyama SVD solution with its det-correction, so a reflection can never come out.
//! Then `s = Σ b'ᵢ·R a'ᵢ / Σ |a'ᵢ|²` (Umeyama) or 1, and `t = b̄ − s R ā`.
//!
//! **Without correspondences** ([`register_without_correspondences`]): the thesis's
//! start (A.1.1) aligns the principal axes (eigenvectors of the covariance of each point
//! set) and the centroids, `R₀ = E_b D E_aᵀ`, `t₀ = b̄ − R₀ ā`, where the eigenvector
//! signs `D = diag(±1, ±1, ±1)` were given by the user (`rev`). Here every sign choice
//! that makes `R₀` a proper rotation (4 of the 8) is tried, each refined by ICP
//! (point-to-point: the points of the smaller set are matched to their nearest
//! neighbours in the larger, as the thesis does by choosing the ICP "model"; then
//! [`kabsch`] on the pairs; repeated until the RMS stops changing), and the hypothesis
//! with the least final RMS is kept.
//!
//! **Suggested correspondence** ([`suggest_correspondence`]): after registration, the
//! one-to-one assignment of the smaller set to the larger with least total squared
//! distance (Hungarian algorithm, [`hungarian`]). It is a *suggestion*: nearest points
//! after a rigid fit of a shape that has since deformed can be wrong, so the caller
//! shows it for review rather than using it silently.

// `!(x > 0.0)` is deliberate: it rejects NaN as well. Index loops mirror the formulas.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use crate::error::{DeformError, Result};
use crate::smallmat::{add, dist, dot, mul, mul_v, scale, sub, sym_eigen, sym_eigen3, M3, V3};

/// `x ↦ s R x + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidTransform {
    /// Proper rotation.
    pub rotation: M3,
    /// Translation, metres.
    pub translation: V3,
    /// Scale (1 for a rigid transform).
    pub scale: f64,
}

impl RigidTransform {
    /// The identity.
    pub fn identity() -> Self {
        RigidTransform {
            rotation: crate::smallmat::I3,
            translation: [0.0; 3],
            scale: 1.0,
        }
    }

    /// Applies the transform to a point.
    pub fn apply(&self, x: V3) -> V3 {
        add(
            scale(mul_v(&self.rotation, x), self.scale),
            self.translation,
        )
    }

    /// Angle (radians) of the rotation `R_selfᵀ R_other`.
    pub fn rotation_angle_to(&self, other: &RigidTransform) -> f64 {
        // Through the rotation vector (atan2 of sine and cosine): accurate also for tiny
        // angles, where acos of the trace loses half the digits.
        let d = mul(&crate::smallmat::transpose(&self.rotation), &other.rotation);
        crate::smallmat::norm(crate::smallmat::rodrigues_inv(&d))
    }
}

fn centroid(p: &[V3]) -> V3 {
    let mut c = [0.0; 3];
    for x in p {
        c = add(c, *x);
    }
    scale(c, 1.0 / p.len() as f64)
}

fn check_points(p: &[V3], what: &str) -> Result<()> {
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

/// Centroid, covariance eigenvalues (ascending) and eigenvectors (columns) of a point set.
pub fn pca_frame(p: &[V3]) -> Result<(V3, V3, M3)> {
    check_points(p, "point set")?;
    let c = centroid(p);
    let mut cov = [[0.0; 3]; 3];
    for x in p {
        let d = sub(*x, c);
        for i in 0..3 {
            for j in 0..3 {
                cov[i][j] += d[i] * d[j] / p.len() as f64;
            }
        }
    }
    let (vals, vecs) = sym_eigen3(&cov);
    Ok((c, vals, vecs))
}

/// Rigid transform with known correspondences: `target[i] ≈ R source[i] + t`.
pub fn kabsch(source: &[V3], target: &[V3]) -> Result<RigidTransform> {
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
pub fn kabsch_weighted(source: &[V3], target: &[V3], weights: &[M3]) -> Result<RigidTransform> {
    if weights.len() != source.len() {
        return Err(DeformError::Invalid(format!(
            "weighted rigid registration: {} weights for {} points",
            weights.len(),
            source.len()
        )));
    }
    let mut tr = kabsch(source, target)?;
    let extent = source
        .iter()
        .map(|a| dist(*a, centroid(source)))
        .fold(0.0f64, f64::max)
        .max(1e-300);
    let cost = |tr: &RigidTransform| -> f64 {
        source
            .iter()
            .zip(target)
            .zip(weights)
            .map(|((a, b), w)| {
                let r = sub(add(mul_v(&tr.rotation, *a), tr.translation), *b);
                dot(r, mul_v(w, r))
            })
            .sum()
    };
    let mut current = cost(&tr);
    for _ in 0..100 {
        let mut n = [[0.0f64; 6]; 6];
        let mut rhs = [0.0f64; 6];
        for ((a, b), w) in source.iter().zip(target).zip(weights) {
            let q = mul_v(&tr.rotation, *a);
            let r = sub(add(q, tr.translation), *b);
            // J = [−[q]× | I]: column k of −[q]× is e_k × q.
            let mut j = [[0.0f64; 6]; 3];
            for k in 0..3 {
                let mut e = [0.0; 3];
                e[k] = 1.0;
                let c = crate::smallmat::cross(e, q);
                for row in 0..3 {
                    j[row][k] = c[row];
                }
                j[k][3 + k] = 1.0;
            }
            let wr = mul_v(w, r);
            for p in 0..6 {
                let wj: V3 = [0, 1, 2].map(|row| (0..3).map(|c| w[row][c] * j[c][p]).sum());
                for q2 in 0..6 {
                    n[p][q2] += (0..3).map(|row| j[row][q2] * wj[row]).sum::<f64>();
                }
                rhs[p] -= (0..3).map(|row| j[row][p] * wr[row]).sum::<f64>();
            }
        }
        let nm = faer::Mat::<f64>::from_fn(6, 6, |i, k| n[i][k]);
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
            let w = [step[0], step[1], step[2]];
            let cand = RigidTransform {
                rotation: mul(&crate::smallmat::rodrigues(w), &tr.rotation),
                translation: add(tr.translation, [step[3], step[4], step[5]]),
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
pub fn umeyama(source: &[V3], target: &[V3], with_scale: bool) -> Result<RigidTransform> {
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
    let mut m = [[0.0; 3]; 3];
    let mut saa = 0.0;
    for (a, b) in source.iter().zip(target) {
        let (a, b) = (sub(*a, ca), sub(*b, cb));
        saa += dot(a, a);
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += a[i] * b[j];
            }
        }
    }
    // Collinearity: the source scatter must span a plane.
    let (vals, _, _) = {
        let (c, v, e) = pca_frame(source)?;
        (v, c, e)
    };
    if !(vals[1] > 1e-12 * vals[2]) {
        return Err(DeformError::Invalid(
            "rigid registration: the source points are collinear (rotation undetermined)".into(),
        ));
    }
    let (sxx, sxy, sxz) = (m[0][0], m[0][1], m[0][2]);
    let (syx, syy, syz) = (m[1][0], m[1][1], m[1][2]);
    let (szx, szy, szz) = (m[2][0], m[2][1], m[2][2]);
    let n = [
        sxx + syy + szz,
        syz - szy,
        szx - sxz,
        sxy - syx,
        syz - szy,
        sxx - syy - szz,
        sxy + syx,
        szx + sxz,
        szx - sxz,
        sxy + syx,
        -sxx + syy - szz,
        syz + szy,
        sxy - syx,
        szx + sxz,
        syz + szy,
        -sxx - syy + szz,
    ];
    let (_, vecs) = sym_eigen(&n, 4);
    let q: [f64; 4] = std::array::from_fn(|i| vecs[i * 4 + 3]);
    let qn = (q.iter().map(|v| v * v).sum::<f64>()).sqrt();
    let [q0, q1, q2, q3] = q.map(|v| v / qn);
    let r = [
        [
            q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3,
            2.0 * (q1 * q2 - q0 * q3),
            2.0 * (q1 * q3 + q0 * q2),
        ],
        [
            2.0 * (q1 * q2 + q0 * q3),
            q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3,
            2.0 * (q2 * q3 - q0 * q1),
        ],
        [
            2.0 * (q1 * q3 - q0 * q2),
            2.0 * (q2 * q3 + q0 * q1),
            q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3,
        ],
    ];
    let s = if with_scale {
        let mut num = 0.0;
        for (a, b) in source.iter().zip(target) {
            num += dot(sub(*b, cb), mul_v(&r, sub(*a, ca)));
        }
        num / saa
    } else {
        1.0
    };
    Ok(RigidTransform {
        rotation: r,
        translation: sub(cb, scale(mul_v(&r, ca), s)),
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
/// source and the target, from the smaller set into the larger.
fn nearest_pairs(src_t: &[V3], target: &[V3]) -> (Vec<(usize, usize)>, f64) {
    let mut pairs = Vec::new();
    let mut ss = 0.0;
    let nearest = |x: V3, set: &[V3]| {
        let mut best = (usize::MAX, f64::INFINITY);
        for (i, y) in set.iter().enumerate() {
            let d = sub(x, *y);
            let d2 = dot(d, d);
            if d2 < best.1 {
                best = (i, d2);
            }
        }
        best
    };
    if target.len() <= src_t.len() {
        for (j, y) in target.iter().enumerate() {
            let (i, d2) = nearest(*y, src_t);
            pairs.push((i, j));
            ss += d2;
        }
    } else {
        for (i, x) in src_t.iter().enumerate() {
            let (j, d2) = nearest(*x, target);
            pairs.push((i, j));
            ss += d2;
        }
    }
    let rms = (ss / pairs.len() as f64).sqrt();
    (pairs, rms)
}

/// ICP from `start`: returns the transform, the final RMS and the iteration count.
pub fn icp(
    source: &[V3],
    target: &[V3],
    start: RigidTransform,
    params: &IcpParams,
) -> Result<(RigidTransform, f64, usize)> {
    let mut t = start;
    let mut last_pairs = Vec::new();
    let mut last_rms = f64::INFINITY;
    for it in 0..params.max_iterations {
        let src_t: Vec<V3> = source.iter().map(|x| t.apply(*x)).collect();
        let (pairs, rms) = nearest_pairs(&src_t, target);
        if pairs == last_pairs || (last_rms - rms).abs() <= params.rel_tolerance * rms {
            return Ok((t, rms, it));
        }
        let a: Vec<V3> = pairs.iter().map(|&(i, _)| source[i]).collect();
        let b: Vec<V3> = pairs.iter().map(|&(_, j)| target[j]).collect();
        t = match kabsch(&a, &b) {
            Ok(t) => t,
            // Many points matched to few (degenerate pairing): keep the last transform.
            Err(_) => return Ok((t, rms, it)),
        };
        last_pairs = pairs;
        last_rms = rms;
    }
    let src_t: Vec<V3> = source.iter().map(|x| t.apply(*x)).collect();
    let (_, rms) = nearest_pairs(&src_t, target);
    Ok((t, rms, params.max_iterations))
}

/// PCA start with every proper sign hypothesis, each refined by ICP; the best is kept
/// (see the module doc). `target ≈ T(source)`; the two sets need not have the same
/// size or order.
pub fn register_without_correspondences(
    source: &[V3],
    target: &[V3],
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
    source: &[V3],
    target: &[V3],
    frame_source: &M3,
    frame_target: &M3,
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
        let mut r0 = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                r0[i][j] = (0..3)
                    .map(|k| frame_target[i][k] * signs[k] * frame_source[j][k])
                    .sum();
            }
        }
        if crate::smallmat::det(&r0) < 0.0 {
            continue;
        }
        let start = RigidTransform {
            rotation: r0,
            translation: sub(cb, mul_v(&r0, ca)),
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
    source: &[V3],
    target: &[V3],
    transform: &RigidTransform,
) -> Result<SuggestedCorrespondence> {
    if source.is_empty() || target.is_empty() {
        return Err(DeformError::Invalid(
            "suggested correspondence: empty point set".into(),
        ));
    }
    let st: Vec<V3> = source.iter().map(|x| transform.apply(*x)).collect();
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
            let d = dist(a, b);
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
            let d = dist(st[s], target[t]);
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
    pub points: Vec<(String, V3)>,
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
    ct: &[V3],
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
    ct: &[V3],
    frames: &[FrameObservation],
    correspondence: &std::collections::HashMap<String, usize>,
    reference_frame: usize,
    reference_weights: Option<&[M3]>,
) -> Result<Displacements> {
    let mut resolved: Vec<Vec<(usize, V3)>> = Vec::with_capacity(frames.len());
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
    let a: Vec<V3> = resolved[r].iter().map(|&(k, _)| ct[k]).collect();
    let b: Vec<V3> = resolved[r].iter().map(|&(_, p)| p).collect();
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
            let d = dist(transform.apply(*x), *y);
            d * d
        })
        .sum::<f64>()
        / a.len() as f64)
        .sqrt();
    let rt = crate::smallmat::transpose(&transform.rotation);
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
                let q = mul_v(&rt, sub(p, transform.translation));
                d.extend_from_slice(&sub(q, ct[k]));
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
pub fn separate_rigid_motion(points: &[V3], d: &mut [f64]) -> Result<RigidTransform> {
    if d.len() != 3 * points.len() {
        return Err(DeformError::Invalid(format!(
            "rigid motion: {} displacement values for {} points",
            d.len(),
            points.len()
        )));
    }
    let moved: Vec<V3> = points
        .iter()
        .zip(d.chunks_exact(3))
        .map(|(x, u)| add(*x, [u[0], u[1], u[2]]))
        .collect();
    let q = kabsch(points, &moved)?;
    let rt = crate::smallmat::transpose(&q.rotation);
    for ((x, y), u) in points.iter().zip(&moved).zip(d.chunks_exact_mut(3)) {
        u.copy_from_slice(&sub(mul_v(&rt, sub(*y, q.translation)), *x));
    }
    Ok(q)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::smallmat::{norm, rodrigues, transpose};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// ~60 landmark-like points on the front of an obliquely cut horn (metres):
    /// height 0–22 mm, radius 7 → 2 mm, azimuth ±110°, the dots of issue 2's phantom.
    fn horn_points(n: usize, seed: u64) -> Vec<V3> {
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
            rotation: rodrigues([0.1, 0.4, -0.2]), // 0.46 rad = 26°
            translation: [1e-3, -2e-3, 0.5e-3],
            scale: 1.0,
        };
        let wobble = |p: V3| {
            [
                2e-6 * (900.0 * p[2]).sin(),
                0.0,
                1e-6 * (700.0 * p[0]).cos(),
            ]
        };
        let moved: Vec<V3> = x.iter().map(|p| q.apply(add(*p, wobble(*p)))).collect();
        let mut d: Vec<f64> = x
            .iter()
            .zip(&moved)
            .flat_map(|(a, b)| sub(*b, *a))
            .collect();
        let got = separate_rigid_motion(&x, &mut d).unwrap();
        let angle_error = {
            let r = mul(&transpose(&got.rotation), &q.rotation);
            ((r[0][0] + r[1][1] + r[2][2] - 1.0) / 2.0)
                .clamp(-1.0, 1.0)
                .acos()
        };
        // The wobble (≤ 2 µm on a 20 mm horn) tilts the best fit by at most ~1e-4 rad.
        assert!(angle_error < 2e-4, "{angle_error}");
        for ((p, u), m) in x.iter().zip(d.chunks_exact(3)).zip(&moved) {
            let back = got.apply(add(*p, [u[0], u[1], u[2]]));
            assert!(dist(back, *m) < 1e-15, "{back:?} vs {m:?}");
            // the residual is the small field, not the 26° rotation (up to 10 mm)
            assert!(norm([u[0], u[1], u[2]]) < 2e-5, "{u:?}");
        }
        // A pure rigid motion leaves no residual.
        let mut d: Vec<f64> = x.iter().flat_map(|p| sub(q.apply(*p), *p)).collect();
        separate_rigid_motion(&x, &mut d).unwrap();
        assert!(d.iter().all(|v| v.abs() < 1e-15), "{d:?}");
        assert!(separate_rigid_motion(&x, &mut d[..5].to_vec()).is_err());
    }

    fn known() -> RigidTransform {
        RigidTransform {
            rotation: rodrigues([0.7, -1.1, 0.4]),
            translation: [0.012, -0.03, 0.61],
            scale: 1.0,
        }
    }

    #[test]
    fn kabsch_recovers_known_transform() {
        let src = horn_points(60, 1);
        let t0 = known();
        let tgt: Vec<V3> = src.iter().map(|x| t0.apply(*x)).collect();
        let t = kabsch(&src, &tgt).unwrap();
        let ang = t.rotation_angle_to(&t0);
        let dt = dist(t.translation, t0.translation);
        eprintln!("kabsch: rotation error {ang:e} rad, translation error {dt:e} m");
        assert!(ang < 1e-9 && dt < 1e-9);
        assert!((crate::smallmat::det(&t.rotation) - 1.0).abs() < 1e-12);
        // Umeyama with scale recovers a scale too.
        let tgt2: Vec<V3> = src
            .iter()
            .map(|x| add(scale(mul_v(&t0.rotation, *x), 1.3), t0.translation))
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
        let tgt: Vec<V3> = src.iter().map(|x| t0.apply(*x)).collect();
        let iso = vec![[[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]]; src.len()];
        let a = kabsch_weighted(&src, &tgt, &iso).unwrap();
        assert!(a.rotation_angle_to(&t0) < 1e-9 && dist(a.translation, t0.translation) < 1e-9);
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
            let noisy: Vec<V3> = tgt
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
                    .map(|x| dist(t.apply(*x), t0.apply(*x)).powi(2))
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
                            let r = sub(t.apply(*a), *b);
                            dot(r, mul_v(wm, r))
                        })
                        .sum()
                };
                let c0 = cost(&w);
                for k in 0..6 {
                    for sgn in [-1.0, 1.0] {
                        let mut v = [0.0; 3];
                        let mut p = w;
                        if k < 3 {
                            v[k] = sgn * 1e-5;
                            p.rotation = mul(&rodrigues(v), &w.rotation);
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
        let tgt: Vec<V3> = src.iter().map(|x| [-x[0], x[1], x[2]]).collect();
        let t = kabsch(&src, &tgt).unwrap();
        assert!((crate::smallmat::det(&t.rotation) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn too_few_or_collinear_points_are_errors() {
        let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        assert!(kabsch(&p, &p).is_err());
        let line: Vec<V3> = (0..5).map(|i| [i as f64, 0.0, 0.0]).collect();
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
        let tgt: Vec<V3> = idx[..50]
            .iter()
            .map(|&i| {
                let n: V3 = std::array::from_fn(|_| rng.random_range(-1.0..1.0) * noise);
                add(t0.apply(src[i]), n)
            })
            .collect();
        let (_, _, es) = pca_frame(&src).unwrap();
        let (_, _, et) = pca_frame(&tgt).unwrap();
        let mut worst = (0.0f64, 0.0f64);
        for trial in 0..8 {
            let flip = |e: &M3, code: u32| {
                let mut f = *e;
                for k in 0..3 {
                    if code >> k & 1 == 1 {
                        for row in f.iter_mut() {
                            row[k] = -row[k];
                        }
                    }
                }
                f
            };
            let (fs, ft) = (flip(&es, rng.random_range(0..8)), flip(&et, trial));
            let reg = register_from_frames(&src, &tgt, &fs, &ft, &IcpParams::default()).unwrap();
            let ang = reg.transform.rotation_angle_to(&t0).to_degrees();
            // Translation error measured at the landmarks' centroid (the origin of the
            // CT frame is arbitrary, so its lever arm is not meaningful).
            let c = centroid(&src);
            let dt = dist(reg.transform.apply(c), t0.apply(c));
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
        let tgt: Vec<V3> = perm.iter().map(|&i| t0.apply(src[i])).collect();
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
        let disp = |x: V3| [1e-4 * x[2] / 0.022, 0.0, -5e-5];
        let f0 = FrameObservation {
            frame: 0,
            points: (0..20).map(|i| (ids[i].clone(), t0.apply(ct[i]))).collect(),
        };
        let f1 = FrameObservation {
            frame: 1,
            points: (0..15)
                .map(|i| (ids[i].clone(), t0.apply(add(ct[i], disp(ct[i])))))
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
