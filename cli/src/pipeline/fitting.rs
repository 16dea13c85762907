//! The fit stage of the pipeline: the `fit` config section mapped to the parameters of
//! the cycle fit ([`deform::fit::CycleFit`]; its modelling decisions, with the thesis's
//! equation numbers, are the `deform::fit::frame` module doc), the ground truth read
//! per frame, and the library's failures told in the config's names.

use super::config::{
    Antitragus, Cycle, FitSection, Footprint, JointAlpha, JointMotion, Measure, Registration,
    ThetaRule, ThresholdSpan, Weighting,
};
use super::inputs::{Model, Observations};
use anyhow::{anyhow, bail, Context, Result};
use deform::fit::cycle::register_cycle;
use deform::fit::smoothness::{above_antitragus, SmoothnessMeasure};
use deform::fit::{cycle, frame, noise, smoothness};
use deform::fit::{CycleFit, CycleFitParams, FitError, FitStep};
use deform::DeformError;
use std::path::Path;

pub use deform::fit::record::{FitRecord, JointSummary};

/// Everything the frames of one cycle share: the library's cycle fit, and where the
/// cycle's ground truth is.
pub struct FitContext<'a> {
    model: &'a Model,
    cycle: &'a Cycle,
    fit: CycleFit<'a>,
}

/// The library's parameters of the `fit` section.
pub fn cycle_fit_params(fit: &FitSection, with_truth: bool) -> CycleFitParams {
    CycleFitParams {
        rule: match fit.theta {
            ThetaRule::Fixed(t) => frame::ThetaRule::Fixed(t),
            ThetaRule::Auto => frame::ThetaRule::Auto {
                span: match fit.threshold_span {
                    ThresholdSpan::Saturation => deform::theta_selection::Span::Saturation,
                    ThresholdSpan::Maximum => deform::theta_selection::Span::MaximumObserved,
                },
            },
            ThetaRule::Discrepancy => frame::ThetaRule::Discrepancy {
                tau: fit.discrepancy_tau,
            },
            ThetaRule::Upre => frame::ThetaRule::Upre,
            ThetaRule::Joint => frame::ThetaRule::Joint {
                motion: match fit.joint_motion {
                    JointMotion::Finite => frame::JointMotion::Finite,
                    JointMotion::Linearised => frame::JointMotion::Linearised,
                },
                per_instant_alpha: fit.joint_alpha == JointAlpha::Instant,
            },
        },
        threshold: fit.threshold,
        theta_range: fit.theta_range,
        theta_count: fit.theta_count,
        weighting: match fit.weighting {
            Weighting::Identity => noise::Weighting::Identity,
            Weighting::Covariance => noise::Weighting::Covariance,
        },
        poisson_ratio: fit.poisson_ratio,
        footprint: match fit.landmark_footprint {
            Footprint::Element => cycle::Footprint::Element,
            Footprint::Dot => cycle::Footprint::Dot,
        },
        separate_rigid_motion: fit.separate_rigid_motion,
        with_truth,
    }
}

/// A failure of the smoothness measure's set-up, in the config's names.
fn antitragus_error(e: DeformError) -> anyhow::Error {
    match e {
        DeformError::Fit(FitError::NoAntitragus { .. }) => anyhow!(
            "fit.antitragus_top_mm = \"auto\": {e}; give its height in mm \
             (fit.antitragus_top_mm in the config, `pinna fit --antitragus-top-mm`)"
        ),
        DeformError::Fit(FitError::NothingAboveAntitragus) => {
            anyhow!("fit.antitragus_top_mm: {e}")
        }
        e => e.into(),
    }
}

/// A failure of a frame's fit, with the settings that bear on it.
fn frame_error(e: DeformError) -> anyhow::Error {
    match e {
        DeformError::Fit(FitError::Step { step, source }) => {
            let hint = match step {
                FitStep::Selection { .. } => {
                    " (the sweep is set by fit.theta_range, `pinna fit --theta-range`)"
                }
                FitStep::Discrepancy { .. } => {
                    " (fit.discrepancy_tau, `pinna fit --discrepancy-tau`)"
                }
                FitStep::Joint => " (fit.theta = \"joint\")",
                FitStep::Landmarks { .. } | FitStep::LandmarkSpace | FitStep::Risk { .. } => "",
            };
            anyhow::Error::new(*source).context(format!("{step}{hint}"))
        }
        e => e.into(),
    }
}

impl<'a> FitContext<'a> {
    /// The smoothness measure and the registered displacements of every frame; the
    /// landmark space is built when the first frame is fitted.
    pub fn new(
        model: &'a Model,
        cycle: &'a Cycle,
        fit: &'a FitSection,
        observations: &Observations,
        correspondence: &std::collections::HashMap<String, usize>,
    ) -> Result<Self> {
        let mesh = &model.mesh;
        let rule = match fit.antitragus_top_mm {
            Antitragus::Auto => smoothness::Antitragus::Auto,
            Antitragus::HeightMm(h) => smoothness::Antitragus::HeightM(h * 1e-3),
        };
        let above = above_antitragus(&model.volume, mesh, rule).map_err(antitragus_error)?;
        let measure = match fit.measure {
            Measure::Energy => SmoothnessMeasure::energy(mesh, &above),
            Measure::Curvature => SmoothnessMeasure::curvature(
                &model.volume,
                mesh,
                &above,
                fit.curvature_max_vertices,
            ),
        }
        .map_err(antitragus_error)?;
        let registration = match fit.registration {
            Registration::Kabsch => cycle::Registration::Kabsch,
            Registration::Weighted => {
                if !observations
                    .frames
                    .iter()
                    .any(|f| f.frame == fit.reference_frame)
                {
                    bail!(
                        "fit.reference_frame {} is not among the observed frames",
                        fit.reference_frame
                    );
                }
                cycle::Registration::Weighted
            }
        };
        let registered = register_cycle(
            &model.landmarks,
            &observations.frames,
            &observations.covariances,
            correspondence,
            fit.reference_frame,
            registration,
        )
        .with_context(|| {
            format!(
                "{} with {}",
                cycle.observations.display(),
                cycle.correspondence.display()
            )
        })?;
        let fit = CycleFit::new(
            mesh,
            &model.landmarks,
            measure,
            registered,
            cycle.ear_canal_m,
            cycle_fit_params(fit, cycle.truth.is_some()),
        )?;
        Ok(Self { model, cycle, fit })
    }

    /// Fits frame `frame`; returns the record and the displacement U (3n, metres;
    /// empty for a skipped frame).
    pub fn fit_frame(&self, frame: usize) -> Result<(FitRecord, Vec<f64>)> {
        let truth = match &self.cycle.truth {
            Some(path) if self.fit.is_fitted(frame)? => Some(self.truth_displacement(path, frame)?),
            _ => None,
        };
        self.fit
            .fit_frame(frame, truth.as_deref())
            .map_err(frame_error)
    }

    /// The true displacement `x_true − X` of `frame` (`/nodes_m` of the truth file).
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
        Ok(deform::fit::truth::displacement_from_nodes(
            &nodes,
            &mesh.nodes,
        )?)
    }
}
