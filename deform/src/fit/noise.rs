//! The stereo noise model of one frame's fit: landmark weights from the covariances
//! (eq. 3.51), and the unbiased estimate of the landmark prediction error that the
//! `upre` rule minimises (`crate::theta_selection` module doc).
//!
//! * **Covariances in the CT frame.** The stereo covariance Σ of a landmark is given in
//!   the left camera's frame; the fit works in the CT frame, `x_ct = Rᵀ(x_cam − t)`
//!   with R the CT → camera rotation of the registration, so Σ_ct = `Rᵀ Σ R`
//!   ([`rotate_to_ct`]). With the frame's own rigid motion taken out first
//!   (`separate_rigid_motion`), the same rotation takes them on into its moving frame.
//! * **Covariance weighting** (eq. 3.51): `S_r = s·Σ_r⁻¹`, with one factor s such that
//!   the mean over landmarks of the *smallest* eigenvalue of S_r is 1
//!   ([`normalised_inverse_covariances`]): the least-trusted direction (the viewing
//!   axis, ~10× the lateral standard deviation) is weighted as with S = I and the
//!   better-seen directions more. The relative weights are the error model's.
//!   (Normalising the mean trace instead puts the viewing axis at ~1 % weight, so its
//!   match saturates only at θ ~100× larger and the default sweep 10⁻³…10⁶ no longer
//!   reaches saturation.)
//! * **Predictive risk.** With the fitted landmark positions `y_s(θ) = A(θ) D` (A the
//!   influence matrix of the seen landmarks) and D = H U_true + e, e ~ N(0, Σ),
//!   `‖r‖² + 2 tr(A(θ)Σ) − tr Σ` is an unbiased estimate of `E‖y_s(θ) − H_s U_true‖²`
//!   ([`FrameSubset::predictive_risk`]); Σ here is the absolute covariance (not
//!   normalised), whatever the fit's weighting.

use crate::fit::{LandmarkSpace, SweepWeights};
use crate::landmark_selection::Weights;
use crate::registration::{separate_rigid_motion, RigidTransform};
use crate::{DeformError, Result};
use nalgebra::Matrix3;

/// The landmark weights S of a frame's fit (eq. 3.25).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Weighting {
    /// S = I.
    Identity,
    /// S_r = s·Σ_r⁻¹, normalised as [`normalised_inverse_covariances`] (eq. 3.51).
    Covariance,
}

/// `Rᵀ Σ R`: a camera-frame covariance in the CT frame (x_ct = Rᵀ(x_cam − t)).
/// Covariances stay row-major arrays: they are plain data between crates.
pub fn rotate_to_ct(r: &Matrix3<f64>, cov: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let c = r.transpose() * (Matrix3::from_row_slice(cov.as_flattened()) * r);
    std::array::from_fn(|i| std::array::from_fn(|j| c[(i, j)]))
}

/// `S_r = s·Σ_r⁻¹` with s such that the mean smallest eigenvalue of S_r is 1 (eq. 3.51,
/// module doc).
pub fn normalised_inverse_covariances(cov: &[[[f64; 3]; 3]]) -> Result<Weights> {
    let Weights::Blocks(mut blocks) = Weights::from_covariances(cov)? else {
        return Err(DeformError::Unsupported {
            what: "inverse covariances: expected one weight block per landmark",
        });
    };
    let mean_smallest: f64 = blocks
        .iter()
        .map(|b| {
            Matrix3::from_row_slice(b.as_flattened())
                .symmetric_eigenvalues()
                .min()
        })
        .sum::<f64>()
        / blocks.len() as f64;
    for b in &mut blocks {
        for row in b.iter_mut() {
            for v in row.iter_mut() {
                *v /= mean_smallest;
            }
        }
    }
    Ok(Weights::Blocks(blocks))
}

/// One frame's fit, prepared: its weights on the seen landmarks, their displacements
/// (in the landmark space's order), the frame's rigid motion, and the noise model.
pub struct FrameSubset {
    /// The fit's weights on the seen landmarks ([`LandmarkSpace::prepare_subset`]).
    pub sweep: SweepWeights,
    /// Displacements of the seen landmarks (3 per landmark, m), in the moving frame
    /// when the frame's rigid motion was taken out.
    pub d: Vec<f64>,
    /// The frame's rigid motion (identity unless it was taken out).
    pub motion: RigidTransform,
    /// `p_k` of [`SweepWeights::influence_trace`] for the covariances.
    pub noise_projections: Vec<f64>,
    /// tr Σ over the seen landmarks (m²).
    pub trace_covariance: f64,
    /// Σ of each seen landmark in the fit's frame (m²).
    pub covariances: Vec<[[f64; 3]; 3]>,
}

impl FrameSubset {
    /// Prepares the fit of the landmarks `seen` (positions in `space`, increasing) with
    /// displacements `d` (3 per seen landmark, CT frame), CT positions `ct` and CT-frame
    /// covariances `covariances_ct` (one per seen landmark). With
    /// `separate_rigid_motion`, the frame's proper rigid motion (Kabsch) is fitted first
    /// and `d` becomes the residual in its moving frame, the covariances rotated with it.
    pub fn prepare(
        space: &LandmarkSpace,
        seen: &[usize],
        mut d: Vec<f64>,
        ct: &[[f64; 3]],
        covariances_ct: &[[[f64; 3]; 3]],
        weighting: Weighting,
        separate: bool,
    ) -> Result<Self> {
        let motion = if separate {
            separate_rigid_motion(ct, &mut d)
                .map_err(|e| DeformError::within("the frame's rigid motion (Kabsch)", e))?
        } else {
            RigidTransform::identity()
        };
        let covariances: Vec<[[f64; 3]; 3]> = covariances_ct
            .iter()
            .map(|c| rotate_to_ct(&motion.rotation, c))
            .collect();
        let weights = match weighting {
            Weighting::Identity => Weights::Identity,
            Weighting::Covariance => normalised_inverse_covariances(&covariances)?,
        };
        let sweep = space.prepare_subset(seen, &weights)?;
        let noise_projections = sweep.noise_projections(&covariances)?;
        Ok(FrameSubset {
            sweep,
            d,
            motion,
            noise_projections,
            trace_covariance: covariances
                .iter()
                .map(|c| c[0][0] + c[1][1] + c[2][2])
                .sum(),
            covariances,
        })
    }

    /// The misfit `Σ‖rᵢ‖²` (m²) of an evaluation with this RMS.
    pub fn misfit(&self, rms_landmarks_m: f64) -> f64 {
        self.sweep.seen().len() as f64 * rms_landmarks_m.powi(2)
    }

    /// The unbiased estimate of the landmark prediction error `E‖y_s(θ) − H_sU_true‖²`
    /// (m²): `‖r‖² + 2 tr(A(θ)Σ) − tr Σ`, from the RMS of the last evaluation at θ.
    pub fn predictive_risk(&self, theta: f64, rms_landmarks_m: f64) -> f64 {
        self.misfit(rms_landmarks_m)
            + 2.0 * self.sweep.influence_trace(theta, &self.noise_projections)
            - self.trace_covariance
    }

    /// The same estimate for the rigid fit (θ → 0).
    pub fn predictive_risk_rigid(&self, rms_landmarks_m: f64) -> f64 {
        self.misfit(rms_landmarks_m)
            + 2.0 * self.sweep.influence_trace_rigid(&self.noise_projections)
            - self.trace_covariance
    }

    /// √(tr Σ / m): the RMS to the landmarks that the true shape would have.
    pub fn noise_rms_m(&self) -> f64 {
        (self.trace_covariance / self.sweep.seen().len() as f64).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn covariance_rotates_like_a_tensor_and_the_least_trusted_direction_has_unit_weight() {
        // Rotation by 90° about z: camera x = CT y. A covariance long along camera z
        // stays along z; one long along camera x becomes long along CT y.
        let r = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let cov = [[4.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 9.0]];
        let c = rotate_to_ct(&r, &cov);
        assert_eq!(c, [[1.0, 0.0, 0.0], [0.0, 4.0, 0.0], [0.0, 0.0, 9.0]]);
        // Both have smallest inverse variance 1/9 (along z): scaled to 1.
        let w = normalised_inverse_covariances(&[cov, c]).unwrap();
        let Weights::Blocks(b) = w else { panic!() };
        assert!((b[0][2][2] - 1.0).abs() < 1e-12 && (b[1][2][2] - 1.0).abs() < 1e-12);
        // Relative weights are the inverse variances: 1/4 : 1 : 1/9 along x, y, z.
        assert!((b[0][0][0] - 9.0 / 4.0).abs() < 1e-12 && (b[0][1][1] - 9.0).abs() < 1e-12);
    }
}
