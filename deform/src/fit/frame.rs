//! The fit of one frame (thesis 3.2, 4.1–4.3): the landmark space on the landmarks seen
//! in that frame, a log-spaced θ sweep (eq. 3.25–3.27), a smoothness measure above the
//! antitragus ([`super::smoothness`]), θ by a rule ([`ThetaRule`]), the fitted shape;
//! with ground truth, the distance of every θ's shape to the true one
//! ([`super::truth`]). The entry point is [`CycleFit::fit_frame`].
//!
//! Choices written down here (the thesis is silent or vague):
//! * **One landmark-space operator per cycle.** It is built once, on every CT landmark
//!   that some frame of the cycle sees, and each frame's fit uses the subset it sees
//!   (Schur complement, [`super::sweep`]): exact, not an approximation, and Θ's `l`
//!   (eq. 3.26) is that frame's count. The operator is built when the first frame needs
//!   it, so a resumed run with every fit done builds nothing; a frame's result does not
//!   depend on which frames share a run or a shard (the landmark set is the whole
//!   cycle's).
//! * **Covariance weighting** (eq. 3.51): `S_r = Σ_r⁻¹` with Σ_r the stereo covariance
//!   rotated into the CT frame, scaled so that the mean smallest eigenvalue of S_r is 1
//!   ([`super::noise`] module doc).
//! * **Smoothness above the antitragus**: the plane sweep (A.3.1, A.3.3) or a height;
//!   the energy `gᵀ(ΦᵀK_srfΦ)g` (eq. 3.30–3.45) or the mean maximum principal curvature
//!   (A.3.4) ([`super::smoothness`] module doc). The 25 % rule ([`ThetaRule::Auto`],
//!   thesis 4.1–4.2) reads it.
//! * **Two rules from the stereo error model** beside the thesis's 25 % rule
//!   (`crate::theta_selection` module doc): [`ThetaRule::Discrepancy`], the smallest θ (refined
//!   by bisection) whose landmark misfit `Σ‖rᵢ‖²` is at most `τ·Σ tr Σᵢ`, and
//!   [`ThetaRule::Upre`], the θ minimising the unbiased estimate
//!   `Σ‖rᵢ‖² + 2 tr(AΣ) − tr Σ` of the landmark prediction error
//!   ([`super::noise::FrameSubset::predictive_risk`]). Σᵢ is the stereo covariance in
//!   the CT frame (not normalised), whatever the fit's weighting. Neither reads the
//!   smoothness measure (still computed and reported); the record holds
//!   `noise_rms_m = √(tr Σ / m)`, the RMS to the landmarks that the true shape would
//!   have, and the curve the risk estimate at every θ.
//! * **The rigid fit as a choice** (issue 15). The noise rules may choose θ → 0, the
//!   rigid fit ([`LandmarkSpace::evaluate_rigid`](super::LandmarkSpace::evaluate_rigid): the S-weighted least-squares rigid
//!   motion of the seen landmarks, no deformation): `discrepancy` when the rigid fit's
//!   misfit already meets the bound (the least deformed fit that does), `upre` when the
//!   rigid fit's estimated risk (with `tr(AΣ)` of the rigid projector) is at most that
//!   of the θ the sweep gave. The record then has `rigid = true` and `theta = 0`, and
//!   `pinna fit` marks the frame `R`. Every record holds `rigid_truth_rms_m` (with
//!   ground truth), the rigid fit's distance to the truth. The 25 % rule is the
//!   thesis's and never chooses it.
//! * **The joint fit** ([`ThetaRule::Joint`]; [`super::joint`]): every fitted frame of
//!   the cycle at once, in frame order, weighted by the absolute stereo covariances Σ
//!   (whatever the weighting says), each frame's strain energy weighted by α, each
//!   step's strain energy by β and squared landmark motion by η, the three chosen by
//!   the evidence (marginal likelihood) of the Gaussian model. Made once, when the first
//!   frame needs it; every frame's record carries the choice (`joint`), and its `theta`
//!   is the θ of eq. 3.26 whose Θ equals 1/α (0 when the evidence chose the rigid end:
//!   `rigid`). A frame skipped for too few landmarks is left out of the chain (its
//!   neighbours become adjacent). The curve, best θ and rigid fit in the record are the
//!   per-frame sweep's, for comparison. With `per_instant_alpha` (the default of the
//!   pipeline) each instant has its own α_t, chosen by the evidence with the others
//!   (J5); an instant whose α_t is at the rigid end is fitted rigidly and marked `R`,
//!   and its `theta` is 0. With [`JointMotion::Finite`] (the default) each instant also
//!   has a proper rigid motion Q_t and the joint model is fitted in the moving frames
//!   (J4, passes kept by the evidence); the shape is `Q_t(X + Φg_t)` (after the frame's
//!   own motion when `separate_rigid_motion` is on). [`JointMotion::Linearised`] and a
//!   shared α are the fit of issue 15's first round (BENCHMARKS.md compares them).
//! * **Registration** ([`super::cycle::Registration`]): Kabsch (default, thesis 3.1.3)
//!   or weighted by the inverse stereo covariances of the reference frame
//!   ([`crate::registration::kabsch_weighted`]). The registration's error is a rigid
//!   motion common to every frame; every frame but the reference carries it into its
//!   distance to the truth (BENCHMARKS.md, issue 15).
//! * **Landmark footprint** ([`super::cycle::Footprint`]): `Element` (default, thesis
//!   eq. 3.17) takes a landmark's model displacement at the centre of the element
//!   carrying its dot's centroid; `Dot` averages it over the centres of all the dot's
//!   voxels, so the loaded patch keeps the dot's physical size as the voxels shrink
//!   (`crate::landmark_selection` module doc). The footprints' `HᵀH` couples all nodes
//!   of a dot, so `K₀` gets a wider pattern (more fill).
//! * **Optionally, each frame's rigid motion is taken out first**
//!   (`separate_rigid_motion`; off by default, as in the thesis). Linear elasticity
//!   represents a rotation by ψ only to first order: the linearised rotation moves a
//!   point at distance r off its circle by r(1 − cos ψ) ≈ rψ²/2 (0.44 mm at r = 20 mm
//!   for the phantom's 12° tilt), and the fit can remove that only by straining the
//!   ear. So for each frame the proper rigid motion Q(x) = R x + t that best maps the CT
//!   landmarks onto the frame's (Kabsch, in the CT frame of the registration) is fitted
//!   first; the elastic fit then matches the residual displacements `Rᵀ(q − t) − x` in
//!   the moving frame (covariances `RᵀΣR`), and the fitted shape is `Q(X + U)`.
//!   Smoothness (energy, curvature) is invariant under Q, the landmark RMS too; the
//!   truth is compared in the moving frame, where the distance is the same
//!   (`Rᵀ(x_true − t) − X` against U, [`super::truth::in_moving_frame`]). The θ → 0
//!   limit is then the exact rigid fit instead of a linearised one. Measured on the
//!   phantom (σ = 1 px, energy measure, BENCHMARKS.md): the least truth error of the
//!   sweep drops by 10 % at 0.25 mm and 0–4 % at 0.1 mm, the chosen θ's by 3–4 % and
//!   < 1 %: the stereo noise, not the linearised rotation, limits these fits, so the
//!   thesis's form stays the default.

use super::cycle::{CycleFit, JointCycle};
use super::record::{FitRecord, JointSummary, ThetaCurve};
use super::truth::{in_moving_frame, rms_and_max};
use super::{FitStep, ReferenceDistance, StepContext, Workspace};
use crate::registration::RigidTransform;
use crate::theta_selection::{discrepancy_theta, min_risk_theta, select_theta, SelectParams, Span};
use crate::{DeformError, Result};
use nalgebra::Vector3;

/// The joint fit's rigid motion per instant ([`super::joint`] module doc, J4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointMotion {
    /// A proper rigid motion per instant, the deformation in its moving frame (J4).
    Finite,
    /// Only the linearised rigid modes of the landmark stiffness (J1).
    Linearised,
}

/// How a frame's fit is chosen (module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ThetaRule {
    /// This θ (eq. 3.26).
    Fixed(f64),
    /// The thesis's threshold rule on the smoothness curve (4.1–4.2), with this span.
    Auto { span: Span },
    /// The smallest θ whose misfit is at most `tau · Σ tr Σᵢ`, or the rigid fit.
    Discrepancy { tau: f64 },
    /// The θ of least estimated landmark prediction error, or the rigid fit.
    Upre,
    /// The joint fit of the cycle ([`super::joint`]).
    Joint {
        motion: JointMotion,
        /// One α per instant (J5) instead of one for the cycle (J1).
        per_instant_alpha: bool,
    },
}

/// The fit a rule chose for one frame.
#[derive(Clone, Copy)]
enum Choice<'j> {
    /// The sweep's fit at this θ.
    Theta(f64),
    /// The rigid fit (θ → 0).
    Rigid,
    /// Instant `t` of the joint fit of the cycle.
    Joint(&'j JointCycle, usize),
}

impl CycleFit<'_> {
    /// The index of `frame` among the registered frames, and why it is not fitted.
    fn frame_index(&self, frame: usize) -> Result<(usize, Option<&str>)> {
        self.displacements
            .frames
            .iter()
            .enumerate()
            .find(|(_, f)| f.frame == frame)
            .map(|(i, f)| (i, f.skipped.as_deref()))
            .ok_or_else(|| DeformError::NotFound {
                what: "frame",
                key: frame.to_string(),
                among: "the observations",
            })
    }

    /// Whether `frame` is fitted (false: too few usable landmarks, the record says why).
    pub fn is_fitted(&self, frame: usize) -> Result<bool> {
        Ok(self.frame_index(frame)?.1.is_none())
    }

    /// Fits frame `frame`; returns the record and the displacement U (3n, metres;
    /// empty for a skipped frame). `truth` is the true displacement `x_true − X` (3n)
    /// when there is ground truth (then [`super::cycle::CycleFitParams::with_truth`]).
    pub fn fit_frame(&self, frame: usize, truth: Option<&[f64]>) -> Result<(FitRecord, Vec<f64>)> {
        let (index, skipped) = self.frame_index(frame)?;
        if let Some(why) = skipped {
            let record =
                FitRecord::skipped(frame, why.into(), self.observed[index], self.ear_canal_m);
            return Ok((record, Vec::new()));
        }
        let mesh = self.mesh;
        if let Some(t) = truth {
            crate::error::check_len(
                "true displacement values (3 per mesh node)",
                t.len(),
                3 * mesh.node_count(),
            )
            .map_err(|e| DeformError::within(format!("frame {frame}"), e))?;
        }
        let (shared, build_seconds) = self.shared()?;
        let t_select = std::time::Instant::now();
        let ls = &shared.space;
        let subset = self
            .frame_subset(shared, index)
            .step(FitStep::Landmarks { frame })?;
        let (sweep, d, motion) = (&subset.sweep, &subset.d, &subset.motion);
        // The truth as a displacement in the frame's moving frame (module doc).
        let separate = self.params.separate_rigid_motion;
        let truth_moving = truth
            .filter(|_| separate)
            .map(|t| in_moving_frame(t, &mesh.nodes, motion));
        let distance = truth_moving
            .as_deref()
            .or(truth)
            .zip(shared.gram.as_ref())
            .map(|(t, gram)| ReferenceDistance::with_gram(ls, gram.clone(), t))
            .transpose()?;
        let mut ws = Workspace::default();
        let mut u = vec![0.0; 3 * mesh.node_count()];
        let mut moved = Vec::new();
        let (mut rms, mut truth_rms, mut risk) = (Vec::new(), Vec::new(), Vec::new());
        // The coefficients g(θ) of every θ, column by column, for one smoothness pass.
        let mut coefficients = Vec::with_capacity(self.thetas.len() * ls.landmark_count() * 3);
        for &t in &self.thetas {
            let ev = ls.evaluate_sweep(t, sweep, d, &mut ws)?;
            rms.push(ev.rms_landmarks_m);
            risk.push(subset.predictive_risk(t, ev.rms_landmarks_m));
            coefficients.extend_from_slice(&ws.g);
            if let Some(d) = &distance {
                truth_rms.push(d.rms(&ws.g));
            }
        }
        let smooth = self
            .measure
            .sweep(&shared.smoothness, &coefficients, self.thetas.len())?;
        let undeformed = self.measure.undeformed();
        // The rigid fit (θ → 0): what a rule may fall back to, and the benchmark's
        // "no deformation" reference.
        let ev_rigid = ls.evaluate_rigid(sweep, d, &mut ws)?;
        let rigid_truth_rms_m = distance.as_ref().map(|dd| dd.rms(&ws.g));
        // The rule's θ, its curves for the figure, and whether a noise rule stopped at
        // an end of the sweep (then the sweep's range, not the data, set θ). A noise
        // rule takes the rigid fit when it meets the rule's criterion at least as well
        // as the θ the sweep gave (module doc).
        let (choice, normalised, fitted, at_sweep_end) = match self.params.rule {
            ThetaRule::Fixed(t) => (Choice::Theta(t), Vec::new(), Vec::new(), false),
            ThetaRule::Auto { span } => {
                let params = SelectParams {
                    threshold: self.params.threshold,
                    span,
                    ..SelectParams::default()
                };
                let s = select_theta(&self.thetas, &smooth, undeformed, &params)
                    .step(FitStep::Selection { frame })?;
                (Choice::Theta(s.theta), s.normalised, s.fitted, false)
            }
            ThetaRule::Discrepancy { tau } => {
                let bound = tau * subset.trace_covariance;
                if subset.misfit(ev_rigid.rms_landmarks_m) <= bound {
                    (Choice::Rigid, Vec::new(), Vec::new(), false)
                } else {
                    let misfit: Vec<f64> = rms.iter().map(|&r| subset.misfit(r)).collect();
                    let c = discrepancy_theta(&self.thetas, &misfit, bound, |t| {
                        Ok(subset.misfit(ls.evaluate_sweep(t, sweep, d, &mut ws)?.rms_landmarks_m))
                    })
                    .step(FitStep::Discrepancy { frame })?;
                    (
                        Choice::Theta(c.theta),
                        Vec::new(),
                        Vec::new(),
                        c.at_lower_end || c.at_upper_end,
                    )
                }
            }
            ThetaRule::Upre => {
                let c = min_risk_theta(&self.thetas, &risk, |t| {
                    let ev = ls.evaluate_sweep(t, sweep, d, &mut ws)?;
                    Ok(subset.predictive_risk(t, ev.rms_landmarks_m))
                })
                .step(FitStep::Risk { frame })?;
                if subset.predictive_risk_rigid(ev_rigid.rms_landmarks_m) <= c.value {
                    (Choice::Rigid, Vec::new(), Vec::new(), false)
                } else {
                    (
                        Choice::Theta(c.theta),
                        Vec::new(),
                        Vec::new(),
                        c.at_lower_end || c.at_upper_end,
                    )
                }
            }
            ThetaRule::Joint { .. } => {
                let (joint, _) = self.joint(shared)?;
                let t = joint
                    .frames
                    .iter()
                    .position(|&i| i == index)
                    .ok_or_else(|| DeformError::NotFound {
                        what: "frame",
                        key: frame.to_string(),
                        among: "the joint fit of the cycle",
                    })?;
                (
                    Choice::Joint(joint, t),
                    Vec::new(),
                    Vec::new(),
                    joint.fit.at_range_end,
                )
            }
        };
        let ev_rms = match choice {
            Choice::Theta(theta) => ls.evaluate_sweep(theta, sweep, d, &mut ws)?.rms_landmarks_m,
            Choice::Rigid => ls.evaluate_rigid(sweep, d, &mut ws)?.rms_landmarks_m,
            Choice::Joint(joint, t) => {
                ws.g.clear();
                ws.g.extend_from_slice(&joint.fit.g[t]);
                // Fitted Q_t(x + y_r) against observed x + d (the subset's frame).
                let (y, q) = (&joint.fit.y[t], &joint.motions[t]);
                let seen = sweep.seen();
                let sq: f64 = seen
                    .iter()
                    .enumerate()
                    .map(|(k, &r)| {
                        let x = self.ct_points[shared.landmarks[r]];
                        let fitted =
                            q.apply([x[0] + y[3 * r], x[1] + y[3 * r + 1], x[2] + y[3 * r + 2]]);
                        let observed =
                            Vector3::from(x) + Vector3::new(d[3 * k], d[3 * k + 1], d[3 * k + 2]);
                        (Vector3::from(fitted) - observed).norm().powi(2)
                    })
                    .sum();
                (sq / seen.len() as f64).sqrt()
            }
        };
        let smoothness = self.measure.value(&shared.smoothness, &ws.g, &mut moved)?;
        ls.displacement(&ws.g, &mut u);
        let canal_moving: [f64; 3] =
            std::array::from_fn(|d| self.ear_canal_m[d] + u[3 * self.canal_node + d]);
        // The shape's rigid motion: the frame's (`separate_rigid_motion`), after the
        // joint fit's Q_t of the instant (`JointMotion::Finite`).
        let shape_motion = match choice {
            Choice::Joint(joint, t) => {
                let q = &joint.motions[t];
                Some(RigidTransform {
                    rotation: motion.rotation * q.rotation,
                    translation: motion.rotation * q.translation + motion.translation,
                    scale: 1.0,
                })
            }
            Choice::Theta(_) | Choice::Rigid => separate.then_some(*motion),
        };
        // The fitted shape Q(X + U), written as a displacement from X (untouched when Q
        // is the identity, so the thesis form keeps its exact U).
        if let Some(q) = &shape_motion {
            for (w, x) in u.chunks_exact_mut(3).zip(&mesh.nodes) {
                let fitted = q.apply([x[0] + w[0], x[1] + w[1], x[2] + w[2]]);
                w.copy_from_slice(&std::array::from_fn::<f64, 3, _>(|d| fitted[d] - x[d]));
            }
        }
        let (truth_rms_m, truth_max_m) = match truth {
            Some(t) => {
                let (r, m) = rms_and_max(&u, t);
                (Some(r), Some(m))
            }
            None => (None, None),
        };
        let best = (0..truth_rms.len())
            .min_by(|&a, &b| truth_rms[a].total_cmp(&truth_rms[b]))
            .map(|i| (self.thetas[i], truth_rms[i]));
        let joint_summary = match choice {
            Choice::Joint(j, _) => Some(joint_summary(j)),
            Choice::Theta(_) | Choice::Rigid => None,
        };
        let (rigid, theta) = match choice {
            Choice::Rigid => (true, 0.0),
            Choice::Theta(t) => (false, t),
            Choice::Joint(j, t) if j.fit.rigid_instants[t] => (true, 0.0),
            // The θ of eq. 3.26 whose Θ is 1/α (the weight of Σ⁻¹ against the strain
            // energy; comparable with a swept θ only for S = Σ⁻¹).
            Choice::Joint(j, t) => (false, 1.0 / (j.fit.alphas[t] * sweep.theta_scale())),
        };
        let record = FitRecord {
            frame,
            skipped: None,
            theta,
            rms_landmarks_m: ev_rms,
            smoothness,
            noise_rms_m: subset.noise_rms_m(),
            theta_at_sweep_end: at_sweep_end,
            landmarks_seen: sweep.seen().len(),
            source_m: shape_motion.as_ref().unwrap_or(motion).apply(canal_moving),
            truth_rms_m,
            truth_max_m,
            best_theta: best.map(|b| b.0),
            best_truth_rms_m: best.map(|b| b.1),
            rigid,
            rigid_truth_rms_m,
            joint: joint_summary,
            curve: Some(ThetaCurve {
                thetas: self.thetas.clone(),
                rms_landmarks_m: rms,
                smoothness: smooth,
                normalised,
                fitted,
                threshold: self.params.threshold,
                truth_rms_m: distance.is_some().then_some(truth_rms),
                predictive_risk_m2: risk,
            }),
            build_seconds,
            selection_seconds: t_select.elapsed().as_secs_f64(),
        };
        Ok((record, u))
    }
}

/// What the joint fit of the cycle chose, for every frame's record.
fn joint_summary(j: &JointCycle) -> JointSummary {
    JointSummary {
        alpha: j.fit.alpha,
        beta: j.fit.beta,
        eta: j.fit.eta,
        alpha0: j.fit.alpha0,
        log_evidence: j.fit.log_evidence,
        rigid: j.fit.rigid,
        at_range_end: j.fit.at_range_end,
        instants: j.frames.len(),
        evaluations: j.fit.evaluations,
        seconds: j.seconds,
        alphas: j.fit.alphas.clone(),
        rigid_instants: j.fit.rigid_instants.clone(),
        moving: j.moving.clone(),
    }
}
