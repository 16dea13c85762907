//! `pinna demo`: the whole pipeline on the built-in synthetic phantom.
//!
//! 1. phantom (CT volume, rig, observations, ground truth) → `phantom/`;
//! 2. per frame: triangulate the observed landmarks, register the CT landmarks to the
//!    upright frame 0 (Kabsch), displacements D in the CT frame (thesis A.1);
//!    landmark-space fit over a 64-value θ sweep, surface stretching energy of the pinna
//!    above the antitragus, θ by the 25 % rule (thesis ch. 4) → `shapes/`;
//! 3. per frame: receiver beampattern at 60:5:80 kHz (Helmholtz FEM, monopole at the
//!    ear-canal point moved with the fitted shape) → `beampatterns/*.sofa`;
//! 4. lobes, sensitivities and adjacent-frequency overlaps per frame; KS test of the
//!    mainlobe vs sidelobe mean overlaps over the cycle → `summary.json`.
//!
//! Glue only: every number comes from the library crates.

use crate::figures::data::{
    AzElGridSpec, BeampatternMapData, ContourPanel, ContourPanelsData, CurvatureData, FrequencyMap,
    Ks, OverlapData, SensitivityData, SensitivitySeries, ShapeInstant, ShapesData, SurfaceMesh,
    ThetaSelectionData,
};
use crate::figures::report::{FigureRef, InstantRow, Summary};
use anyhow::{bail, Context, Result};
use deform::elasticity::{assemble_stiffness, Material};
use deform::fit::{LandmarkSpace, LandmarkSpaceParams, Workspace};
use deform::landmark_selection::{LandmarkSelection, Weights};
use deform::registration::{landmark_displacements, FrameObservation};
use deform::select::{log_sweep, select_theta, SelectParams};
use deform::stereo::{PixelCovariance, StereoRig};
use lobes::grid::{AzElGrid, SphericalGrid};
use serde::Serialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;
use validation::phantom::{self, Phantom, PhantomParams};

/// Run the whole pipeline on the synthetic phantom: phantom → fitted shapes →
/// beampatterns → lobes → statistics → summary.
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  pinna demo                      # default: 0.3 mm phantom, 4 nodes/λ acoustics (< 10 min)\n  pinna demo --out demo-out --full  # 0.1 mm phantom, 12 nodes/λ\n  pinna demo --voxel-mm 0.4 --ppw 4 --instants 3 --dir-step 15   # seconds, for a smoke test"
)]
pub struct Args {
    /// Output folder.
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Full size: 0.1 mm phantom and 12 nodes per wavelength (hours on 2 cores).
    #[arg(long)]
    pub full: bool,
    /// Phantom voxel edge, mm (default 0.3; 0.1 with --full).
    #[arg(long)]
    pub voxel_mm: Option<f64>,
    /// Acoustic grid nodes per wavelength at 80 kHz (default 4; 12 with --full).
    #[arg(long)]
    pub ppw: Option<f64>,
    /// Number of instants of the cycle (default 9).
    #[arg(long, default_value_t = 9)]
    pub instants: usize,
    /// Direction grid step of the beampatterns, degrees.
    #[arg(long, default_value_t = 5.0)]
    pub dir_step: f64,
    /// Frequencies, Hz, comma separated.
    #[arg(long, default_value = "60000,65000,70000,75000,80000")]
    pub freqs: String,
    /// Seed of the phantom.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// No progress lines on stderr.
    #[arg(long)]
    pub quiet: bool,
    /// Print summary.json on stdout.
    #[arg(long)]
    pub json: bool,
}

/// One row of `summary.json` (stable interface).
#[derive(Serialize, Clone, Debug)]
pub struct InstantSummary {
    pub instant: usize,
    pub theta: f64,
    pub rms_landmarks_m: f64,
    pub smoothness: f64,
    pub truth_rms_m: f64,
    pub truth_max_m: f64,
    pub landmarks_seen: usize,
    pub mainlobe_sensitivity: f64,
    pub sidelobe_sensitivity: f64,
    pub mainlobe_overlap: f64,
    pub sidelobe_overlap: f64,
    pub mainlobe_direction_deg: Vec<[f64; 2]>,
    pub strong_sidelobes: bool,
}

/// θ sweep of one frame (for the θ-selection figure).
#[derive(Serialize, Clone, Debug)]
pub struct ThetaCurve {
    pub instant: usize,
    pub thetas: Vec<f64>,
    pub rms_landmarks_m: Vec<f64>,
    pub smoothness: Vec<f64>,
    pub normalised: Vec<f64>,
    pub fitted: Vec<f64>,
    pub threshold: f64,
    pub theta: f64,
}

fn progress(quiet: bool, msg: impl AsRef<str>) {
    if !quiet {
        eprintln!("{}", msg.as_ref());
    }
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    crate::output::write_bytes_atomic(path, text.as_bytes())
}

struct Fitted {
    theta: f64,
    rms: f64,
    smoothness: f64,
    seen: usize,
    u: Vec<f64>,
    curve: ThetaCurve,
}

/// Fits one frame: its own landmark set (the landmarks seen in it), S = I.
#[allow(clippy::too_many_arguments)]
fn fit_frame(
    mesh: &deform::HexMesh,
    stiffness: &deform::elasticity::assembly::SymCsc,
    k_srf: &deform::elasticity::assembly::SymCsc,
    ct_elements: &[usize],
    fd: &deform::registration::FrameDisplacement,
    thetas: &[f64],
    instant: usize,
) -> Result<Fitted> {
    let elements: Vec<usize> = fd.landmarks.iter().map(|&r| ct_elements[r]).collect();
    let sel = LandmarkSelection::from_elements(mesh, &elements)?;
    let ls = LandmarkSpace::build(mesh, stiffness, &sel, LandmarkSpaceParams::default())?;
    let sweep = ls.prepare_weights(&Weights::Identity)?;
    let q = ls.project(k_srf)?;
    let mut ws = Workspace::default();
    let (mut rms, mut energy) = (Vec::new(), Vec::new());
    for &t in thetas {
        let ev = ls.evaluate_sweep(t, &sweep, &fd.d, &mut ws)?;
        rms.push(ev.rms_landmarks_m);
        energy.push(deform::fit::landmark_space::quadratic_form(&q, &ws.g));
    }
    let params = SelectParams::default();
    let sel_theta = select_theta(thetas, &energy, 0.0, &params)
        .with_context(|| format!("frame {instant}: θ selection"))?;
    let ev = ls.evaluate_sweep(sel_theta.theta, &sweep, &fd.d, &mut ws)?;
    let mut u = vec![0.0; 3 * mesh.node_count()];
    ls.displacement(&ws.g, &mut u);
    Ok(Fitted {
        theta: sel_theta.theta,
        rms: ev.rms_landmarks_m,
        smoothness: deform::fit::landmark_space::quadratic_form(&q, &ws.g),
        seen: elements.len(),
        u,
        curve: ThetaCurve {
            instant,
            thetas: thetas.to_vec(),
            rms_landmarks_m: rms,
            smoothness: energy,
            normalised: sel_theta.normalised.clone(),
            fitted: sel_theta.fitted.clone(),
            threshold: params.threshold,
            theta: sel_theta.theta,
        },
    })
}

pub fn run(args: Args) -> Result<()> {
    let t_start = Instant::now();
    let voxel_mm = args.voxel_mm.unwrap_or(if args.full { 0.1 } else { 0.3 });
    let ppw = args.ppw.unwrap_or(if args.full { 12.0 } else { 4.0 });
    let freqs: Vec<f64> = args
        .freqs
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .context("--freqs: expected a comma list of frequencies in Hz")?;
    if freqs.len() < 2 || freqs.iter().any(|f| !(*f > 0.0)) {
        bail!(
            "--freqs: need at least two positive frequencies (overlaps are between adjacent ones)"
        );
    }
    if !(voxel_mm > 0.0 && voxel_mm <= 1.0) {
        bail!("--voxel-mm: expected (0, 1] mm, got {voxel_mm}");
    }
    if !(ppw >= 3.0) {
        bail!("--ppw: expected at least 3 nodes per wavelength, got {ppw}");
    }
    if args.instants < 2 {
        bail!("--instants: expected at least 2, got {}", args.instants);
    }
    if !(args.dir_step > 0.0 && 180.0 % args.dir_step < 1e-9 && 360.0 % args.dir_step < 1e-9) {
        bail!(
            "--dir-step: expected a divisor of 180 degrees, got {}",
            args.dir_step
        );
    }
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;

    // 1. Phantom.
    progress(args.quiet, format!("[1/4] phantom at {voxel_mm} mm"));
    let params = PhantomParams {
        voxel_size_m: voxel_mm * 1e-3,
        seed: args.seed,
        instants: args.instants,
        ..PhantomParams::default()
    };
    let ph = phantom::generate(&params)?;
    phantom::output::write(&ph, &out.join("phantom"))?;
    let mesh = &ph.mesh;

    // 2. Fit every frame from the stereo observations.
    progress(
        args.quiet,
        format!(
            "[2/4] fitting {} instants ({} nodes)",
            args.instants,
            mesh.node_count()
        ),
    );
    let t_fit = Instant::now();
    let rig = StereoRig::new(ph.rig.calibration.clone())?;
    let pc = PixelCovariance::default();
    let mut frames: Vec<FrameObservation> = (0..args.instants)
        .map(|f| FrameObservation {
            frame: f,
            points: Vec::new(),
        })
        .collect();
    for o in &ph.observations {
        let p = rig.triangulate(o.left_px, o.right_px, &pc)?;
        frames[o.frame]
            .points
            .push((o.observed_id.to_string(), p.xyz));
    }
    let correspondence: HashMap<String, usize> = ph
        .observed_id
        .iter()
        .enumerate()
        .map(|(ct, o)| (o.to_string(), ct))
        .collect();
    let ct_points: Vec<[f64; 3]> = ph.ct_landmarks.iter().map(|l| l.centroid_m).collect();
    let ct_elements: Vec<usize> = ph.ct_landmarks.iter().map(|l| l.element).collect();
    let disp = landmark_displacements(&ct_points, &frames, &correspondence, 0)?;
    let stiffness = assemble_stiffness(mesh, Material::default())?;
    let above = params.shape.antitragus_top_m;
    let quads =
        deform::surface::boundary_triangles(mesh, |q| q.iter().all(|&n| mesh.nodes[n][2] > above));
    let k_srf = deform::quality::surface_stiffness_of(&quads, mesh.node_count())?.to_sym_csc()?;
    let thetas = log_sweep(1e-3, 1e6, 64)?;
    let shapes_dir = out.join("shapes");
    std::fs::create_dir_all(&shapes_dir)?;
    let mut fitted = Vec::new();
    let mut curves = Vec::new();
    for fd in &disp.frames {
        if let Some(why) = &fd.skipped {
            bail!("frame {} cannot be fitted: {why}", fd.frame);
        }
        let f = fit_frame(
            mesh,
            &stiffness,
            &k_srf,
            &ct_elements,
            fd,
            &thetas,
            fd.frame,
        )?;
        let nodes: Vec<[f64; 3]> = (0..mesh.node_count())
            .map(|n| [0, 1, 2].map(|d| mesh.nodes[n][d] + f.u[3 * n + d]))
            .collect();
        let u3: Vec<[f64; 3]> = (0..mesh.node_count())
            .map(|n| [f.u[3 * n], f.u[3 * n + 1], f.u[3 * n + 2]])
            .collect();
        deform::mesh_io::write_mesh_hdf5(
            &shapes_dir.join(format!("frame_{:02}.h5", fd.frame)),
            &nodes,
            &mesh.elements,
            Some(&u3),
        )?;
        deform::mesh_io::write_mesh_vtk(
            &shapes_dir.join(format!("frame_{:02}.vtk", fd.frame)),
            &nodes,
            &mesh.elements,
            Some(&u3),
        )?;
        progress(
            args.quiet,
            format!(
                "  frame {}: {} landmarks, θ = {:.3e}, RMS {:.3} mm",
                fd.frame,
                f.seen,
                f.theta,
                f.rms * 1e3
            ),
        );
        curves.push(f.curve.clone());
        fitted.push((fd.frame, f, nodes));
    }
    write_json(&out.join("theta_selection.json"), &curves)?;
    let fit_seconds = t_fit.elapsed().as_secs_f64();

    // 3. Beampatterns.
    let n_az = (360.0 / args.dir_step).round() as usize;
    let n_el = (180.0 / args.dir_step).round() as usize;
    let grid = AzElGrid::new(n_az, n_el)?;
    let directions: Vec<[f64; 2]> = grid.centres().iter().map(|d| [d.az, d.el]).collect();
    let solid = grid.solid_angles();
    let bp_dir = out.join("beampatterns");
    std::fs::create_dir_all(&bp_dir)?;
    progress(
        args.quiet,
        format!(
            "[3/4] beampatterns: {} instants × {} frequencies at {ppw} nodes/λ",
            fitted.len(),
            freqs.len()
        ),
    );
    let t_bp = Instant::now();
    let canal = params.shape.ear_canal();
    let nearest_node = (0..mesh.node_count())
        .min_by(|&a, &b| dist2(mesh.nodes[a], canal).total_cmp(&dist2(mesh.nodes[b], canal)))
        .expect("mesh has nodes");
    let mut analyses = Vec::new();
    let mut bp_gains: Vec<Vec<f64>> = Vec::new();
    let mut total_iterations = 0usize;
    for (frame, f, nodes) in &fitted {
        // The source moves with the shape: the ear-canal point plus the fitted
        // displacement of its nearest mesh node.
        let source = [0, 1, 2].map(|d| canal[d] + f.u[3 * nearest_node + d]);
        let scene = acoustics::beampattern::Scene::from_hex_mesh(
            nodes,
            &mesh.elements,
            source,
            &freqs,
            ppw,
            2e-3,
            16 << 30,
        )?;
        let solver = acoustics::helmholtz::SolverParams::default();
        let quiet = args.quiet;
        let (bp, infos) = scene.beampattern(&freqs, &directions, &solver, &mut |fi, it, r| {
            if !quiet && it % 50 == 0 && it > 0 {
                eprintln!(
                    "    frame {frame} {:.0} kHz: iteration {it}, residual {r:.2e}",
                    freqs[fi] / 1e3
                );
            }
        })?;
        total_iterations += infos.iter().map(|i| i.iterations).sum::<usize>();
        acoustics::sofa::write_sofa(
            &bp_dir.join(format!("frame_{frame:02}.sofa")),
            &bp,
            &acoustics::sofa::SofaMetadata::default(),
        )?;
        let gains: Vec<f64> = bp.values.iter().map(|v| v.norm()).collect();
        let analysis = lobes::lobe::analyse(
            &grid,
            &gains,
            freqs.len(),
            &lobes::lobe::LobeParams::default(),
        )?;
        progress(
            args.quiet,
            format!(
                "  frame {frame}: {} unknowns, {} iterations",
                infos.first().map_or(0, |i| i.unknowns),
                infos.iter().map(|i| i.iterations).sum::<usize>()
            ),
        );
        analyses.push(analysis);
        bp_gains.push(gains);
    }
    let bp_seconds = t_bp.elapsed().as_secs_f64();

    // 4. Lobes, overlaps, statistics.
    progress(args.quiet, "[4/4] lobes and statistics");
    let mut rows = Vec::new();
    let mut ml_overlaps = Vec::new();
    let mut sl_overlaps = Vec::new();
    for ((frame, f, nodes), analysis) in fitted.iter().zip(&analyses) {
        let (_, ml) = analysis.mainlobe_overlaps(&solid)?;
        let (_, sl) = analysis
            .sidelobe_overlaps(&solid)
            .unwrap_or((Vec::new(), f64::NAN));
        ml_overlaps.push(ml);
        if sl.is_finite() {
            sl_overlaps.push(sl);
        }
        let truth = &ph.truth.nodes_m[*frame];
        let (mut sq, mut mx) = (0.0f64, 0.0f64);
        for (p, q) in nodes.iter().zip(truth) {
            let d2 = dist2(*p, *q);
            sq += d2;
            mx = mx.max(d2.sqrt());
        }
        rows.push(InstantSummary {
            instant: *frame,
            theta: f.theta,
            rms_landmarks_m: f.rms,
            smoothness: f.smoothness,
            truth_rms_m: (sq / nodes.len() as f64).sqrt(),
            truth_max_m: mx,
            landmarks_seen: f.seen,
            mainlobe_sensitivity: analysis.mean_mainlobe_sensitivity,
            sidelobe_sensitivity: analysis.mean_sidelobe_sensitivity,
            mainlobe_overlap: ml,
            sidelobe_overlap: sl,
            mainlobe_direction_deg: analysis
                .per_frequency
                .iter()
                .map(|l| {
                    let d = lobes::lobe::peak_direction(&grid, l);
                    [d.az.to_degrees(), d.el.to_degrees()]
                })
                .collect(),
            strong_sidelobes: analysis.strong_sidelobes,
        });
    }
    let ks = if sl_overlaps.is_empty() {
        None
    } else {
        Some(lobes::ks::ks_2samp(
            &ml_overlaps,
            &sl_overlaps,
            lobes::ks::KsMethod::Auto,
        )?)
    };
    let summary = serde_json::json!({
        "instants": rows,
        "ks": ks.as_ref().map(|k| serde_json::json!({"statistic": k.statistic, "pvalue": k.pvalue})),
        "frequencies_hz": freqs,
        "settings": {"voxel_mm": voxel_mm, "ppw": ppw, "dir_step_deg": args.dir_step, "seed": args.seed},
        "seconds": {"fit": fit_seconds, "beampatterns": bp_seconds, "total": t_start.elapsed().as_secs_f64()},
        "krylov_iterations": total_iterations,
    });
    write_json(&out.join("summary.json"), &summary)?;

    // 5. Figures and the report.
    let fig_dir = out.join("figures");
    std::fs::create_dir_all(&fig_dir)?;
    let figures = demo_figures(
        &fig_dir,
        &ph,
        &curves,
        &fitted,
        &analyses,
        &bp_gains,
        n_az,
        n_el,
        &freqs,
        &rows,
        &ml_overlaps,
        &sl_overlaps,
        ks.as_ref(),
    )?;
    let report_rows: Vec<InstantRow> = rows
        .iter()
        .map(|r| InstantRow {
            instant: r.instant,
            theta: r.theta,
            rms_landmarks_m: r.rms_landmarks_m,
            mainlobe_sensitivity: Some(r.mainlobe_sensitivity),
            sidelobe_sensitivity: Some(r.sidelobe_sensitivity),
            mainlobe_overlap: Some(r.mainlobe_overlap),
            sidelobe_overlap: r.sidelobe_overlap.is_finite().then_some(r.sidelobe_overlap),
            smoothness: Some(r.smoothness),
        })
        .collect();
    let mut statistics = std::collections::BTreeMap::new();
    statistics.insert("mean mainlobe overlap".to_string(), mean(&ml_overlaps));
    statistics.insert("mean sidelobe overlap".to_string(), mean(&sl_overlaps));
    statistics.insert(
        "truth RMS, mean over instants (mm)".to_string(),
        1e3 * mean(&rows.iter().map(|r| r.truth_rms_m).collect::<Vec<_>>()),
    );
    statistics.insert("voxel size (mm)".to_string(), voxel_mm);
    statistics.insert("acoustic nodes per wavelength".to_string(), ppw);
    let report = Summary {
        instants: report_rows,
        ks: ks.as_ref().map_or(
            Ks {
                statistic: f64::NAN,
                pvalue: f64::NAN,
            },
            |k| Ks {
                statistic: k.statistic,
                pvalue: k.pvalue,
            },
        ),
        statistics,
        title: Some("pinna demo: synthetic phantom cycle".into()),
    };
    crate::figures::report::write_report(&report, &figures, &out.join("report.html"))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("pinna demo → {}", out.display());
        println!("  instant  θ          RMS mm  truth mm  T_ML      T_SL      O_ML   O_SL");
        for r in &rows {
            println!(
                "  {:>7}  {:<9.3e}  {:>6.3}  {:>8.3}  {:<8.4}  {:<8.4}  {:.3}  {:.3}",
                r.instant,
                r.theta,
                r.rms_landmarks_m * 1e3,
                r.truth_rms_m * 1e3,
                r.mainlobe_sensitivity,
                r.sidelobe_sensitivity,
                r.mainlobe_overlap,
                r.sidelobe_overlap
            );
        }
        if let Some(k) = &ks {
            println!(
                "  KS mainlobe vs sidelobe overlap: D = {:.3}, p = {:.3e}",
                k.statistic, k.pvalue
            );
        }
        println!(
            "  time: fit {fit_seconds:.1} s, beampatterns {bp_seconds:.1} s, total {:.1} s",
            t_start.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

fn dist2(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum()
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Normalised gain in dB (0 dB at the maximum of one frequency), floored at −60 dB.
fn gain_db(linear: &[f64]) -> Vec<f64> {
    let max = linear
        .iter()
        .cloned()
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    linear
        .iter()
        .map(|g| (20.0 * (g / max).log10()).max(-60.0))
        .collect()
}

/// Renders every demo figure; returns them with captions for the report.
#[allow(clippy::too_many_arguments)]
fn demo_figures(
    dir: &Path,
    ph: &Phantom,
    curves: &[ThetaCurve],
    fitted: &[(usize, Fitted, Vec<[f64; 3]>)],
    analyses: &[lobes::lobe::LobeAnalysis],
    gains: &[Vec<f64>],
    n_az: usize,
    n_el: usize,
    freqs: &[f64],
    rows: &[InstantSummary],
    ml: &[f64],
    sl: &[f64],
    ks: Option<&lobes::ks::KsResult>,
) -> Result<Vec<FigureRef>> {
    let mut figs = Vec::new();
    let mid = fitted.len() / 2;
    let n = n_az * n_el;
    let grid = AzElGridSpec {
        n_az,
        n_el,
        az_start_deg: -180.0,
    };
    // θ selection of the most bent instant (thesis Fig. 4.3).
    let c = &curves[mid];
    let f = crate::figures::charts::theta_selection(
        &ThetaSelectionData {
            theta: c.thetas.clone(),
            rms_m: c.rms_landmarks_m.clone(),
            smoothness: c.normalised.clone(),
            fitted: c.fitted.clone(),
            threshold: c.threshold,
            chosen_theta: c.theta,
            title: Some(format!(
                "θ selection, instant {} (surface energy, 25 % rule)",
                c.instant
            )),
        },
        &dir.join("theta_selection"),
    )?;
    figs.push(FigureRef { path: f.png, caption: format!("θ selection at instant {}: RMS landmark mismatch and normalised surface energy against θ, the degree-5 fit, the 25 % threshold and the chosen θ (thesis Fig. 4.3).", c.instant) });
    // Curvature on the undeformed surface (Fig. 4.2).
    let surface =
        deform::surface::marching_surface(&ph.volume, &deform::surface::MarchingParams::default())?;
    let curvature = deform::quality::curvature(&surface, deform::quality::Neighbourhood::Rings(3))?;
    let f = crate::figures::raster::curvature_figure(
        &CurvatureData {
            surface: SurfaceMesh {
                vertices: surface.vertices.clone(),
                triangles: surface.triangles.clone(),
            },
            curvature: curvature.k_max.clone(),
            bins: None,
            view: None,
            title: Some(
                "Maximum principal curvature, undeformed phantom (3-ring cubic fit)".into(),
            ),
        },
        &dir.join("curvature"),
    )?;
    figs.push(FigureRef { path: f.png, caption: "Maximum principal curvature on the undeformed phantom surface: histogram and the surface coloured by curvature (thesis Fig. 4.2).".into() });
    // Beampattern maps of the most bent instant (Fig. 6.1).
    for (fi, &freq) in freqs.iter().enumerate() {
        let l = &analyses[mid].per_frequency[fi];
        let f = crate::figures::map::beampattern_map(
            &BeampatternMapData {
                grid,
                gain_db: gain_db(&gains[mid][fi * n..(fi + 1) * n]),
                mainlobe: (0..n).map(|i| l.mainlobe.contains(i)).collect(),
                sidelobe: (0..n).map(|i| l.sidelobes.contains(i)).collect(),
                frequency_hz: freq,
                floor_db: Some(-30.0),
                title: Some(format!(
                    "Beampattern, instant {}, {:.0} kHz",
                    fitted[mid].0,
                    freq / 1e3
                )),
            },
            &dir.join(format!("beampattern_{:.0}kHz", freq / 1e3)),
        )?;
        figs.push(FigureRef { path: f.png, caption: format!("Beampattern of instant {} at {:.0} kHz (Hammer projection) with the −3 dB mainlobe and the sidelobe region (−15 dB floor) outlined and the maximum marked (thesis Fig. 6.1).", fitted[mid].0, freq / 1e3) });
    }
    // −6 dB contours per instant (Fig. 6.8).
    let panels = fitted
        .iter()
        .zip(gains)
        .map(|((frame, _, _), g)| ContourPanel {
            label: format!("instant {frame}"),
            maps: freqs
                .iter()
                .enumerate()
                .map(|(fi, &fr)| FrequencyMap {
                    frequency_hz: fr,
                    gain_db: gain_db(&g[fi * n..(fi + 1) * n]),
                })
                .collect(),
        })
        .collect();
    let f = crate::figures::map::contour_panels(
        &ContourPanelsData {
            grid,
            level_db: Some(-6.0),
            panels,
            title: Some("−6 dB contours, 60 (blue) to 80 kHz (red)".into()),
        },
        &dir.join("contours"),
    )?;
    figs.push(FigureRef { path: f.png, caption: "−6 dB contours of all frequencies, blue (low) to red (high), one panel per instant (thesis Fig. 6.8).".into() });
    // Sensitivities over the cycle (Fig. 6.6).
    let series = vec![SensitivitySeries {
        label: "mean over frequency".into(),
        mainlobe: rows.iter().map(|r| Some(r.mainlobe_sensitivity)).collect(),
        sidelobe: rows.iter().map(|r| Some(r.sidelobe_sensitivity)).collect(),
    }];
    let f = crate::figures::charts::sensitivity_cycle(
        &SensitivityData {
            instants: rows.iter().map(|r| r.instant as f64).collect(),
            series,
            unit: Some("sr (linear gain × solid angle)".into()),
            title: Some("Total sensitivity over the cycle".into()),
        },
        &dir.join("sensitivity"),
    )?;
    figs.push(FigureRef { path: f.png, caption: "Total sensitivity of the mainlobe and the sidelobes over the cycle, mean over frequency (thesis Fig. 6.6).".into() });
    // Overlap histograms with the KS result (Fig. 6.7).
    if let Some(k) = ks {
        let f = crate::figures::charts::overlap_histograms(
            &OverlapData {
                mainlobe: ml.to_vec(),
                sidelobe: sl.to_vec(),
                ks: Ks {
                    statistic: k.statistic,
                    pvalue: k.pvalue,
                },
                bins: None,
                title: Some("Mean beam overlap: mainlobe vs dominant sidelobe".into()),
            },
            &dir.join("overlaps"),
        )?;
        figs.push(FigureRef { path: f.png, caption: "Histograms of the mean adjacent-frequency overlap of the mainlobe and of the dominant sidelobe, with the two-sample KS test (thesis Fig. 6.7).".into() });
    }
    // Fitted shapes over the cycle (Fig. 4.4): the boundary of the hex mesh.
    let mesh = &ph.mesh;
    let quads = deform::surface::boundary_triangles(mesh, |_| true);
    let instants = fitted
        .iter()
        .map(|(frame, _, nodes)| ShapeInstant {
            label: format!("instant {frame}"),
            vertices: quads.nodes.iter().map(|&v| nodes[v]).collect(),
        })
        .collect();
    let f = crate::figures::raster::shapes_cycle(
        &ShapesData {
            triangles: quads.surface.triangles.clone(),
            instants,
            view: None,
            columns: None,
            title: Some("Fitted shapes over the cycle".into()),
        },
        &dir.join("shapes"),
    )?;
    figs.push(FigureRef {
        path: f.png,
        caption: "The fitted ear shape at every instant of the cycle (thesis Fig. 4.4).".into(),
    });
    Ok(figs)
}
