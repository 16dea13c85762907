//! Finite rigid motion per instant: the joint fit read in moving frames (J4), found by
//! fixed-point passes of [`super::search`] (module doc of [`super`]).

use super::search::fit_cycle_from;
use super::{fit_cycle, JointFit, JointFrame, JointParams};
use crate::error::{DeformError, Result};
use crate::fit::FitError;
use crate::registration::{kabsch, RigidTransform};
use nalgebra::Vector3;

/// Parameters of [`fit_cycle_moving`]. `Default` is the documented default.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MovingParams {
    /// The search of each pass (default [`JointParams::default`]).
    pub joint: JointParams,
    /// Passes after the linearised one (default 3).
    pub max_passes: usize,
    /// Stop when a pass's rigid update moves no landmark by more than this, m
    /// (default 10⁻⁶, far below the stereo noise).
    pub tolerance_m: f64,
}

impl Default for MovingParams {
    fn default() -> Self {
        MovingParams {
            joint: JointParams::default(),
            max_passes: 3,
            tolerance_m: 1e-6,
        }
    }
}

/// Result of [`fit_cycle_moving`].
#[derive(Clone, Debug)]
pub struct MovingFit {
    /// The kept pass's joint fit; its `y` and `g` are in the moving frames.
    pub fit: JointFit,
    /// `Q_t` of each instant (J4): the fitted shape of instant t is `Q_t(X + Φ g_t)`.
    pub motions: Vec<RigidTransform>,
    /// log Z (J3) of the linearised fit (pass 0, `Q = I`).
    pub log_evidence_linearised: f64,
    /// The pass kept (0: the linearised fit) and the passes made after pass 0.
    pub kept_pass: usize,
    pub passes: usize,
    /// The last rigid update moved no landmark by more than `tolerance_m`.
    pub converged: bool,
}

/// `a ∘ b`: x ↦ a(b(x)) (both rigid).
fn compose(a: &RigidTransform, b: &RigidTransform) -> RigidTransform {
    RigidTransform {
        rotation: a.rotation * b.rotation,
        translation: a.rotation * b.translation + a.translation,
        scale: 1.0,
    }
}

/// The observations of one instant in the moving frame of `q` (J4).
fn to_moving(f: &JointFrame, q: &RigidTransform, points: &[[f64; 3]]) -> JointFrame {
    let mut d = Vec::with_capacity(f.d.len());
    for (k, &r) in f.seen.iter().enumerate() {
        let x = points[r];
        let seen_at = [
            x[0] + f.d[3 * k],
            x[1] + f.d[3 * k + 1],
            x[2] + f.d[3 * k + 2],
        ];
        let back = q.apply_inverse(seen_at);
        d.extend_from_slice(&std::array::from_fn::<f64, 3, _>(|a| back[a] - x[a]));
    }
    let covariances = f
        .covariances
        .iter()
        .map(|c| crate::fit::noise::rotate_to_ct(&q.rotation, c))
        .collect();
    JointFrame {
        seen: f.seen.clone(),
        d,
        covariances,
    }
}

/// The joint fit of a cycle with a finite rigid motion per instant (module doc, J4).
/// `points` are the l landmark positions of the landmark space (CT frame, metres, in its
/// order), the rest as [`fit_cycle`].
pub fn fit_cycle_moving(
    g_mat: &[f64],
    c: f64,
    points: &[[f64; 3]],
    frames: &[JointFrame],
    params: &MovingParams,
) -> Result<MovingFit> {
    let l = points.len();
    if g_mat.len() != 9 * l * l {
        return Err(FitError::DimensionMismatch {
            what: "joint fit (moving frames): landmark stiffness G for the landmark points".into(),
            expected: 9 * l * l,
            got: g_mat.len(),
        }
        .into());
    }
    if !(params.tolerance_m > 0.0 && params.tolerance_m.is_finite()) {
        return Err(DeformError::OutOfRange {
            what: "joint fit (moving frames): tolerance_m (m)",
            value: params.tolerance_m,
            expected: "positive and finite",
        });
    }
    let mut fit = fit_cycle(g_mat, c, frames, &params.joint)?;
    let log_evidence_linearised = fit.log_evidence;
    let mut motions = vec![RigidTransform::identity(); frames.len()];
    let mut kept = (fit.clone(), motions.clone(), 0usize);
    let (mut passes, mut converged) = (0usize, false);
    loop {
        let mut moved = 0.0f64;
        for (q, y) in motions.iter_mut().zip(&fit.y) {
            let fitted: Vec<[f64; 3]> = points
                .iter()
                .enumerate()
                .map(|(r, x)| [x[0] + y[3 * r], x[1] + y[3 * r + 1], x[2] + y[3 * r + 2]])
                .collect();
            let k = kabsch(points, &fitted)?;
            moved = points
                .iter()
                .map(|x| (Vector3::from(k.apply(*x)) - Vector3::from(*x)).norm())
                .fold(moved, f64::max);
            *q = compose(q, &k);
        }
        if moved <= params.tolerance_m {
            converged = true;
            break;
        }
        if passes == params.max_passes {
            break;
        }
        let moving: Vec<JointFrame> = frames
            .iter()
            .zip(&motions)
            .map(|(f, q)| to_moving(f, q, points))
            .collect();
        fit = fit_cycle_from(g_mat, c, &moving, &params.joint, Some(&fit.decades))?;
        passes += 1;
        if fit.log_evidence > kept.0.log_evidence + params.joint.min_gain {
            kept = (fit.clone(), motions.clone(), passes);
        }
    }
    let (fit, motions, kept_pass) = kept;
    Ok(MovingFit {
        fit,
        motions,
        log_evidence_linearised,
        kept_pass,
        passes,
        converged,
    })
}
