//! `pinna phantom`: generate the synthetic pinna phantom and its ground truth.

use anyhow::{Context, Result};
use std::path::PathBuf;
use std::time::Instant;
use validation::phantom::{self, PhantomParams};

/// Generate the synthetic pinna phantom (CT volume, stereo calibration, landmark
/// observations, correspondence table, ground-truth cycle).
#[derive(clap::Args)]
#[command(after_help = "Example:\n  pinna phantom --out phantom --voxel-mm 0.25 --seed 7 --json")]
pub struct Args {
    /// Output folder (created if needed; files are renamed into place when complete).
    #[arg(long)]
    pub out: PathBuf,
    /// Voxel edge in millimetres (0.1 ≈ a quarter-million tissue voxels).
    #[arg(long, default_value_t = 0.1)]
    pub voxel_mm: f64,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Pixel noise standard deviation (px).
    #[arg(long, default_value_t = 1.0)]
    pub noise_px: f64,
    /// Instants of the ground-truth cycle (frames 0 … N−1).
    #[arg(long, default_value_t = 9)]
    pub instants: usize,
    /// Bending amplitude: a factor in [0, 1] on the cycle's bending a(t) (which is 0 at
    /// the first and last instant and largest in the middle). 1 = the default bending,
    /// 0 = a rigid ear (head motion and pixel noise only); individuals of different
    /// amplitudes, e.g. 0.5, 0.75 and 1.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub deformation_scale: f64,
    /// Print one JSON object on stdout instead of the summary: `phantom.json`'s fields
    /// and `instants`, `deformation_scale`, `seconds` and `files`.
    #[arg(long)]
    pub json: bool,
}

/// What `--json` prints: `phantom.json`'s fields and what this run adds to them.
#[derive(serde::Serialize)]
struct JsonReport<'a> {
    #[serde(flatten)]
    summary: &'a phantom::output::PhantomSummary,
    instants: usize,
    deformation_scale: f64,
    seconds: Seconds,
    files: &'a phantom::output::PhantomFiles,
}

/// Wall-clock seconds of the two steps.
#[derive(serde::Serialize)]
struct Seconds {
    generate: f64,
    write: f64,
}

/// Finest phantom voxel, mm: 0.05 mm is already ≈ 10⁸ voxels and 8× the 0.1 mm mesh.
pub const MIN_VOXEL_MM: f64 = 0.05;

/// Checks a phantom voxel edge given in mm by `flag`; a value off by 10³ (metres or
/// µm) says which value was probably meant.
pub fn check_voxel_mm(flag: &str, v: f64) -> Result<()> {
    if !(v.is_finite() && (MIN_VOXEL_MM..=1.0).contains(&v)) {
        let hint = deform::limits::unit_slip(v, MIN_VOXEL_MM..=1.0, "mm")
            .map(|h| format!(": {v} mm: {h}"))
            .unwrap_or_default();
        anyhow::bail!("{flag} {v}: expected a voxel edge in [{MIN_VOXEL_MM}, 1] mm{hint}");
    }
    Ok(())
}

pub fn run(args: Args) -> Result<()> {
    check_voxel_mm("--voxel-mm", args.voxel_mm)?;
    if args.instants < 2 {
        anyhow::bail!("--instants: expected at least 2, got {}", args.instants);
    }
    let s = args.deformation_scale;
    if !(s.is_finite() && (0.0..=1.0).contains(&s)) {
        anyhow::bail!(
            "--deformation-scale {s}: expected a factor from 0 (rigid) to 1 (the default bending, the phantom's largest)"
        );
    }
    let params = PhantomParams {
        voxel_size_m: args.voxel_mm * 1e-3,
        seed: args.seed,
        noise_px: args.noise_px,
        instants: args.instants,
        deformation_scale: s,
        ..PhantomParams::default()
    };
    let t0 = Instant::now();
    let ph = phantom::generate(&params).context("generating the phantom")?;
    let t_gen = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let files = phantom::output::write(&ph, &args.out)
        .with_context(|| format!("writing the phantom into {}", args.out.display()))?;
    let t_write = t1.elapsed().as_secs_f64();
    let summary = phantom::output::PhantomSummary::of(&ph);
    if args.json {
        let out = JsonReport {
            summary: &summary,
            instants: ph.truth.amplitude.len(),
            deformation_scale: ph.params.deformation_scale,
            seconds: Seconds {
                generate: t_gen,
                write: t_write,
            },
            files: &files,
        };
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        let h = ph.volume.voxel_size_m;
        let d = ph.volume.dims;
        println!("pinna phantom → {}", args.out.display());
        println!(
            "  volume     {} × {} × {} voxels of {:.3} mm ({:.1} × {:.1} × {:.1} mm)",
            d[0],
            d[1],
            d[2],
            h * 1e3,
            d[0] as f64 * h * 1e3,
            d[1] as f64 * h * 1e3,
            d[2] as f64 * h * 1e3
        );
        println!(
            "  tissue     {} voxels ({} landmark), {:.1} mm³",
            summary.counts.tissue_voxels,
            summary.counts.landmark_voxels,
            summary.counts.tissue_voxels as f64 * h.powi(3) * 1e9
        );
        println!(
            "  mesh       {} nodes, {} hex elements",
            ph.mesh.node_count(),
            ph.mesh.element_count()
        );
        println!(
            "  landmarks  {} painted, {} found in the CT",
            ph.dots.len(),
            ph.ct_landmarks.len()
        );
        let per_frame: Vec<usize> = (0..ph.truth.amplitude.len())
            .map(|f| ph.observations.iter().filter(|o| o.frame == f).count())
            .collect();
        println!("  cycle      {} instants, tip displacement up to {:.2} mm, edge-length change ≤ {:.2} %", per_frame.len(), summary.max_tip_displacement_m * 1e3, summary.max_edge_strain * 100.0);
        println!(
            "  observed   {} rows; per frame {:?}",
            ph.observations.len(),
            per_frame
        );
        println!("  time       generate {t_gen:.2} s, write {t_write:.2} s");
        println!("  files      ct.h5 mesh.vtk calibration.json observations.csv correspondence.csv ct_landmarks.csv truth.h5 phantom.json");
    }
    Ok(())
}
