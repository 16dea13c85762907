//! `pinna demo`: the whole pipeline on the built-in synthetic phantom.
//!
//! 1. phantom (CT volume, rig, observations, ground truth) → `phantom/`;
//! 2. per frame: triangulate the observed landmarks, register the CT landmarks to the
//!    upright frame 0 (Kabsch), displacements D in the CT frame (thesis A.1);
//!    landmark-space fit over a 64-value θ sweep, surface stretching energy of the pinna
//!    above the antitragus, θ by the 25 % rule (thesis ch. 4) → `shapes/` (or, with
//!    `--theta joint`, the joint fit of the cycle with the weighted registration);
//! 3. per frame: receiver beampattern at 60:5:80 kHz (Helmholtz FEM, monopole at the
//!    ear-canal point moved with the fitted shape) → `beampatterns/*.sofa`;
//! 4. lobes, sensitivities and adjacent-frequency overlaps per frame; KS test of the
//!    mainlobe vs sidelobe mean overlaps over the cycle → `summary.json`.
//!
//! The demo writes `DIR/cycle.toml` for its phantom and runs exactly what
//! `pinna cycle --config DIR/cycle.toml` runs (so a rerun resumes), with the ground
//! truth scoring every fit. Glue only: every number comes from the library crates.

use crate::pipeline::acoustic::{VALIDATED_MAX_SPACING_M, VALIDATED_PPW};
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::time::Instant;
use validation::phantom::{self, PhantomParams};

/// How the demo chooses each instant's regularisation (`--theta`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DemoTheta {
    /// The thesis's rule: θ per instant by the 25 % threshold on the stretching energy
    /// (thesis ch. 4), landmarks registered by Kabsch (thesis 3.1.3).
    Thesis,
    /// The joint fit of the cycle (`deform::fit::joint`: the stereo covariances, a
    /// temporal prior, the weights by the evidence) with the covariance-weighted
    /// registration: the rule that measured closest to the truth (BENCHMARKS.md).
    Joint,
}

impl DemoTheta {
    /// The `[fit]` keys of `cycle.toml` that select the rule.
    fn fit_keys(self) -> &'static str {
        match self {
            DemoTheta::Thesis => "theta = \"auto\"\nregistration = \"kabsch\"",
            DemoTheta::Joint => "theta = \"joint\"\nregistration = \"weighted\"",
        }
    }
}

/// `--quick`'s resolution: enough for the pipeline to run in minutes, not validated.
const QUICK_PPW: f64 = 4.0;

/// Run the whole pipeline on the synthetic phantom: phantom → fitted shapes →
/// beampatterns → lobes → statistics → summary.
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  pinna demo                      # default: 0.3 mm phantom, validated grid (18 nodes/λ, ≤ 0.25 mm), 45 solves: 8.7 min on 2 cores in a fast phase of the machine, ≈ 9–15 min (measured; 21 nodes/λ right after: 10.4)\n  pinna demo --quick              # 4 nodes/λ: minutes, beampatterns NOT validated\n  pinna demo --out demo-out --full  # 0.1 mm phantom: 10.7 min (measured), 8.8 GB\n  pinna demo --voxel-mm 0.4 --ppw 4 --instants 3 --dir-step 15   # seconds, for a smoke test"
)]
pub struct Args {
    /// Output folder.
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Full size: the 0.1 mm phantom (10.7 min and 8.8 GB on 2 cores, measured).
    #[arg(long)]
    pub full: bool,
    /// A quick look: 4 nodes per wavelength, minutes instead of 9–15; the
    /// beampatterns are then not validated (said on stderr, in summary.json and the report).
    #[arg(long, conflicts_with = "ppw")]
    pub quick: bool,
    /// Phantom voxel edge, mm (default 0.3; 0.1 with --full).
    #[arg(long)]
    pub voxel_mm: Option<f64>,
    /// Acoustic grid nodes per wavelength of each frequency, λ_f/ppw (default: the
    /// resolution validated on ear geometry with the cut boundary, 18 nodes/λ with the
    /// spacing capped at 0.25 mm, i.e. 0.25 mm up to 76 kHz; 4 with --quick).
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
    /// θ rule of the fits: `thesis` (the 25 % rule, the thesis's method) or `joint`
    /// (the joint fit of the cycle from the stereo noise model: closer to the truth and
    /// without the ≈ 0.2 mm landmark dimples of the 25 % rule; BENCHMARKS.md).
    #[arg(long, value_enum, default_value_t = DemoTheta::Thesis)]
    pub theta: DemoTheta,
    #[command(flatten)]
    pub run: super::FolderRunArgs,
    /// Print summary.json on stdout.
    #[arg(long)]
    pub json: bool,
}

fn parse_freqs(text: &str) -> Result<Vec<f64>> {
    let freqs: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .context("--freqs: expected a comma list of frequencies in Hz")?;
    if freqs.len() < 2 || freqs.iter().any(|f| !(*f > 0.0)) {
        bail!(
            "--freqs: need at least two positive frequencies (overlaps are between adjacent ones)"
        );
    }
    for &f in &freqs {
        if !(1e3..=5e5).contains(&f) {
            let hint = if (1.0..=500.0).contains(&f) {
                format!(
                    ": that looks like kHz; --freqs is in Hz (write {})",
                    f * 1e3
                )
            } else {
                String::new()
            };
            bail!("--freqs {text}: {f} Hz is outside 1–500 kHz{hint}");
        }
    }
    Ok(freqs)
}

/// The `cycle.toml` the demo runs (and leaves in DIR as an example for `pinna cycle`).
fn cycle_toml(
    params: &PhantomParams,
    freqs_hz: &[f64],
    ppw: Option<f64>,
    dir_step: f64,
    voxel_mm: f64,
    theta: DemoTheta,
) -> String {
    let canal = params.shape.ear_canal().map(|x| x * 1e3);
    let khz: Vec<String> = freqs_hz.iter().map(|f| format!("{}", f / 1e3)).collect();
    let resolution = ppw.map_or_else(
        || {
            format!(
                "# the default grid, validated on ear geometry: {VALIDATED_PPW} nodes/λ with the spacing\n# capped at {:.3} mm (it binds below 76 kHz); or nodes_per_wavelength = …",
                VALIDATED_MAX_SPACING_M * 1e3
            )
        },
        |p| format!("nodes_per_wavelength = {p}"),
    );
    format!(
        r#"# Written by `pinna demo` ({voxel_mm} mm phantom). Rerun with: pinna cycle --config cycle.toml
# Paths are relative to this file's folder.

[input]
ct = "phantom/ct.h5"
calibration = "phantom/calibration.json"
observations = "phantom/observations.csv"
correspondence = "phantom/correspondence.csv"
truth = "phantom/truth.h5"
ear_canal_mm = [{}, {}, {}]

[fit]
{}
measure = "energy"
weighting = "identity"
threshold = 0.25
# The phantom's antitragus top is known; "auto" runs the plane sweep of thesis A.3.3.
antitragus_top_mm = {}

[acoustics]
frequencies_khz = [{}]
{resolution}
direction_step_deg = {dir_step}

[lobes]
# D of the total sensitivity (thesis eq. 6.1): amplitude |p| or power |p|².
directivity = "amplitude"
# Strong sidelobes: mean T_SL ≥ strong_ratio × mean T_ML (thesis: three times).
strong_ratio = 3.0
# Shapes of the KS test: strong_sidelobes (the thesis) or with_sidelobe.
ks_sample = "strong_sidelobes"

[output]
dir = "."
"#,
        canal[0],
        canal[1],
        canal[2],
        theta.fit_keys(),
        params.shape.antitragus_top_m * 1e3,
        khz.join(", ")
    )
}

pub fn run(args: Args) -> Result<()> {
    let t_start = Instant::now();
    let voxel_mm = args.voxel_mm.unwrap_or(if args.full { 0.1 } else { 0.3 });
    // None: the validated default rule of [acoustics] (18 nodes/λ, spacing capped)
    let ppw = args.ppw.or(args.quick.then_some(QUICK_PPW));
    let freqs = parse_freqs(&args.freqs)?;
    super::phantom::check_voxel_mm("--voxel-mm", voxel_mm)?;
    if let Some(ppw) = ppw.filter(|p| !(*p >= 3.0)) {
        bail!("--ppw: expected at least 3 nodes per wavelength, got {ppw}");
    }
    if args.instants < 2 {
        bail!("--instants: expected at least 2, got {}", args.instants);
    }
    // The [acoustics] the demo will write, checked before anything is written, with
    // the message naming the flags the user gave (not a key of a file they never wrote).
    let section = crate::pipeline::config::AcousticsSection {
        frequencies_khz: freqs.iter().map(|f| f / 1e3).collect(),
        nodes_per_wavelength: ppw,
        direction_step_deg: args.dir_step,
        ..Default::default()
    };
    crate::pipeline::config::check_acoustics(&section, std::path::Path::new("pinna demo"))
        .map_err(|e| {
            let msg = format!("{e:#}")
                .replace("acoustics.frequencies_khz", "--freqs (in kHz)")
                .replace("acoustics.nodes_per_wavelength", "--ppw")
                .replace("acoustics.direction_step_deg", "--dir-step");
            anyhow::anyhow!(msg)
        })?;
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let progress = args.run.quiet.progress();
    // The folder's lock before the phantom is written: a second demo on it must not
    // rewrite the inputs of the one running (the run below takes the same lock again).
    let _lock = crate::pipeline::lock::FolderLock::acquire_waiting(
        out,
        &crate::pipeline::lock::lock_name(None),
        args.run.wait_lock.get(),
        &progress,
    )?;

    progress.line(format!("[1/3] phantom at {voxel_mm} mm"));
    let params = PhantomParams {
        voxel_size_m: voxel_mm * 1e-3,
        seed: args.seed,
        instants: args.instants,
        ..PhantomParams::default()
    };
    let ph = phantom::generate(&params)?;
    phantom::output::write(&ph, &out.join("phantom"))?;
    let config = out.join("cycle.toml");
    crate::output::write_bytes_atomic(
        &config,
        cycle_toml(&params, &freqs, ppw, args.dir_step, voxel_mm, args.theta).as_bytes(),
    )?;
    let (job, lobes) = crate::pipeline::config::load_cycle_with_lobes(&config)?;
    super::cycle::preflight(&job)?;

    progress.line(format!(
        "[2/3] fit and beampatterns: {} instants × {} frequencies ({} mesh nodes)",
        args.instants,
        freqs.len(),
        ph.mesh.node_count()
    ));
    progress.line("[3/3] then lobes, statistics, figures and the report");
    let result = super::cycle::run_job(
        &job,
        &lobes,
        Some("pinna demo: synthetic phantom cycle"),
        args.run.wait_lock.get(),
        &progress,
    )?;
    super::cycle::print_result(
        &result,
        args.json,
        &format!("pinna demo → {}", out.display()),
    )?;
    if !args.json {
        println!("  time: {:.1} s", t_start.elapsed().as_secs_f64());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::config::{check_fit, PipelineFile, Registration, ThetaRule};

    /// The `cycle.toml` of each `--theta` parses, passes the config checks, and selects
    /// the rule and registration it names.
    #[test]
    fn each_theta_choice_writes_its_fit_section() {
        let params = PhantomParams::default();
        for (choice, rule, registration) in [
            (DemoTheta::Thesis, ThetaRule::Auto, Registration::Kabsch),
            (DemoTheta::Joint, ThetaRule::Joint, Registration::Weighted),
        ] {
            let text = cycle_toml(&params, &[60e3, 80e3], Some(21.0), 5.0, 0.3, choice);
            let file: PipelineFile = toml::from_str(&text).unwrap();
            let fit = check_fit(&file.fit, std::path::Path::new("cycle.toml")).unwrap();
            assert_eq!(fit.theta, rule, "{choice:?}");
            assert_eq!(fit.registration, registration, "{choice:?}");
        }
    }

    /// Without `--ppw` the demo's `cycle.toml` names no resolution, so the cycle runs at
    /// the validated default rule; with it, the given nodes per wavelength.
    #[test]
    fn the_default_demo_runs_the_validated_rule() {
        use crate::pipeline::config::{check_acoustics, GridResolution};
        let params = PhantomParams::default();
        let path = std::path::Path::new("cycle.toml");
        let resolution = |ppw| {
            let text = cycle_toml(&params, &[60e3, 80e3], ppw, 5.0, 0.3, DemoTheta::Thesis);
            let file: PipelineFile = toml::from_str(&text).unwrap();
            check_acoustics(&file.acoustics, path).unwrap()
        };
        let a = resolution(None);
        assert!(matches!(
            a.resolution,
            GridResolution::NodesPerWavelengthCapped { .. }
        ));
        assert!(crate::pipeline::acoustic::job_resolution_check(&a).validated_on_ear_geometry);
        assert_eq!(
            resolution(Some(4.0)).resolution,
            GridResolution::NodesPerWavelength(4.0)
        );
    }
}
