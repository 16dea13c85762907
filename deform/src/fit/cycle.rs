//! What the frame fits of one cycle share ([`CycleFit`]): the stiffness, the smoothness
//! measure, the registered landmark displacements of every frame, one landmark-space
//! operator on every landmark that some frame sees, and — for the joint rule — the
//! joint fit of the cycle. The modelling decisions are in the [`super::frame`] module
//! doc; the frame fit itself is [`CycleFit::fit_frame`].

use super::frame::{JointMotion, ThetaRule};
use super::noise::{rotate_to_ct, FrameSubset, Weighting};
use super::record::MovingSummary;
use super::smoothness::{SmoothnessMeasure, SpaceSmoothness};
use super::{FitStep, LandmarkSpace, LandmarkSpaceParams, PhiGram, StepContext};
use crate::elasticity::{assemble_stiffness, Material, SymCsc};
use crate::fit::joint::{
    fit_cycle, fit_cycle_moving, JointFit, JointFrame, JointParams, MovingParams,
};
use crate::landmark_selection::{inverse3, LandmarkSelection};
use crate::landmarks::CtLandmark;
use crate::mesh::HexMesh;
use crate::registration::{
    landmark_displacements_weighted, Displacements, FrameObservation, RigidTransform,
};
use crate::theta_selection::log_sweep;
use crate::{DeformError, Result};
use nalgebra::Vector3;
use std::collections::HashMap;
use std::sync::OnceLock;

/// How the CT landmarks are registered to the reference frame (thesis 3.1.3).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Registration {
    /// Kabsch (thesis 3.1.3).
    Kabsch,
    /// Weighted by the inverse stereo covariances of the reference frame
    /// ([`crate::registration::kabsch_weighted`]).
    Weighted,
}

/// A landmark's model displacement (`crate::landmark_selection` module doc).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Footprint {
    /// At the centre of the element carrying the dot's centroid (thesis eq. 3.17).
    Element,
    /// The mean over the centres of all the dot's voxels.
    Dot,
}

/// The landmark displacements of every frame of a cycle, in the CT frame.
pub struct RegisteredCycle {
    /// Per frame (input order), the displacements of the landmarks it sees.
    pub displacements: Displacements,
    /// Covariances in the CT frame, aligned with `displacements.frames[i].landmarks`.
    pub covariances_ct: Vec<Vec<[[f64; 3]; 3]>>,
    /// Landmarks observed per frame (also for frames too sparse to fit).
    pub observed: Vec<usize>,
}

/// Registers the CT landmarks to the reference frame and gives every frame's landmark
/// displacements and CT-frame covariances (thesis 3.1.3, A.1; [`rotate_to_ct`]).
/// `covariances[i]` are the camera-frame covariances of `frames[i].points`.
pub fn register_cycle(
    landmarks: &[CtLandmark],
    frames: &[FrameObservation],
    covariances: &[Vec<[[f64; 3]; 3]>],
    correspondence: &HashMap<String, usize>,
    reference_frame: usize,
    registration: Registration,
) -> Result<RegisteredCycle> {
    let ct_points: Vec<[f64; 3]> = landmarks.iter().map(|l| l.centroid_m).collect();
    let reference_weights = match registration {
        Registration::Kabsch => None,
        Registration::Weighted => {
            let r = FrameObservation::position_in(frames, reference_frame)?;
            Some(
                covariances[r]
                    .iter()
                    .map(inverse3)
                    .collect::<Vec<[[f64; 3]; 3]>>(),
            )
        }
    };
    let displacements = landmark_displacements_weighted(
        &ct_points,
        frames,
        correspondence,
        reference_frame,
        reference_weights.as_deref(),
    )?;
    let r = displacements.transform.rotation;
    let covariances_ct = covariances
        .iter()
        .map(|covs| covs.iter().map(|c| rotate_to_ct(&r, c)).collect())
        .collect();
    Ok(RegisteredCycle {
        displacements,
        covariances_ct,
        observed: frames.iter().map(|f| f.points.len()).collect(),
    })
}

/// The settings of a cycle's frame fits.
#[derive(Clone, Debug, PartialEq)]
pub struct CycleFitParams {
    /// The rule that chooses each frame's fit.
    pub rule: ThetaRule,
    /// The 25 % rule's level (thesis: 0.25), recorded with every curve.
    pub threshold: f64,
    /// The θ sweep: `theta_count` log-spaced values over `theta_range`.
    pub theta_range: [f64; 2],
    pub theta_count: usize,
    pub weighting: Weighting,
    /// Poisson ratio ν of the elastic model (E = 1: θ is scaled by trace K).
    pub poisson_ratio: f64,
    pub footprint: Footprint,
    /// Take each frame's rigid motion out first ([`super::frame`] module doc).
    pub separate_rigid_motion: bool,
    /// Ground truth will be given: build ΦᵀΦ for the distance at every θ.
    pub with_truth: bool,
}

/// Everything the frames of one cycle share.
pub struct CycleFit<'a> {
    pub(super) mesh: &'a HexMesh,
    landmarks: &'a [CtLandmark],
    pub(super) params: CycleFitParams,
    stiffness: SymCsc,
    pub(super) measure: SmoothnessMeasure,
    pub(super) displacements: Displacements,
    /// CT landmark positions the displacements refer to (centroids), metres.
    pub(super) ct_points: Vec<[f64; 3]>,
    covariances_ct: Vec<Vec<[[f64; 3]; 3]>>,
    pub(super) thetas: Vec<f64>,
    /// The ear-canal point (the acoustic source) and its nearest mesh node.
    pub(super) ear_canal_m: [f64; 3],
    pub(super) canal_node: usize,
    pub(super) observed: Vec<usize>,
    /// The cycle's landmark space, built when the first frame needs it.
    shared: OnceLock<SharedSpace>,
    /// The joint fit of the cycle, made when the first frame needs it.
    joint: OnceLock<JointCycle>,
}

/// The joint fit of every fitted frame of the cycle.
pub(super) struct JointCycle {
    /// Index into `displacements.frames` of each instant of the fit (time order).
    pub frames: Vec<usize>,
    pub fit: JointFit,
    /// Q_t of each instant (identity for [`JointMotion::Linearised`]): the shape is
    /// Q_t(X + Φg_t), in the frame of the frame's subset.
    pub motions: Vec<RigidTransform>,
    pub moving: Option<MovingSummary>,
    pub seconds: f64,
}

/// The landmark-space operator of a cycle and what every frame's fit reads from it.
pub(super) struct SharedSpace {
    /// CT landmark index of each landmark of the space (increasing).
    pub landmarks: Vec<usize>,
    pub space: LandmarkSpace,
    /// The smoothness measure on this space.
    pub smoothness: SpaceSmoothness,
    /// ΦᵀΦ (with ground truth).
    pub gram: Option<PhiGram>,
    pub seconds: f64,
}

impl<'a> CycleFit<'a> {
    /// Stiffness, θ sweep and the nearest node to the ear canal; the landmark space is
    /// built when the first frame is fitted.
    pub fn new(
        mesh: &'a HexMesh,
        landmarks: &'a [CtLandmark],
        measure: SmoothnessMeasure,
        registered: RegisteredCycle,
        ear_canal_m: [f64; 3],
        params: CycleFitParams,
    ) -> Result<Self> {
        let stiffness = assemble_stiffness(
            mesh,
            Material {
                poisson_ratio: params.poisson_ratio,
                ..Material::default()
            },
        )?;
        let thetas = log_sweep(
            params.theta_range[0],
            params.theta_range[1],
            params.theta_count,
        )?;
        let canal_node = (0..mesh.node_count())
            .min_by(|&a, &b| {
                (Vector3::from(mesh.nodes[a]) - Vector3::from(ear_canal_m))
                    .norm()
                    .total_cmp(&(Vector3::from(mesh.nodes[b]) - Vector3::from(ear_canal_m)).norm())
            })
            .ok_or(DeformError::Empty {
                what: "the mesh has no nodes",
            })?;
        Ok(Self {
            mesh,
            landmarks,
            params,
            stiffness,
            measure,
            displacements: registered.displacements,
            ct_points: landmarks.iter().map(|l| l.centroid_m).collect(),
            covariances_ct: registered.covariances_ct,
            thetas,
            ear_canal_m,
            canal_node,
            observed: registered.observed,
            shared: OnceLock::new(),
            joint: OnceLock::new(),
        })
    }

    /// The θ sweep of every frame.
    pub fn thetas(&self) -> &[f64] {
        &self.thetas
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
        let mesh = self.mesh;
        let selection = match self.params.footprint {
            Footprint::Element => {
                let elements: Vec<usize> = landmarks
                    .iter()
                    .map(|&r| self.landmarks[r].element)
                    .collect();
                LandmarkSelection::from_elements(mesh, &elements)?
            }
            Footprint::Dot => {
                let sets: Vec<Vec<usize>> = landmarks
                    .iter()
                    .map(|&r| self.landmarks[r].dot_elements.clone())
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
        .step(FitStep::LandmarkSpace)?;
        let smoothness = self.measure.on_space(mesh, &space)?;
        let gram = self.params.with_truth.then(|| PhiGram::new(&space));
        Ok(SharedSpace {
            landmarks,
            space,
            smoothness,
            gram,
            seconds: t.elapsed().as_secs_f64(),
        })
    }

    /// The shared space, building it on first use; the build's seconds when this call
    /// built it, else 0.
    pub(super) fn shared(&self) -> Result<(&SharedSpace, f64)> {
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
    pub(super) fn joint(&self, shared: &SharedSpace) -> Result<(&JointCycle, f64)> {
        if let Some(j) = self.joint.get() {
            return Ok((j, 0.0));
        }
        let ThetaRule::Joint {
            motion,
            per_instant_alpha,
        } = self.params.rule
        else {
            return Err(DeformError::Unsupported {
                what: "the joint fit of the cycle is made only for the joint rule",
            });
        };
        let t0 = std::time::Instant::now();
        let mut frames = Vec::new();
        let mut input = Vec::new();
        for (index, fd) in self.displacements.frames.iter().enumerate() {
            if fd.skipped.is_some() {
                continue;
            }
            let subset = self
                .frame_subset(shared, index)
                .step(FitStep::Landmarks { frame: fd.frame })?;
            input.push(JointFrame {
                seen: subset.sweep.seen().to_vec(),
                d: subset.d,
                covariances: subset.covariances,
            });
            frames.push(index);
        }
        let params = JointParams {
            per_instant_alpha,
            ..JointParams::default()
        };
        let (fit, motions, moving) = match motion {
            JointMotion::Linearised => {
                let fit = fit_cycle(
                    shared.space.landmark_stiffness(),
                    shared.space.c(),
                    &input,
                    &params,
                )
                .step(FitStep::Joint)?;
                let motions = vec![RigidTransform::identity(); frames.len()];
                (fit, motions, None)
            }
            JointMotion::Finite => {
                let points: Vec<[f64; 3]> = shared
                    .landmarks
                    .iter()
                    .map(|&r| self.ct_points[r])
                    .collect();
                let mv = fit_cycle_moving(
                    shared.space.landmark_stiffness(),
                    shared.space.c(),
                    &points,
                    &input,
                    &MovingParams {
                        joint: params,
                        ..MovingParams::default()
                    },
                )
                .step(FitStep::Joint)?;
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
    /// (identity unless `separate_rigid_motion`; then the displacements are the
    /// residuals in the moving frame, [`super::frame`] module doc).
    pub(super) fn frame_subset(&self, shared: &SharedSpace, index: usize) -> Result<FrameSubset> {
        let fd = &self.displacements.frames[index];
        let mut rows: Vec<(usize, usize)> = Vec::with_capacity(fd.landmarks.len());
        for (i, r) in fd.landmarks.iter().enumerate() {
            let pos = shared.landmarks.binary_search(r).map_err(|_| {
                DeformError::within(
                    format!("frame {}", fd.frame),
                    DeformError::NotFound {
                        what: "landmark",
                        key: r.to_string(),
                        among: "the cycle's landmark space",
                    },
                )
            })?;
            rows.push((pos, i));
        }
        rows.sort_unstable();
        let seen: Vec<usize> = rows.iter().map(|&(pos, _)| pos).collect();
        let d: Vec<f64> = rows
            .iter()
            .flat_map(|&(_, i)| fd.d[3 * i..3 * i + 3].to_vec())
            .collect();
        let ct: Vec<[f64; 3]> = rows
            .iter()
            .map(|&(_, i)| self.ct_points[fd.landmarks[i]])
            .collect();
        let covariances: Vec<[[f64; 3]; 3]> = rows
            .iter()
            .map(|&(_, i)| self.covariances_ct[index][i])
            .collect();
        FrameSubset::prepare(
            &shared.space,
            &seen,
            d,
            &ct,
            &covariances,
            self.params.weighting,
            self.params.separate_rigid_motion,
        )
    }
}
