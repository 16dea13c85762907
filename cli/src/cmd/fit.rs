//! `pinna fit`: the elastic fit of every observed frame (thesis ch. 3–4), resumable,
//! with the per-frame θ, RMS and smoothness, and with `--truth` the distance to the true
//! shape at the chosen θ and at the sweep's best θ.

use crate::pipeline::config::{
    check_acoustics, check_fit, AcousticsSection, Antitragus, Cycle, FitSection, Footprint, Job,
    JointAlpha, JointMotion, Measure, Registration, ThetaRule, ThresholdSpan, Weighting,
};
use crate::pipeline::engine::{self, fit_id, CycleKeys, TaskKind};
use crate::pipeline::fitting::FitRecord;
use crate::pipeline::store::{Digests, TaskStore};
use anyhow::{bail, Context, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Fit the CT ear to the stereo landmarks of every frame.
#[derive(clap::Args)]
#[command(
    after_help = "Example (on a phantom from `pinna phantom --out ph`):\n  pinna fit --ct ph/ct.h5 --observations ph/observations.csv --calibration ph/calibration.json \\\n      --correspondence ph/correspondence.csv --truth ph/truth.h5 --out fit-out --json\n\nWrites DIR/shapes/frame_NN.h5 (/nodes, /elements, /displacement) and .vtk per frame.\nA rerun reuses finished frames (content hash of inputs and settings)."
)]
pub struct Args {
    /// Labelled CT volume (tissue 1, landmark dots 2): HDF5, NRRD, a slice folder or a
    /// DICOM folder (HU thresholds in its volume.json).
    #[arg(long)]
    pub ct: PathBuf,
    /// Landmark pixels per frame: CSV `frame,id,xl,yl,xr,yr`, a DLTdv `*xypts.csv`, or a
    /// folder of DeepLabCut CSVs, one per camera (optional tracks.json: cameras, likelihood_min).
    #[arg(long)]
    pub observations: PathBuf,
    /// Stereo calibration: OpenCV JSON, or easyWand/DLTdv DLT coefficients (CSV, 11 rows,
    /// one column per camera; `--cameras` picks two).
    #[arg(long)]
    pub calibration: PathBuf,
    /// The two cameras of a larger rig that triangulate, left first, numbered from 1 as
    /// the DLT file's columns and the tracks' cameras (DLTdv `_cam<n>_`, DeepLabCut files).
    #[arg(long, default_value = "1,2")]
    pub cameras: deform::stereo::CameraPair,
    /// Length unit of the calibration (OpenCV `T`, the DLT world frame).
    #[arg(long, default_value = "m", value_parser = ["m", "mm"])]
    pub calibration_units: String,
    /// `ct_id,observed_id` CSV.
    #[arg(long)]
    pub correspondence: PathBuf,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Smoothness measure of the θ rule.
    #[arg(long, value_enum, default_value = "energy")]
    pub measure: Measure,
    /// Landmark weights: identity, or the stereo covariances (eq. 3.51).
    #[arg(long, value_enum, default_value = "identity")]
    pub weighting: Weighting,
    /// `auto` (the threshold rule of thesis ch. 4), `discrepancy` (the smallest θ whose
    /// landmark misfit is down to the stereo noise), `upre` (the θ of least estimated
    /// landmark prediction error), `joint` (all frames at once: stereo covariances,
    /// temporal smoothness, regularisation by the evidence) or a value of θ. The noise
    /// rules and `joint` may choose the rigid fit (θ = 0, marked R).
    #[arg(long, default_value = "auto")]
    pub theta: ThetaRule,
    /// Discrepancy rule: the misfit Σ‖rᵢ‖² must fall to τ·Σ tr Σᵢ (stereo covariances).
    #[arg(long, default_value_t = 1.0)]
    pub discrepancy_tau: f64,
    /// θ sweep `LOW,HIGH` (log-spaced).
    #[arg(long, default_value = "1e-3,1e6")]
    pub theta_range: String,
    /// Number of θ values in the sweep.
    #[arg(long, default_value_t = 64)]
    pub theta_count: usize,
    /// Threshold of the normalised smoothness that picks θ.
    #[arg(long, default_value_t = 0.25)]
    pub threshold: f64,
    /// Top of the antitragus: `auto` (plane sweep, A.3.3) or a CT-frame height in mm.
    #[arg(long, default_value = "auto")]
    pub antitragus_top_mm: Antitragus,
    /// Curvature measure: mean k_max over at most this many vertices (every k-th);
    /// 0 = all.
    #[arg(long, default_value_t = 50_000)]
    pub curvature_max_vertices: usize,
    /// Reference (most upright) frame.
    #[arg(long, default_value_t = 0)]
    pub reference_frame: usize,
    /// Take each frame's rigid motion out (Kabsch) before the elastic fit, and fit only
    /// the residual; `false` (default) fits the whole displacement linearly, as the
    /// thesis does.
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set)]
    pub separate_rigid_motion: bool,
    /// A landmark's model displacement: `element` (the element carrying the dot's
    /// centroid, thesis eq. 3.17) or `dot` (the mean over all the dot's voxels).
    #[arg(long, value_enum, default_value = "element")]
    pub landmark_footprint: Footprint,
    /// Registration of the CT landmarks to the reference frame: `kabsch` (thesis) or
    /// `weighted` by the inverse stereo covariances.
    #[arg(long, value_enum, default_value = "kabsch")]
    pub registration: Registration,
    /// The 25 % rule's span: to the upper plateau (`saturation`, thesis 4.1–4.2) or to
    /// the largest value over the sweep (`maximum`, thesis Fig. 4.3 caption).
    #[arg(long, value_enum, default_value = "saturation")]
    pub threshold_span: ThresholdSpan,
    /// `--theta joint`: the rigid motion of each instant, `finite` (a proper rigid
    /// motion, the deformation fitted in its moving frame) or `linearised` (the rigid
    /// modes of the elastic model only).
    #[arg(long, value_enum, default_value = "finite")]
    pub joint_motion: JointMotion,
    /// `--theta joint`: the strain-energy weight, `instant` (one per instant, by the
    /// evidence; an instant at the top of its range is fitted rigidly, marked R) or
    /// `shared` (one for the cycle).
    #[arg(long, value_enum, default_value = "instant")]
    pub joint_alpha: JointAlpha,
    /// Stereo pixel noise, standard deviation in pixels.
    #[arg(long, default_value_t = 1.0)]
    pub pixel_sigma_px: f64,
    /// Ground truth (`/nodes_m [T, n, 3]`) to score the fits.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    #[command(flatten)]
    pub run: super::FolderRunArgs,
    /// Print `{"frames": [...]}` on stdout: per frame the chosen θ, the RMS to the
    /// landmarks and the noise's expected RMS (m), and with --truth the truth errors.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct FrameRow {
    frame: usize,
    skipped: Option<String>,
    theta: f64,
    rms_landmarks_m: f64,
    smoothness: f64,
    /// √(tr Σ / m): the RMS to the landmarks the true shape would have (stereo noise).
    noise_rms_m: f64,
    /// A noise rule's θ is an end of the sweep (`--theta-range`).
    theta_at_sweep_end: bool,
    landmarks_seen: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    truth_rms_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    truth_max_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    best_theta: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    best_truth_rms_m: Option<f64>,
    /// The rule chose the rigid fit (θ → 0).
    rigid: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    rigid_truth_rms_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    joint: Option<crate::pipeline::fitting::JointSummary>,
    build_seconds: f64,
    selection_seconds: f64,
}

fn existing(flag: &str, p: &Path) -> Result<PathBuf> {
    if !p.exists() {
        bail!("{flag} {}: no such file", p.display());
    }
    Ok(p.to_path_buf())
}

pub fn run(a: Args) -> Result<()> {
    let range: Vec<f64> = a
        .theta_range
        .split(',')
        .map(|v| v.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .ok()
        .filter(|v: &Vec<f64>| v.len() == 2)
        .with_context(|| format!("--theta-range `{}`: expected LOW,HIGH", a.theta_range))?;
    let flags = Path::new("command line");
    let fit = check_fit(
        &FitSection {
            theta: a.theta,
            measure: a.measure,
            weighting: a.weighting,
            threshold: a.threshold,
            discrepancy_tau: a.discrepancy_tau,
            reference_frame: a.reference_frame,
            pixel_sigma_px: a.pixel_sigma_px,
            antitragus_top_mm: a.antitragus_top_mm,
            theta_range: [range[0], range[1]],
            theta_count: a.theta_count,
            curvature_max_vertices: a.curvature_max_vertices,
            separate_rigid_motion: a.separate_rigid_motion,
            landmark_footprint: a.landmark_footprint,
            registration: a.registration,
            threshold_span: a.threshold_span,
            joint_motion: a.joint_motion,
            joint_alpha: a.joint_alpha,
            ..FitSection::default()
        },
        flags,
    )?;
    let cycle = Cycle {
        individual: String::new(),
        name: String::new(),
        ct: existing("--ct", &a.ct)?,
        calibration: existing("--calibration", &a.calibration)?,
        calibration_unit_m: crate::pipeline::config::calibration_unit(Some(&a.calibration_units))?,
        cameras: a.cameras,
        observations: existing("--observations", &a.observations)?,
        correspondence: existing("--correspondence", &a.correspondence)?,
        truth: a
            .truth
            .as_deref()
            .map(|t| existing("--truth", t))
            .transpose()?,
        // Only the beampattern stage uses the source; the fit records it moved.
        ear_canal_m: [0.0; 3],
        out: a.out.clone(),
    };
    let job = Job {
        fit,
        acoustics: check_acoustics(&AcousticsSection::default(), flags)?,
        cycles: vec![cycle],
        out: a.out.clone(),
    };
    super::cycle::preflight_fit(&job).map_err(|e| {
        anyhow::anyhow!(format!("{e:#}")
            .replace("fit.reference_frame", "--reference-frame")
            .replace("fit.antitragus_top_mm", "--antitragus-top-mm"))
    })?;
    let mut plan = engine::plan(&job)?;
    plan.tasks.retain(|t| t.kind == TaskKind::Fit);
    let progress = a.run.quiet.progress();
    engine::run(
        &job,
        &plan,
        engine::Shard::all(),
        a.run.wait_lock.get(),
        &progress,
    )?;

    let cycle = &job.cycles[0];
    let store = TaskStore::open(&cycle.out)?;
    let keys = CycleKeys::new(&job, cycle, &mut Digests::default())?;
    let mut rows = Vec::new();
    for t in &plan.tasks {
        let r: FitRecord = store
            .done(&fit_id(t.frame), &keys.fit(t.frame))
            .context("fit record missing after the run")?;
        rows.push(FrameRow {
            frame: r.frame,
            skipped: r.skipped,
            theta: r.theta,
            rms_landmarks_m: r.rms_landmarks_m,
            smoothness: r.smoothness,
            noise_rms_m: r.noise_rms_m,
            theta_at_sweep_end: r.theta_at_sweep_end,
            landmarks_seen: r.landmarks_seen,
            truth_rms_m: r.truth_rms_m,
            truth_max_m: r.truth_max_m,
            best_theta: r.best_theta,
            best_truth_rms_m: r.best_truth_rms_m,
            rigid: r.rigid,
            rigid_truth_rms_m: r.rigid_truth_rms_m,
            joint: r.joint,
            build_seconds: r.build_seconds,
            selection_seconds: r.selection_seconds,
        });
    }
    let table = serde_json::json!({ "frames": rows });
    crate::output::write_json_atomic(&a.out.join("fit.json"), &table)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&table)?);
        return Ok(());
    }
    println!("pinna fit → {}", a.out.display());
    println!("  frame  landmarks  θ          RMS mm  noise mm  smoothness  truth RMS mm  truth max mm  best θ     best RMS mm  rigid RMS mm");
    let mm = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{:.3}", x * 1e3));
    for r in &rows {
        if let Some(why) = &r.skipped {
            println!("  {:>5}  skipped: {why}", r.frame);
            continue;
        }
        println!(
            "  {:>5}  {:>9}  {:<9}  {:>6.3}  {:>8.3}  {:<10.4e}  {:>12}  {:>12}  {:<9}  {:>11}  {:>12}",
            r.frame,
            r.landmarks_seen,
            if r.rigid {
                "0 R".to_string()
            } else {
                format!(
                    "{:.3e}{}",
                    r.theta,
                    if r.theta_at_sweep_end { "*" } else { "" }
                )
            },
            r.rms_landmarks_m * 1e3,
            r.noise_rms_m * 1e3,
            r.smoothness,
            mm(r.truth_rms_m),
            mm(r.truth_max_m),
            r.best_theta.map_or("-".to_string(), |t| format!("{t:.3e}")),
            mm(r.best_truth_rms_m),
            mm(r.rigid_truth_rms_m)
        );
    }
    if rows.iter().any(|r| r.rigid) {
        println!(
            "  R the rule chose the rigid fit (θ → 0): the landmarks do not support a deformation"
        );
    }
    if let Some(j) = rows.iter().find_map(|r| r.joint.as_ref()) {
        println!(
            "  joint fit of {} frames: α = {:.3e}, β = {:.3e}, η = {:.3e} (α₀ = {:.3e}), log evidence {:.2}, {} evaluations, {:.2} s{}",
            j.instants,
            j.alpha,
            j.beta,
            j.eta,
            j.alpha0,
            j.log_evidence,
            j.evaluations,
            j.seconds,
            if j.rigid { " — rigid" } else { "" }
        );
    }
    if rows.iter().any(|r| r.theta_at_sweep_end) {
        println!(
            "  * θ at an end of the sweep (the joint fit: of its α, β search range): the range, not the landmarks, set it"
        );
    }
    Ok(())
}
