//! The fit of one frame (thesis 3.2, 4.1–4.3): landmark space on the landmarks seen in
//! that frame, a log-spaced θ sweep, a smoothness measure above the antitragus, θ by the
//! threshold rule, the fitted shape; with ground truth, the distance of every θ's shape
//! to the true one.
//!
//! Choices written down here (the thesis is silent or vague):
//! * **One landmark-space operator per cycle.** It is built once, on every CT landmark
//!   that some frame of the cycle sees, and each frame's fit uses the subset it sees
//!   (Schur complement, `deform::fit::sweep`): exact, not an approximation, and Θ's `l`
//!   is that frame's count. The operator is built when the first frame needs it, so a
//!   resumed run with every fit done builds nothing; a frame's result does not depend
//!   on which frames share a run or a shard (the landmark set is the whole cycle's).
//! * **Covariance weighting** (eq. 3.51): `S_r = Σ_r⁻¹` with Σ_r the stereo covariance
//!   rotated into the CT frame (`Rᵀ Σ R`, R the CT → camera rotation of the
//!   registration), scaled by one factor so that the mean over landmarks of the
//!   *smallest* eigenvalue of S_r is 1: the least-trusted direction (the viewing axis,
//!   ~10× the lateral standard deviation) is weighted as with S = I and the better-seen
//!   directions more. The relative weights are the error model's. (Normalising the mean
//!   trace instead puts the viewing axis at ~1 % weight, so its match saturates only at
//!   θ ~100× larger and the default sweep 10⁻³…10⁶ no longer reaches saturation.)
//! * **Smoothness above the antitragus**: `"auto"` aligns the marching-cubes surface by
//!   PCA and sweeps a plane down (A.3.1, A.3.3); a number is a CT-frame z height. Where
//!   the sweep fails on the marching-cubes surface, it is repeated on the voxel faces of
//!   the mesh: a wall only 1–2 voxels thick (0.5 mm at 0.3–0.4 mm voxels) touches itself
//!   only at voxel edges and corners, where marching cubes leaves the surface in
//!   fragments (0.3 mm: two pieces already at the start plane; 0.4 mm: the largest
//!   piece, which is aligned, is a fragment), while the voxel faces share the mesh
//!   nodes there and stay one piece.
//!   Energy = `gᵀ(ΦᵀK_srfΦ)g` on the boundary quads above it (eq. 3.30–3.45; the quads
//!   move exactly with U). Curvature = mean maximum principal curvature (A.3.4) of the
//!   marching-cubes vertices above it, embedded in their hex elements (trilinear) and
//!   moved as `p + Bg` at every θ. On a large surface the mean is taken over every k-th
//!   vertex, at most `fit.curvature_max_vertices` (default 50 000; each keeps its full
//!   neighbourhood): the mean of 50 000 per-vertex values estimates the full mean far
//!   below the variation the 25 % rule reads, and the same vertices serve every θ, so
//!   the curve stays smooth (BENCHMARKS.md compares the chosen θ with all vertices).
//! * **Two rules from the stereo error model** beside the thesis's 25 % rule (`"auto"`,
//!   the default; `deform::select` module doc): `fit.theta = "discrepancy"`, the
//!   smallest θ (refined by bisection) whose landmark misfit `Σ‖rᵢ‖²` is at most
//!   `τ·Σ tr Σᵢ`, and `"upre"`, the θ minimising the unbiased estimate
//!   `Σ‖rᵢ‖² + 2 tr(AΣ) − tr Σ` of the landmark prediction error. Σᵢ is the stereo
//!   covariance in the CT frame (`fit.pixel_sigma_px`, not normalised), whatever the
//!   fit's weighting. Neither reads the smoothness measure (still computed and
//!   reported); the record holds `noise_rms_m = √(tr Σ / m)`, the RMS to the landmarks
//!   that the true shape would have, and the curve the risk estimate at every θ.
//! * **The rigid fit as a choice** (issue 15). The noise rules may choose θ → 0, the
//!   rigid fit (`LandmarkSpace::evaluate_rigid`: the S-weighted least-squares rigid
//!   motion of the seen landmarks, no deformation): `discrepancy` when the rigid fit's
//!   misfit already meets the bound (the least deformed fit that does), `upre` when the
//!   rigid fit's estimated risk (with `tr(AΣ)` of the rigid projector) is at most that
//!   of the θ the sweep gave. The record then has `rigid = true` and `theta = 0`, and
//!   `pinna fit` marks the frame `R`. Every record holds `rigid_truth_rms_m` (with
//!   ground truth), the rigid fit's distance to the truth. The 25 % rule is the
//!   thesis's and never chooses it.
//! * **The joint fit** (`fit.theta = "joint"`, `pinna fit --theta joint`;
//!   `deform::fit::joint`): every fitted frame of the cycle at once, in frame order,
//!   weighted by the absolute stereo covariances Σ (pixel σ = `fit.pixel_sigma_px`,
//!   whatever `fit.weighting` says), each frame's strain energy weighted by α, each
//!   step's strain energy by β and squared landmark motion by η, the three chosen by the
//!   evidence (marginal likelihood) of the Gaussian model. Made once, when the first
//!   frame needs it; every frame's record carries the choice (`joint`), and its `theta`
//!   is the θ of eq. 3.26 whose Θ equals 1/α (0 when the evidence chose the rigid end:
//!   `rigid`). A frame skipped for too few landmarks is left out of the chain (its
//!   neighbours become adjacent). The curve, best θ and rigid fit in the record are the
//!   per-frame sweep's, for comparison. By default (`fit.joint_alpha = "instant"`) each
//!   instant has its own α_t, chosen by the evidence with the others (J5); an instant
//!   whose α_t is at the rigid end is fitted rigidly and marked `R`, and its `theta` is
//!   0. By default (`fit.joint_motion = "finite"`) each instant also has a proper rigid
//!   motion Q_t and the joint model is fitted in the moving frames (J4, passes kept by
//!   the evidence); the shape is `Q_t(X + Φg_t)` (after the frame's own motion when
//!   `fit.separate_rigid_motion` is on). `"linearised"` and `"shared"` are the fit of
//!   issue 15's first round (BENCHMARKS.md compares them).
//! * **Registration** (`fit.registration`, `pinna fit --registration`): `kabsch`
//!   (default, thesis 3.1.3) or `weighted` by the inverse stereo covariances of the
//!   reference frame (`deform::registration::kabsch_weighted`). The registration's error
//!   is a rigid motion common to every frame; every frame but the reference carries it
//!   into its distance to the truth (BENCHMARKS.md, issue 15).
//! * **Landmark footprint** (`fit.landmark_footprint`, `pinna fit --landmark-footprint`):
//!   `"element"` (default, thesis eq. 3.17) takes a landmark's model displacement at the
//!   centre of the element carrying its dot's centroid; `"dot"` averages it over the
//!   centres of all the dot's voxels, so the loaded patch keeps the dot's physical size
//!   as the voxels shrink (`deform::landmark_selection` module doc). The footprints'
//!   `HᵀH` couples all nodes of a dot, so `K₀` gets a wider pattern (more fill).
//! * **Optionally, each frame's rigid motion is taken out first**
//!   (`fit.separate_rigid_motion`, `pinna fit --separate-rigid-motion true`; off by
//!   default, as in the thesis). Linear elasticity represents a rotation by ψ only
//!   to first order: the linearised rotation moves a point at distance r off its circle
//!   by r(1 − cos ψ) ≈ rψ²/2 (0.44 mm at r = 20 mm for the phantom's 12° tilt), and the
//!   fit can remove that only by straining the ear. So for each frame the proper rigid
//!   motion Q(x) = R x + t that best maps the CT landmarks onto the frame's (Kabsch, in
//!   the CT frame of the registration) is fitted first; the elastic fit then matches the
//!   residual displacements `Rᵀ(q − t) − x` in the moving frame (covariances `RᵀΣR`),
//!   and the fitted shape is `Q(X + U)`. Smoothness (energy, curvature) is invariant
//!   under Q, the landmark RMS too; the truth is compared in the moving frame, where
//!   the distance is the same (`Rᵀ(x_true − t) − X` against U). The θ → 0 limit is then
//!   the exact rigid fit instead of a linearised one. Measured on the phantom (σ = 1 px,
//!   energy measure, BENCHMARKS.md): the least truth error of the sweep drops by 10 %
//!   at 0.25 mm and 0–4 % at 0.1 mm, the chosen θ's by 3–4 % and < 1 %: the stereo
//!   noise, not the linearised rotation, limits these fits, so the thesis's form stays
//!   the default.

use super::config::{
    Antitragus, Cycle, FitSection, Footprint, JointAlpha, JointMotion, Measure, Registration,
    ThetaRule, ThresholdSpan, Weighting,
};
use super::inputs::{Model, Observations};
use anyhow::{bail, Context, Result};
use deform::elasticity::{assemble_stiffness, Material, SymCsc};
use deform::fit::landmark_space::quadratic_form;
use deform::fit::{
    LandmarkSpace, LandmarkSpaceParams, PhiGram, ReferenceDistance, SweepWeights, Workspace,
};
use deform::landmark_selection::{LandmarkSelection, Weights};
use deform::quality::{CurvatureStencil, Neighbourhood};
use deform::registration::{
    landmark_displacements_weighted, separate_rigid_motion, Displacements, RigidTransform,
};
use deform::select::{discrepancy_theta, log_sweep, min_risk_theta, select_theta, SelectParams};
use deform::smallmat::{add, dist, mul, mul_v, sub, transpose, M3, V3};
use deform::surface::{
    align_principal, boundary_triangles, marching_surface, plane_sweep, AlignParams, Alignment,
    EmbeddedBasis, Embedding, MarchingParams, SweepParams, TriSurface,
};
use serde::{Deserialize, Serialize};
use std::path::Path;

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

/// What the joint fit of the cycle chose (`deform::fit::joint`), the same in every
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

/// The moving-frame passes of the joint fit (`deform::fit::joint::fit_cycle_moving`).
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

enum SmoothnessMeasure {
    Energy {
        k_srf: SymCsc,
    },
    Curvature {
        stencil: CurvatureStencil,
        embedding: Embedding,
        /// The vertices the mean k_max is taken over (`fit.curvature_max_vertices`).
        sample: Vec<usize>,
        undeformed: f64,
    },
}

/// Everything the frames of one cycle share.
pub struct FitContext<'a> {
    model: &'a Model,
    cycle: &'a Cycle,
    fit: &'a FitSection,
    stiffness: SymCsc,
    measure: SmoothnessMeasure,
    displacements: Displacements,
    /// CT landmark positions the displacements refer to (centroids), metres.
    ct_points: Vec<V3>,
    /// Covariances in the CT frame, aligned with `displacements.frames[i].landmarks`.
    covariances_ct: Vec<Vec<M3>>,
    thetas: Vec<f64>,
    canal_node: usize,
    /// Landmarks observed per frame (also for frames too sparse to fit).
    observed: Vec<usize>,
    /// The cycle's landmark space, built when the first frame needs it.
    shared: std::sync::OnceLock<SharedSpace>,
    /// The joint fit of the cycle (`fit.theta = "joint"`), made when the first frame
    /// needs it.
    joint: std::sync::OnceLock<JointCycle>,
}

/// The joint fit of every fitted frame of the cycle.
struct JointCycle {
    /// Index into `displacements.frames` of each instant of the fit (time order).
    frames: Vec<usize>,
    fit: deform::fit::joint::JointFit,
    /// Q_t of each instant (identity for `fit.joint_motion = "linearised"`): the shape
    /// is Q_t(X + Φg_t), in the frame of the frame's subset.
    motions: Vec<RigidTransform>,
    moving: Option<MovingSummary>,
    seconds: f64,
}

/// The landmark-space operator of a cycle and what every frame's fit reads from it.
struct SharedSpace {
    /// CT landmark index of each landmark of the space (increasing).
    landmarks: Vec<usize>,
    space: LandmarkSpace,
    /// ΦᵀK_srfΦ (energy measure).
    projected: Option<Vec<f64>>,
    /// ΦᵀΦ (with ground truth).
    gram: Option<PhiGram>,
    /// The curvature surface's vertices as `p + Bg` (curvature measure).
    embedded: Option<EmbeddedBasis>,
    seconds: f64,
}

/// One frame's fit, prepared: its weights on the seen landmarks, their displacements
/// (in the shared space's order), the frame's rigid motion, and the noise model.
struct FrameSubset {
    sweep: SweepWeights,
    d: Vec<f64>,
    motion: RigidTransform,
    /// `p_k` of `SweepWeights::influence_trace` for those covariances, and tr Σ (m²).
    noise_projections: Vec<f64>,
    trace_covariance: f64,
    /// Σ of each seen landmark in the fit's frame (m²).
    covariances: Vec<M3>,
}

impl FrameSubset {
    /// The misfit `Σ‖rᵢ‖²` (m²) of an evaluation with this RMS.
    fn misfit(&self, rms_landmarks_m: f64) -> f64 {
        self.sweep.seen().len() as f64 * rms_landmarks_m.powi(2)
    }

    /// The unbiased estimate of the landmark prediction error `E‖y_s(θ) − H_sU_true‖²`
    /// (m²): `‖r‖² + 2 tr(A(θ)Σ) − tr Σ`, from the RMS of the last evaluation at θ.
    fn predictive_risk(&self, theta: f64, rms_landmarks_m: f64) -> f64 {
        self.misfit(rms_landmarks_m)
            + 2.0 * self.sweep.influence_trace(theta, &self.noise_projections)
            - self.trace_covariance
    }

    /// The same estimate for the rigid fit (θ → 0).
    fn predictive_risk_rigid(&self, rms_landmarks_m: f64) -> f64 {
        self.misfit(rms_landmarks_m)
            + 2.0 * self.sweep.influence_trace_rigid(&self.noise_projections)
            - self.trace_covariance
    }
}

/// The fit a rule chose for one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Choice {
    /// The sweep's fit at this θ.
    Theta(f64),
    /// The rigid fit (θ → 0).
    Rigid,
    /// Instant `t` of the joint fit of the cycle.
    Joint(usize),
}

/// The part of the ear above the antitragus, as a predicate on CT-frame points.
fn above_antitragus(model: &Model, rule: Antitragus) -> Result<Box<dyn Fn(V3) -> bool + Sync>> {
    match rule {
        Antitragus::HeightMm(h) => {
            let z = h * 1e-3;
            Ok(Box::new(move |p: V3| p[2] > z))
        }
        Antitragus::Auto => {
            // Thesis A.3.3 on the marching-cubes surface; where that fails, on the voxel
            // faces of the mesh (module doc).
            let sweep_on = |s: &TriSurface| -> deform::Result<(Alignment, f64)> {
                let al = align_principal(&s.vertices, &AlignParams::default())?;
                let aligned = TriSurface {
                    vertices: s.vertices.iter().map(|p| al.apply(*p)).collect(),
                    triangles: s.triangles.clone(),
                };
                let sweep = plane_sweep(&aligned, &SweepParams::default())?;
                Ok((al, sweep.z_cut_m))
            };
            let marching = marching_surface(&model.volume, &MarchingParams::default())?;
            let (al, z_cut) = match sweep_on(&marching) {
                Ok(found) => found,
                Err(on_marching) => {
                    let faces = boundary_triangles(&model.mesh, |_| true).surface;
                    sweep_on(&faces).map_err(|on_faces| {
                        anyhow::anyhow!(
                            "fit.antitragus_top_mm = \"auto\": the plane sweep found no antitragus \
                             (on the marching-cubes surface: {on_marching}; on the voxel faces: \
                             {on_faces}); give its height in mm (fit.antitragus_top_mm in the \
                             config, `pinna fit --antitragus-top-mm`)"
                        )
                    })?
                }
            };
            Ok(Box::new(move |p: V3| al.apply(p)[2] > z_cut))
        }
    }
}

impl<'a> FitContext<'a> {
    /// Stiffness, smoothness operator and the registered displacements of every frame.
    pub fn new(
        model: &'a Model,
        cycle: &'a Cycle,
        fit: &'a FitSection,
        observations: &Observations,
        correspondence: &std::collections::HashMap<String, usize>,
    ) -> Result<Self> {
        let mesh = &model.mesh;
        let stiffness = assemble_stiffness(
            mesh,
            Material {
                poisson_ratio: fit.poisson_ratio,
                ..Material::default()
            },
        )?;
        let above = above_antitragus(model, fit.antitragus_top_mm)?;
        let measure = match fit.measure {
            Measure::Energy => {
                let quads = boundary_triangles(mesh, |q| q.iter().all(|&n| above(mesh.nodes[n])));
                if quads.surface.triangles.is_empty() {
                    bail!("fit.antitragus_top_mm: no surface of the ear lies above the antitragus; lower it");
                }
                let k_srf = deform::quality::surface_stiffness_of(&quads, mesh.node_count())?
                    .to_sym_csc()?;
                SmoothnessMeasure::Energy { k_srf }
            }
            Measure::Curvature => {
                let s = marching_surface(&model.volume, &MarchingParams::default())?;
                let (top, _) = s.subset(|t| s.triangles[t].iter().all(|&v| above(s.vertices[v])));
                if top.triangles.is_empty() {
                    bail!("fit.antitragus_top_mm: no surface of the ear lies above the antitragus; lower it");
                }
                let stencil = CurvatureStencil::new(&top, Neighbourhood::default())?;
                let embedding = Embedding::new(&top.vertices, &model.volume, mesh)?;
                let n = top.vertices.len();
                let stride = match fit.curvature_max_vertices {
                    0 => 1,
                    m => n.div_ceil(m).max(1),
                };
                let sample: Vec<usize> = (0..n).step_by(stride).collect();
                let undeformed = stencil.mean_k_max_at(&top.vertices, &sample)?;
                SmoothnessMeasure::Curvature {
                    stencil,
                    embedding,
                    sample,
                    undeformed,
                }
            }
        };
        let ct_points: Vec<V3> = model.landmarks.iter().map(|l| l.centroid_m).collect();
        let reference_weights = match fit.registration {
            Registration::Kabsch => None,
            Registration::Weighted => {
                let r = observations
                    .frames
                    .iter()
                    .position(|f| f.frame == fit.reference_frame)
                    .with_context(|| {
                        format!(
                            "fit.reference_frame {} is not among the observed frames",
                            fit.reference_frame
                        )
                    })?;
                Some(
                    observations.covariances[r]
                        .iter()
                        .map(deform::landmark_selection::inverse3)
                        .collect::<Vec<M3>>(),
                )
            }
        };
        let displacements = landmark_displacements_weighted(
            &ct_points,
            &observations.frames,
            correspondence,
            fit.reference_frame,
            reference_weights.as_deref(),
        )
        .with_context(|| {
            format!(
                "{} with {}",
                cycle.observations.display(),
                cycle.correspondence.display()
            )
        })?;
        let r = displacements.transform.rotation;
        let covariances_ct = observations
            .covariances
            .iter()
            .map(|covs| covs.iter().map(|c| rotate_to_ct(&r, c)).collect())
            .collect();
        let thetas = log_sweep(fit.theta_range[0], fit.theta_range[1], fit.theta_count)?;
        let canal = cycle.ear_canal_m;
        let canal_node = (0..mesh.node_count())
            .min_by(|&a, &b| dist(mesh.nodes[a], canal).total_cmp(&dist(mesh.nodes[b], canal)))
            .context("the mesh has no nodes")?;
        Ok(Self {
            model,
            cycle,
            fit,
            stiffness,
            measure,
            displacements,
            ct_points,
            covariances_ct,
            thetas,
            canal_node,
            observed: observations.frames.iter().map(|f| f.points.len()).collect(),
            shared: std::sync::OnceLock::new(),
            joint: std::sync::OnceLock::new(),
        })
    }

    /// Builds the cycle's landmark space on every landmark some fitted frame sees.
    fn build_shared(&self) -> Result<SharedSpace> {
        let t = std::time::Instant::now();
        let mut landmarks: Vec<usize> = self
            .displacements
            .frames
            .iter()
            .filter(|f| f.skipped.is_none())
            .flat_map(|f| f.landmarks.iter().copied())
            .collect();
        landmarks.sort_unstable();
        landmarks.dedup();
        let mesh = &self.model.mesh;
        let selection = match self.fit.landmark_footprint {
            Footprint::Element => {
                let elements: Vec<usize> = landmarks
                    .iter()
                    .map(|&r| self.model.landmarks[r].element)
                    .collect();
                LandmarkSelection::from_elements(mesh, &elements)?
            }
            Footprint::Dot => {
                let sets: Vec<Vec<usize>> = landmarks
                    .iter()
                    .map(|&r| self.model.landmarks[r].dot_elements.clone())
                    .collect();
                LandmarkSelection::from_element_sets(mesh, &sets)?
            }
        };
        let space = LandmarkSpace::build(
            mesh,
            &self.stiffness,
            &selection,
            LandmarkSpaceParams::default(),
        )
        .context("landmark-space operator of the cycle")?;
        let projected = match &self.measure {
            SmoothnessMeasure::Energy { k_srf } => Some(space.project(k_srf)?),
            SmoothnessMeasure::Curvature { .. } => None,
        };
        let gram = self.cycle.truth.is_some().then(|| PhiGram::new(&space));
        let embedded = match &self.measure {
            SmoothnessMeasure::Curvature { embedding, .. } => {
                Some(embedding.basis(mesh, space.phi().as_ref())?)
            }
            SmoothnessMeasure::Energy { .. } => None,
        };
        Ok(SharedSpace {
            landmarks,
            space,
            projected,
            gram,
            embedded,
            seconds: t.elapsed().as_secs_f64(),
        })
    }

    /// The shared space, building it on first use; the build's seconds when this call
    /// built it, else 0.
    fn shared(&self) -> Result<(&SharedSpace, f64)> {
        if let Some(s) = self.shared.get() {
            return Ok((s, 0.0));
        }
        let built = self.build_shared()?;
        let seconds = built.seconds;
        // Fits run one at a time, so nobody else can have set it meanwhile.
        Ok((self.shared.get_or_init(|| built), seconds))
    }

    /// The joint fit of the cycle, made on first use; its seconds when this call made
    /// it, else 0.
    fn joint(&self, shared: &SharedSpace) -> Result<(&JointCycle, f64)> {
        if let Some(j) = self.joint.get() {
            return Ok((j, 0.0));
        }
        let t0 = std::time::Instant::now();
        let mut frames = Vec::new();
        let mut input = Vec::new();
        for (index, fd) in self.displacements.frames.iter().enumerate() {
            if fd.skipped.is_some() {
                continue;
            }
            let subset = self
                .frame_subset(shared, index)
                .with_context(|| format!("frame {}: its landmarks", fd.frame))?;
            input.push(deform::fit::joint::JointFrame {
                seen: subset.sweep.seen().to_vec(),
                d: subset.d,
                covariances: subset.covariances,
            });
            frames.push(index);
        }
        let params = deform::fit::joint::JointParams {
            per_instant_alpha: self.fit.joint_alpha == JointAlpha::Instant,
            ..deform::fit::joint::JointParams::default()
        };
        let context = "the joint fit of the cycle (fit.theta = \"joint\")";
        let (fit, motions, moving) = match self.fit.joint_motion {
            JointMotion::Linearised => {
                let fit = deform::fit::joint::fit_cycle(
                    shared.space.landmark_stiffness(),
                    shared.space.c(),
                    &input,
                    &params,
                )
                .context(context)?;
                let motions = vec![RigidTransform::identity(); frames.len()];
                (fit, motions, None)
            }
            JointMotion::Finite => {
                let points: Vec<V3> = shared
                    .landmarks
                    .iter()
                    .map(|&r| self.ct_points[r])
                    .collect();
                let mv = deform::fit::joint::fit_cycle_moving(
                    shared.space.landmark_stiffness(),
                    shared.space.c(),
                    &points,
                    &input,
                    &deform::fit::joint::MovingParams {
                        joint: params,
                        ..deform::fit::joint::MovingParams::default()
                    },
                )
                .context(context)?;
                let summary = MovingSummary {
                    log_evidence_linearised: mv.log_evidence_linearised,
                    kept_pass: mv.kept_pass,
                    passes: mv.passes,
                    converged: mv.converged,
                };
                (mv.fit, mv.motions, Some(summary))
            }
        };
        let seconds = t0.elapsed().as_secs_f64();
        // Fits run one at a time, so nobody else can have set it meanwhile.
        let j = self.joint.get_or_init(|| JointCycle {
            frames,
            fit,
            motions,
            moving,
            seconds,
        });
        Ok((j, seconds))
    }

    /// This frame's landmarks as positions in the shared space (increasing), prepared
    /// with its weights, its displacements in that order, and the frame's rigid motion
    /// (identity unless `fit.separate_rigid_motion`; then the displacements are the
    /// residuals in the moving frame, module doc).
    fn frame_subset(&self, shared: &SharedSpace, index: usize) -> Result<FrameSubset> {
        let fd = &self.displacements.frames[index];
        let mut rows: Vec<(usize, usize)> = fd
            .landmarks
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let pos = shared
                    .landmarks
                    .binary_search(r)
                    .expect("the shared space holds every seen landmark");
                (pos, i)
            })
            .collect();
        rows.sort_unstable();
        let seen: Vec<usize> = rows.iter().map(|&(pos, _)| pos).collect();
        let mut d: Vec<f64> = rows
            .iter()
            .flat_map(|&(_, i)| fd.d[3 * i..3 * i + 3].to_vec())
            .collect();
        let motion = if self.fit.separate_rigid_motion {
            let ct: Vec<V3> = rows
                .iter()
                .map(|&(_, i)| self.ct_points[fd.landmarks[i]])
                .collect();
            separate_rigid_motion(&ct, &mut d).context("the frame's rigid motion (Kabsch)")?
        } else {
            RigidTransform::identity()
        };
        let covariances: Vec<M3> = rows
            .iter()
            .map(|&(_, i)| rotate_to_ct(&motion.rotation, &self.covariances_ct[index][i]))
            .collect();
        let weights = match self.fit.weighting {
            Weighting::Identity => Weights::Identity,
            Weighting::Covariance => normalised_inverse_covariances(&covariances)?,
        };
        let sweep = shared.space.prepare_subset(&seen, &weights)?;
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

    /// Smoothness of the fit `U = Φg`: the energy `gᵀ(ΦᵀK_srfΦ)g`, or the mean k_max
    /// of the embedded surface moved to `p + Bg` (U itself is not formed).
    fn smoothness(&self, shared: &SharedSpace, g: &[f64], moved: &mut Vec<V3>) -> Result<f64> {
        match &self.measure {
            SmoothnessMeasure::Energy { .. } => Ok(quadratic_form(
                shared.projected.as_deref().expect("projected"),
                g,
            )),
            SmoothnessMeasure::Curvature {
                stencil, sample, ..
            } => {
                let basis = shared.embedded.as_ref().expect("embedded basis");
                moved.resize(basis.len(), [0.0; 3]);
                basis.positions_into(g, moved);
                Ok(stencil.mean_k_max_at(moved, sample)?)
            }
        }
    }

    /// [`Self::smoothness`] for `count` coefficient vectors (column t is
    /// `coefficients[t·m .. (t + 1)·m]`). The curvature measure moves the embedded
    /// surface for a block of θ values at once ([`deform::surface::EmbeddedBasis::positions_many`]),
    /// reading the 3v × m basis once per block instead of once per θ: at 0.1 mm that
    /// pass was half of the curvature sweep's time.
    fn smoothness_sweep(
        &self,
        shared: &SharedSpace,
        coefficients: &[f64],
        count: usize,
    ) -> Result<Vec<f64>> {
        // Coefficients per θ (at least 1, so that the chunk sizes below are valid).
        let m = (coefficients.len() / count.max(1)).max(1);
        match &self.measure {
            SmoothnessMeasure::Energy { .. } => coefficients
                .chunks_exact(m)
                .map(|g| self.smoothness(shared, g, &mut Vec::new()))
                .collect(),
            SmoothnessMeasure::Curvature {
                stencil, sample, ..
            } => {
                let basis = shared.embedded.as_ref().expect("embedded basis");
                // 16 θ per pass: 16 position sets of the surface (75 MB at 0.1 mm).
                const THETAS_PER_PASS: usize = 16;
                let mut moved = Vec::new();
                let mut out = Vec::with_capacity(count);
                for block in coefficients.chunks(THETAS_PER_PASS * m) {
                    let positions = basis.positions_many(block, block.len() / m)?;
                    for t in 0..positions.count() {
                        positions.positions_into(t, &mut moved);
                        out.push(stencil.mean_k_max_at(&moved, sample)?);
                    }
                }
                Ok(out)
            }
        }
    }

    /// Fits frame `frame`; returns the record and the displacement U (3n, metres;
    /// empty for a skipped frame).
    pub fn fit_frame(&self, frame: usize) -> Result<(FitRecord, Vec<f64>)> {
        let (index, fd) = self
            .displacements
            .frames
            .iter()
            .enumerate()
            .find(|(_, f)| f.frame == frame)
            .with_context(|| format!("frame {frame} is not among the observations"))?;
        if let Some(why) = &fd.skipped {
            let record = FitRecord {
                frame,
                skipped: Some(why.clone()),
                theta: f64::NAN,
                rms_landmarks_m: f64::NAN,
                smoothness: f64::NAN,
                noise_rms_m: f64::NAN,
                theta_at_sweep_end: false,
                landmarks_seen: self.observed[index],
                source_m: self.cycle.ear_canal_m,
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
            };
            return Ok((record, Vec::new()));
        }
        let mesh = &self.model.mesh;
        let (shared, build_seconds) = self.shared()?;
        let t_select = std::time::Instant::now();
        let ls = &shared.space;
        let subset = self
            .frame_subset(shared, index)
            .with_context(|| format!("frame {frame}: its landmarks"))?;
        let (sweep, d, motion) = (&subset.sweep, &subset.d, &subset.motion);
        let truth = match &self.cycle.truth {
            Some(path) => Some(self.truth_displacement(path, frame)?),
            None => None,
        };
        // The truth as a displacement in the frame's moving frame: Rᵀ(x_true − t) − X,
        // at the same distance from X + U as x_true from Q(X + U).
        let separate = self.fit.separate_rigid_motion;
        let truth_moving = truth.as_ref().filter(|_| separate).map(|t| {
            let rt = transpose(&motion.rotation);
            let mut out = vec![0.0; t.len()];
            for ((o, u), x) in out
                .chunks_exact_mut(3)
                .zip(t.chunks_exact(3))
                .zip(&mesh.nodes)
            {
                let true_position = add(*x, [u[0], u[1], u[2]]);
                o.copy_from_slice(&sub(mul_v(&rt, sub(true_position, motion.translation)), *x));
            }
            out
        });
        let distance = truth_moving
            .as_ref()
            .or(truth.as_ref())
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
        let smooth = self.smoothness_sweep(shared, &coefficients, self.thetas.len())?;
        let undeformed = match &self.measure {
            SmoothnessMeasure::Energy { .. } => 0.0,
            SmoothnessMeasure::Curvature { undeformed, .. } => *undeformed,
        };
        // The rigid fit (θ → 0): what a rule may fall back to, and the benchmark's
        // "no deformation" reference.
        let ev_rigid = ls.evaluate_rigid(sweep, d, &mut ws)?;
        let rigid_truth_rms_m = distance.as_ref().map(|dd| dd.rms(&ws.g));
        // The rule's θ, its curves for the figure, and whether a noise rule stopped at
        // an end of the sweep (then the sweep's range, not the data, set θ). A noise
        // rule takes the rigid fit when it meets the rule's criterion at least as well
        // as the θ the sweep gave (module doc).
        let (choice, normalised, fitted, at_sweep_end) = match self.fit.theta {
            ThetaRule::Fixed(t) => (Choice::Theta(t), Vec::new(), Vec::new(), false),
            ThetaRule::Auto => {
                let params = SelectParams {
                    threshold: self.fit.threshold,
                    span: match self.fit.threshold_span {
                        ThresholdSpan::Saturation => deform::select::Span::Saturation,
                        ThresholdSpan::Maximum => deform::select::Span::MaximumObserved,
                    },
                    ..SelectParams::default()
                };
                let s = select_theta(&self.thetas, &smooth, undeformed, &params)
                    .with_context(|| {
                        format!("frame {frame}: θ selection (the sweep is set by fit.theta_range, `pinna fit --theta-range`)")
                    })?;
                (Choice::Theta(s.theta), s.normalised, s.fitted, false)
            }
            ThetaRule::Discrepancy => {
                let bound = self.fit.discrepancy_tau * subset.trace_covariance;
                if subset.misfit(ev_rigid.rms_landmarks_m) <= bound {
                    (Choice::Rigid, Vec::new(), Vec::new(), false)
                } else {
                    let misfit: Vec<f64> = rms.iter().map(|&r| subset.misfit(r)).collect();
                    let c = discrepancy_theta(&self.thetas, &misfit, bound, |t| {
                        Ok(subset.misfit(ls.evaluate_sweep(t, sweep, d, &mut ws)?.rms_landmarks_m))
                    })
                    .with_context(|| {
                        format!("frame {frame}: θ by the discrepancy rule (fit.discrepancy_tau, `pinna fit --discrepancy-tau`)")
                    })?;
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
                .with_context(|| format!("frame {frame}: θ by the predictive-risk rule"))?;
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
            ThetaRule::Joint => {
                let (joint, _) = self.joint(shared)?;
                let t = joint
                    .frames
                    .iter()
                    .position(|&i| i == index)
                    .context("the joint fit holds every fitted frame")?;
                (
                    Choice::Joint(t),
                    Vec::new(),
                    Vec::new(),
                    joint.fit.at_range_end,
                )
            }
        };
        let ev_rms = match choice {
            Choice::Theta(theta) => ls.evaluate_sweep(theta, sweep, d, &mut ws)?.rms_landmarks_m,
            Choice::Rigid => ls.evaluate_rigid(sweep, d, &mut ws)?.rms_landmarks_m,
            Choice::Joint(t) => {
                let (joint, _) = self.joint(shared)?;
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
                        let fitted = q.apply(add(x, [y[3 * r], y[3 * r + 1], y[3 * r + 2]]));
                        let observed = add(x, [d[3 * k], d[3 * k + 1], d[3 * k + 2]]);
                        dist(fitted, observed).powi(2)
                    })
                    .sum();
                (sq / seen.len() as f64).sqrt()
            }
        };
        let smoothness = self.smoothness(shared, &ws.g, &mut moved)?;
        ls.displacement(&ws.g, &mut u);
        let canal_moving = add(
            self.cycle.ear_canal_m,
            [0, 1, 2].map(|d| u[3 * self.canal_node + d]),
        );
        // The shape's rigid motion: the frame's (`fit.separate_rigid_motion`), after the
        // joint fit's Q_t of the instant (`fit.joint_motion = "finite"`).
        let shape_motion = match choice {
            Choice::Joint(t) => {
                let (joint, _) = self.joint(shared)?;
                let q = &joint.motions[t];
                Some(RigidTransform {
                    rotation: mul(&motion.rotation, &q.rotation),
                    translation: add(mul_v(&motion.rotation, q.translation), motion.translation),
                    scale: 1.0,
                })
            }
            Choice::Theta(_) | Choice::Rigid => separate.then_some(*motion),
        };
        // The fitted shape Q(X + U), written as a displacement from X (untouched when Q
        // is the identity, so the thesis form keeps its exact U).
        if let Some(q) = &shape_motion {
            for (w, x) in u.chunks_exact_mut(3).zip(&mesh.nodes) {
                let fitted = q.apply(add(*x, [w[0], w[1], w[2]]));
                w.copy_from_slice(&sub(fitted, *x));
            }
        }
        let (truth_rms_m, truth_max_m) = match &truth {
            Some(t) => {
                let (r, m) = rms_and_max(&u, t);
                (Some(r), Some(m))
            }
            None => (None, None),
        };
        let best = (!truth_rms.is_empty()).then(|| {
            let i = (0..truth_rms.len())
                .min_by(|&a, &b| truth_rms[a].total_cmp(&truth_rms[b]))
                .expect("non-empty");
            (self.thetas[i], truth_rms[i])
        });
        let joint_summary = match choice {
            Choice::Joint(_) => {
                let (j, _) = self.joint(shared)?;
                Some(JointSummary {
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
                })
            }
            Choice::Theta(_) | Choice::Rigid => None,
        };
        let rigid = match (choice, &joint_summary) {
            (Choice::Rigid, _) => true,
            (Choice::Joint(t), Some(j)) => j.rigid_instants[t],
            _ => false,
        };
        let theta = match (choice, &joint_summary) {
            (_, _) if rigid => 0.0,
            (Choice::Theta(t), _) => t,
            (Choice::Rigid, _) => 0.0,
            // The θ of eq. 3.26 whose Θ is 1/α (the weight of Σ⁻¹ against the strain
            // energy; comparable with a swept θ only for S = Σ⁻¹).
            (Choice::Joint(t), Some(j)) => 1.0 / (j.alphas[t] * sweep.theta_scale()),
            (Choice::Joint(_), None) => unreachable!("a joint choice has its summary"),
        };
        let record = FitRecord {
            frame,
            skipped: None,
            theta,
            rms_landmarks_m: ev_rms,
            smoothness,
            noise_rms_m: (subset.trace_covariance / sweep.seen().len() as f64).sqrt(),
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
                threshold: self.fit.threshold,
                truth_rms_m: distance.is_some().then_some(truth_rms),
                predictive_risk_m2: risk,
            }),
            build_seconds,
            selection_seconds: t_select.elapsed().as_secs_f64(),
        };
        Ok((record, u))
    }

    fn truth_displacement(&self, path: &Path, frame: usize) -> Result<Vec<f64>> {
        let mesh = &self.model.mesh;
        let nodes = validation::phantom::output::read_truth_nodes(path, frame)?;
        if nodes.len() != mesh.node_count() {
            bail!(
                "{}: /nodes_m has {} nodes per instant, the mesh of {} has {}",
                path.display(),
                nodes.len(),
                self.cycle.ct.display(),
                mesh.node_count()
            );
        }
        Ok(nodes
            .iter()
            .zip(&mesh.nodes)
            .flat_map(|(t, x)| [t[0] - x[0], t[1] - x[1], t[2] - x[2]])
            .collect())
    }
}

/// `Rᵀ Σ R`: a camera-frame covariance in the CT frame (x_ct = Rᵀ(x_cam − t)).
fn rotate_to_ct(r: &M3, cov: &M3) -> M3 {
    mul(&transpose(r), &mul(cov, r))
}

/// `S_r = s·Σ_r⁻¹` with s such that the mean smallest eigenvalue of S_r is 1 (module doc).
fn normalised_inverse_covariances(cov: &[M3]) -> Result<Weights> {
    let Weights::Blocks(mut blocks) = Weights::from_covariances(cov)? else {
        unreachable!("from_covariances gives blocks")
    };
    let mean_smallest: f64 = blocks
        .iter()
        .map(|b| deform::smallmat::sym_eigen3(b).0[0])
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

/// RMS and maximum over nodes of |u − t| (both 3n).
pub fn rms_and_max(u: &[f64], t: &[f64]) -> (f64, f64) {
    let (mut sq, mut mx) = (0.0f64, 0.0f64);
    for (a, b) in u.chunks(3).zip(t.chunks(3)) {
        let d2: f64 = (0..3).map(|k| (a[k] - b[k]).powi(2)).sum();
        sq += d2;
        mx = mx.max(d2.sqrt());
    }
    ((sq / (u.len() / 3).max(1) as f64).sqrt(), mx)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_skipped_record_round_trips_through_json() {
        let r = FitRecord {
            frame: 3,
            skipped: Some("2 usable landmarks".into()),
            theta: f64::NAN,
            rms_landmarks_m: f64::NAN,
            smoothness: f64::NAN,
            noise_rms_m: f64::NAN,
            theta_at_sweep_end: false,
            landmarks_seen: 2,
            source_m: [0.0; 3],
            truth_rms_m: None,
            truth_max_m: None,
            best_theta: None,
            best_truth_rms_m: None,
            rigid: false,
            rigid_truth_rms_m: None,
            joint: None,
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
        };
        let back: FitRecord = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert!(back.theta.is_nan() && back.smoothness.is_nan());
        let c = back.curve.unwrap();
        assert!(c.rms_landmarks_m[0].is_nan() && c.rms_landmarks_m[1] == 1.0);
        assert_eq!(back.skipped, r.skipped);
    }

    #[test]
    fn covariance_rotates_like_a_tensor_and_the_least_trusted_direction_has_unit_weight() {
        // Rotation by 90° about z: camera x = CT y. A covariance long along camera z
        // stays along z; one long along camera x becomes long along CT y.
        let r = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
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
