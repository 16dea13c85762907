//! The record of one frame's fit ([`FitRecord`]): plain, serialisable data, stored as
//! the fit task's result by the pipeline and read back by its reports. The numbers are
//! those of [`super::cycle::CycleFit::fit_frame`] (module doc of [`super::frame`]).

use serde::{Deserialize, Serialize};

/// JSON has no NaN: serde_json writes it as `null`; these read `null` back as NaN, so a
/// record with an undefined value (a skipped frame, an undefined curvature) round-trips.
mod nan_as_null {
    use serde::{Deserialize, Deserializer};
    pub fn one<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
    pub fn many<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        Ok(Vec::<Option<f64>>::deserialize(d)?
            .into_iter()
            .map(|v| v.unwrap_or(f64::NAN))
            .collect())
    }
}

/// The θ sweep of one frame (for the θ-selection figure).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct ThetaCurve {
    pub thetas: Vec<f64>,
    #[serde(deserialize_with = "nan_as_null::many")]
    pub rms_landmarks_m: Vec<f64>,
    /// Smoothness per θ (energy, or mean k_max in 1/m).
    #[serde(deserialize_with = "nan_as_null::many")]
    pub smoothness: Vec<f64>,
    /// Normalised smoothness and its degree-5 fit (empty for a fixed θ).
    #[serde(deserialize_with = "nan_as_null::many")]
    pub normalised: Vec<f64>,
    #[serde(deserialize_with = "nan_as_null::many")]
    pub fitted: Vec<f64>,
    pub threshold: f64,
    /// RMS distance to the true nodes per θ (with ground truth).
    pub truth_rms_m: Option<Vec<f64>>,
    /// Unbiased estimate of the landmark prediction error Σ‖yᵢ − (HU_true)ᵢ‖² per θ, m².
    #[serde(default, deserialize_with = "nan_as_null::many")]
    pub predictive_risk_m2: Vec<f64>,
}

/// What the fit of one frame gave (stored as the fit task's record).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct FitRecord {
    pub frame: usize,
    /// Why the frame was not fitted (fewer than 3 usable landmarks).
    pub skipped: Option<String>,
    #[serde(deserialize_with = "nan_as_null::one")]
    pub theta: f64,
    #[serde(deserialize_with = "nan_as_null::one")]
    pub rms_landmarks_m: f64,
    #[serde(deserialize_with = "nan_as_null::one")]
    pub smoothness: f64,
    /// √(tr Σ / m): the RMS to the landmarks expected of the true shape (stereo noise).
    #[serde(default = "nan", deserialize_with = "nan_as_null::one")]
    pub noise_rms_m: f64,
    /// True when a noise rule's θ is an end of the sweep (`fit.theta_range`): the
    /// discrepancy bound already met at the lowest θ, or the risk still falling at the
    /// highest.
    #[serde(default)]
    pub theta_at_sweep_end: bool,
    pub landmarks_seen: usize,
    /// Ear-canal point moved with the fitted shape (the acoustic source), m.
    pub source_m: [f64; 3],
    pub truth_rms_m: Option<f64>,
    pub truth_max_m: Option<f64>,
    /// The sweep's θ with the least RMS distance to the truth, and that distance.
    pub best_theta: Option<f64>,
    pub best_truth_rms_m: Option<f64>,
    /// The rule chose the rigid fit (θ → 0): the landmarks do not support a deformation
    /// (`theta` is then 0).
    #[serde(default)]
    pub rigid: bool,
    /// RMS distance of the rigid fit (θ → 0) to the truth (with ground truth).
    #[serde(default)]
    pub rigid_truth_rms_m: Option<f64>,
    /// The joint fit's choice (`fit.theta = "joint"`).
    #[serde(default)]
    pub joint: Option<JointSummary>,
    pub curve: Option<ThetaCurve>,
    /// Seconds: the cycle's landmark-space build (Cholesky, block solve, projections;
    /// non-zero only on the frame whose fit triggered it), then this frame's subset,
    /// θ sweep, selection and chosen shape (timings, not results).
    #[serde(default)]
    pub build_seconds: f64,
    #[serde(default)]
    pub selection_seconds: f64,
}

fn nan() -> f64 {
    f64::NAN
}

/// What the joint fit of the cycle chose ([`super::joint`]), the same in every
/// frame's record of the cycle.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct JointSummary {
    /// Weight of each instant's strain energy α and of each step's β (J1), and the
    /// search scale α₀.
    pub alpha: f64,
    pub beta: f64,
    /// Weight of each step's squared landmark motion η (J1, m⁻²).
    pub eta: f64,
    pub alpha0: f64,
    pub log_evidence: f64,
    /// α at the rigid end of its range: the cycle was fitted rigidly.
    pub rigid: bool,
    /// α or β at an end of the search range.
    pub at_range_end: bool,
    /// Instants fitted jointly, evidence evaluations, and seconds of the joint fit
    /// (after the landmark-space build; timings, not results).
    pub instants: usize,
    pub evaluations: usize,
    pub seconds: f64,
    /// α_t of each instant (J5; all equal for `fit.joint_alpha = "shared"`) and whether
    /// the evidence put it at the rigid end.
    #[serde(default)]
    pub alphas: Vec<f64>,
    #[serde(default)]
    pub rigid_instants: Vec<bool>,
    /// The moving-frame passes (`fit.joint_motion = "finite"`).
    #[serde(default)]
    pub moving: Option<MovingSummary>,
}

/// The moving-frame passes of the joint fit ([`super::joint::fit_cycle_moving`]).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct MovingSummary {
    /// log Z of the linearised fit (pass 0); the kept pass's is `log_evidence`.
    pub log_evidence_linearised: f64,
    /// The pass kept (0: the linearised fit), the passes made, and whether the last
    /// rigid update was below the tolerance.
    pub kept_pass: usize,
    pub passes: usize,
    pub converged: bool,
}

impl FitRecord {
    /// The record of a frame that was not fitted (`why`: fewer than 3 usable
    /// landmarks); the source stays at the undeformed ear canal.
    pub fn skipped(frame: usize, why: String, landmarks_seen: usize, source_m: [f64; 3]) -> Self {
        FitRecord {
            frame,
            skipped: Some(why),
            theta: f64::NAN,
            rms_landmarks_m: f64::NAN,
            smoothness: f64::NAN,
            noise_rms_m: f64::NAN,
            theta_at_sweep_end: false,
            landmarks_seen,
            source_m,
            truth_rms_m: None,
            truth_max_m: None,
            best_theta: None,
            best_truth_rms_m: None,
            rigid: false,
            rigid_truth_rms_m: None,
            joint: None,
            curve: None,
            build_seconds: 0.0,
            selection_seconds: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_skipped_record_round_trips_through_json() {
        let r = FitRecord {
            curve: Some(ThetaCurve {
                thetas: vec![1.0, 2.0],
                rms_landmarks_m: vec![f64::NAN, 1.0],
                smoothness: vec![0.5, f64::NAN],
                normalised: vec![],
                fitted: vec![],
                threshold: 0.25,
                truth_rms_m: None,
                predictive_risk_m2: vec![],
            }),
            build_seconds: 1.0,
            selection_seconds: 2.0,
            ..FitRecord::skipped(3, "2 usable landmarks".into(), 2, [0.0; 3])
        };
        let back: FitRecord = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert!(back.theta.is_nan() && back.smoothness.is_nan());
        let c = back.curve.unwrap();
        assert!(c.rms_landmarks_m[0].is_nan() && c.rms_landmarks_m[1] == 1.0);
        assert_eq!(back.skipped, r.skipped);
    }
}
