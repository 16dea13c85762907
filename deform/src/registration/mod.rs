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
//!
//! Modules: `kabsch` with correspondences, `icp` without,
//! `assignment` the suggested correspondence, `displacements` the landmark
//! displacements in the CT frame built on them.

// `!(x > 0.0)` is deliberate: it rejects NaN as well. Index loops mirror the formulas.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use crate::error::{DeformError, Result};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

mod assignment;
mod displacements;
mod icp;
mod kabsch;
#[cfg(test)]
mod tests;

pub use assignment::{hungarian, suggest_correspondence, SuggestedCorrespondence, SuggestedMatch};
pub use displacements::{
    landmark_displacements, landmark_displacements_weighted, separate_rigid_motion, Displacements,
    FrameDisplacement, FrameObservation,
};
pub use icp::{
    icp, pca_frame, register_from_frames, register_without_correspondences, IcpParams, Registration,
};
pub use kabsch::{kabsch, kabsch_weighted, umeyama};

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

/// `what` names the point set: "rigid registration: source points" or "… target points".
fn check_points(p: &[[f64; 3]], what: &'static str) -> Result<()> {
    if p.len() < 3 {
        return Err(DeformError::TooFew {
            what,
            found: p.len(),
            needed: 3,
        });
    }
    if let Some(i) = p.iter().position(|x| x.iter().any(|v| !v.is_finite())) {
        return Err(DeformError::NotFinite {
            what,
            index: Some(i),
            value: p[i].to_vec(),
        });
    }
    Ok(())
}
