//! The penalty fit of the CT model to landmark displacements (thesis 3.2.2,
//! eq. 3.17–3.27, 3.51).
//!
//! Minimise over the nodal displacements `U` (length 3n)
//!
//! ```text
//! W(U) = ½ UᵀKU + ½ Θ (HU − D)ᵀ S (HU − D)                        (eq. 3.25)
//! ```
//!
//! whose minimiser solves `(K + Θ HᵀSH) U = Θ HᵀS D` (eq. 3.27).
//!
//! **Scaled weight (eq. 3.26).** The thesis scales Θ by "the average stiffness of the
//! nodes divided among the l landmarks". We read this as
//!
//! ```text
//! Θ = θ · trace(K) / (n · l)          (n = number of mesh nodes, l = landmarks)
//! ```
//!
//! i.e. `trace(K)/n` is the stiffness per node (summed over its 3 axes), shared among
//! the `l` landmarks; θ is dimensionless and comparable across models. See
//! [`theta_scale`].
//!
//! Two solvers, which must agree:
//! * [`penalty::solve_full`] — the reference: one sparse Cholesky of `K + ΘHᵀSH` per θ.
//! * [`landmark_space::LandmarkSpace`] — one Cholesky of `K₀ = K + cHᵀH` per CT model and
//!   landmark set, then every (θ, D, S) costs a dense `3l × 3l` solve (DESIGN.md,
//!   "The θ sweep is almost free").
//!
//! [`joint`] fits all instants of a cycle at once in landmark space (stereo covariances,
//! temporal smoothness, regularisation by the evidence; issue 15).
//!
//! The frame and cycle fit of the pipeline: [`cycle::CycleFit`] holds what the frames
//! of a cycle share and fits one frame ([`cycle::CycleFit::fit_frame`], modelling
//! decisions in the [`frame`] module doc) into a [`record::FitRecord`]; [`noise`] holds
//! the stereo noise model (weights of eq. 3.51, predictive risk), [`smoothness`] the
//! measures of the 25 % rule, [`truth`] the scoring against ground truth.
//!
//! [`ordering`] computes the geometric nested-dissection ordering of a voxel mesh that
//! both Cholesky factorisations use ([`cholesky::SparseCholesky`]).

// Index loops mirror the component formulas (a, b nodes; i, j axes) of the equations.
#![allow(clippy::needless_range_loop)]

pub mod cholesky;
pub mod cycle;
pub mod frame;
pub mod joint;
pub mod landmark_space;
pub mod noise;
pub mod ordering;
pub mod penalty;
pub mod record;
pub mod reference_distance;
pub mod smoothness;
pub mod sweep;
pub mod truth;

pub use cycle::{CycleFit, CycleFitParams};
pub use frame::ThetaRule;
pub use landmark_space::{LandmarkFit, LandmarkSpace, LandmarkSpaceParams, Workspace};
pub use penalty::solve_full;
pub use record::FitRecord;
pub use reference_distance::{PhiGram, ReferenceDistance};
pub use sweep::SweepWeights;

use crate::elasticity::SymCsc;

/// Typed failures of the elastic fit (wrapped in [`crate::DeformError::Fit`]).
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// Fewer than three landmarks: rigid motions are not fixed.
    #[error("the fit needs at least 3 non-collinear landmarks, got {count}")]
    TooFewLandmarks {
        /// Number of landmarks given.
        count: usize,
    },
    /// All landmark element centres lie on one line.
    #[error(
        "the {count} landmarks are collinear (largest distance from their line is \
         {relative_spread:e} of its length): the rotation about that line is not fixed"
    )]
    CollinearLandmarks {
        /// Number of landmarks.
        count: usize,
        /// Largest distance from the line through the landmarks, relative to its length.
        relative_spread: f64,
    },
    /// A landmark is not inside a solid element of the mesh.
    #[error("landmark {landmark} at {position:?} m is outside the mesh: {detail}")]
    LandmarkOutsideMesh {
        /// Index of the landmark.
        landmark: usize,
        /// Its position (NaN when it was given as an element index).
        position: [f64; 3],
        /// What exactly is wrong.
        detail: String,
    },
    /// A NaN or infinite input value.
    #[error("{what} {index} is not finite")]
    NonFinite {
        /// Which input.
        what: String,
        /// Index of the first bad entry.
        index: usize,
    },
    /// θ must be a positive finite number.
    #[error("the penalty weight θ must be positive and finite, got {theta}")]
    BadTheta {
        /// The rejected value.
        theta: f64,
    },
    /// Input lengths do not match.
    #[error("{what}: expected length {expected}, got {got}")]
    DimensionMismatch {
        /// Which input.
        what: String,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// A weight block is not symmetric positive definite.
    #[error("weight block of landmark {landmark}: {detail}")]
    BadWeights {
        /// Landmark index.
        landmark: usize,
        /// What is wrong.
        detail: String,
    },
    /// A sparse or dense factorisation failed (matrix not positive definite, e.g. a
    /// mesh part without three non-collinear landmarks of its own, or out of memory).
    #[error("factorisation failed: {0}")]
    Factorization(String),
    /// The plane sweep (thesis A.3.3) found no antitragus, on either surface.
    #[error(
        "the plane sweep found no antitragus (on the marching-cubes surface: {on_marching}; \
         on the voxel faces: {on_faces})"
    )]
    NoAntitragus {
        /// Why it failed on the marching-cubes surface.
        on_marching: String,
        /// Why it failed on the voxel faces of the mesh.
        on_faces: String,
    },
    /// The smoothness measure has no surface above the antitragus.
    #[error("no surface of the ear lies above the antitragus; lower it")]
    NothingAboveAntitragus,
    /// A step of a frame's or a cycle's fit failed (`source` says how).
    #[error("{step}")]
    Step {
        /// Which step.
        step: FitStep,
        /// The failure.
        #[source]
        source: Box<crate::DeformError>,
    },
}

/// The steps of the frame and cycle fit ([`cycle::CycleFit`]) that a failure names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FitStep {
    /// Preparing a frame's landmarks (subset, weights, rigid motion).
    Landmarks { frame: usize },
    /// The landmark-space operator of the cycle.
    LandmarkSpace,
    /// The 25 % rule's θ selection.
    Selection { frame: usize },
    /// The discrepancy rule.
    Discrepancy { frame: usize },
    /// The predictive-risk rule.
    Risk { frame: usize },
    /// The joint fit of the cycle.
    Joint,
}

impl std::fmt::Display for FitStep {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FitStep::Landmarks { frame } => write!(f, "frame {frame}: its landmarks"),
            FitStep::LandmarkSpace => write!(f, "landmark-space operator of the cycle"),
            FitStep::Selection { frame } => write!(f, "frame {frame}: θ selection"),
            FitStep::Discrepancy { frame } => write!(f, "frame {frame}: θ by the discrepancy rule"),
            FitStep::Risk { frame } => write!(f, "frame {frame}: θ by the predictive-risk rule"),
            FitStep::Joint => write!(f, "the joint fit of the cycle"),
        }
    }
}

/// Names the step of a failure ([`FitError::Step`]).
pub(crate) trait StepContext<T> {
    fn step(self, step: FitStep) -> crate::Result<T>;
}

impl<T> StepContext<T> for crate::Result<T> {
    fn step(self, step: FitStep) -> crate::Result<T> {
        self.map_err(|e| {
            FitError::Step {
                step,
                source: Box::new(e),
            }
            .into()
        })
    }
}

/// `trace(K) / (n · l)`: the factor of eq. 3.26, `Θ = θ · theta_scale`.
pub fn theta_scale(k: &SymCsc, landmark_count: usize) -> f64 {
    let n_nodes = k.n / 3;
    k.trace() / (n_nodes as f64 * landmark_count as f64)
}

/// Rejects θ ≤ 0, NaN and ∞.
pub fn check_theta(theta: f64) -> crate::Result<()> {
    if theta.is_finite() && theta > 0.0 {
        Ok(())
    } else {
        Err(FitError::BadTheta { theta }.into())
    }
}

/// Checks a landmark displacement vector `D` (length 3l, finite).
pub fn check_displacements(d: &[f64], l: usize) -> crate::Result<()> {
    if d.len() != 3 * l {
        return Err(FitError::DimensionMismatch {
            what: "landmark displacements D".into(),
            expected: 3 * l,
            got: d.len(),
        }
        .into());
    }
    if let Some(i) = d.iter().position(|v| !v.is_finite()) {
        return Err(FitError::NonFinite {
            what: "landmark displacement component".into(),
            index: i,
        }
        .into());
    }
    Ok(())
}
