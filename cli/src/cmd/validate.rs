//! `pinna validate baffle`: FEM beampatterns of the analytic validation cases (baffled
//! piston, monopole outside a rigid sphere, vibrating cap on a rigid sphere) against
//! their series (`validation::analytic`). Glue only: the FEM set-up is
//! `acoustics::cases`, the series `validation::analytic`.

use anyhow::{bail, Context, Result};
use std::f64::consts::PI;

use acoustics::cases::{
    mainlobe_direction, rms_db_error, run_case, Case, CaseSettings, DEFAULT_PPW,
};
use validation::analytic;

/// Validate the Helmholtz FEM against analytic cases.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub what: What,
}

/// What to validate.
#[derive(clap::Subcommand)]
pub enum What {
    /// Baffle/sphere far-field patterns vs analytic series.
    Baffle(BaffleArgs),
}

/// The validation case.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum CaseName {
    /// Circular piston in an infinite rigid baffle (polar angle from its normal).
    Piston,
    /// Monopole on the +z axis at r0 = param·a outside a rigid sphere.
    SphereMonopole,
    /// Polar cap (half-angle param, degrees) vibrating on a rigid sphere.
    SphereCap,
}

/// `pinna validate baffle` arguments.
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  pinna validate baffle --case piston --ka 8 --json\n  pinna validate baffle --case sphere-monopole --ka 6 --param 1.1 --ppw 15\n  pinna validate baffle --case sphere-cap --ka 4 --param 15 --analytic-only"
)]
pub struct BaffleArgs {
    /// Case.
    #[arg(long, value_enum)]
    pub case: CaseName,
    /// Non-dimensional frequency k·a (a: piston or sphere radius), > 0.
    #[arg(long)]
    pub ka: f64,
    /// r0/a for sphere-monopole (default 1.1), cap half-angle in degrees for sphere-cap
    /// (default 15); unused for the piston.
    #[arg(long)]
    pub param: Option<f64>,
    /// Grid nodes per wavelength, exactly (default: the crate's default resolution, 15
    /// nodes per wavelength and, for sphere-monopole, h ≤ r0 − a).
    #[arg(long)]
    pub ppw: Option<f64>,
    /// Print only the analytic pattern (no FEM solve).
    #[arg(long)]
    pub analytic_only: bool,
    /// No progress on stderr (also implied by --json).
    #[arg(long)]
    pub quiet: bool,
    /// Polar step, degrees (0:D:180, piston 0:D:90).
    #[arg(long, default_value_t = 5.0)]
    pub polar_step: f64,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    match args.what {
        What::Baffle(a) => baffle(a),
    }
}

fn finite_db(v: Vec<f64>) -> Vec<f64> {
    v.into_iter()
        .map(|g| if g.is_finite() { g } else { -300.0 })
        .collect()
}

fn baffle(a: BaffleArgs) -> Result<()> {
    // validate arguments first
    if !(a.ka > 0.0 && a.ka.is_finite()) {
        bail!("--ka {}: expected a positive number", a.ka);
    }
    if !(a.polar_step > 0.0 && a.polar_step <= 90.0) {
        bail!("--polar-step {}: expected 0 < D ≤ 90 degrees", a.polar_step);
    }
    if let Some(p) = a.ppw {
        if !(p >= 3.0 && p.is_finite()) {
            bail!("--ppw {p}: expected at least 3 nodes per wavelength");
        }
    }
    let (name, param, case) = match a.case {
        CaseName::Piston => ("piston", None, Case::Piston),
        CaseName::SphereMonopole => {
            let p = a.param.unwrap_or(1.1);
            if !(p > 1.0) {
                bail!("--param {p}: r0/a must exceed 1 (the monopole must be outside the sphere)");
            }
            (
                "sphere-monopole",
                Some(p),
                Case::SphereMonopole { r0_over_a: p },
            )
        }
        CaseName::SphereCap => {
            let p = a.param.unwrap_or(15.0);
            if !(p > 0.0 && p <= 180.0) {
                bail!("--param {p}: cap half-angle must be in (0, 180] degrees");
            }
            (
                "sphere-cap",
                Some(p),
                Case::SphereCap {
                    half_angle_rad: p.to_radians(),
                },
            )
        }
    };
    let top = if matches!(case, Case::Piston) {
        90.0
    } else {
        180.0
    };
    let steps = (top / a.polar_step + 1e-9).floor() as usize;
    let polar_deg: Vec<f64> = (0..=steps).map(|i| i as f64 * a.polar_step).collect();
    let polar_rad: Vec<f64> = polar_deg.iter().map(|d| d * PI / 180.0).collect();
    let analytic_mag: Vec<f64> = polar_rad
        .iter()
        .map(|&t| match case {
            Case::Piston => analytic::piston_far_field(a.ka, t).abs(),
            Case::SphereMonopole { r0_over_a } => {
                analytic::sphere_monopole_far_field(a.ka, r0_over_a, t).norm()
            }
            Case::SphereCap { half_angle_rad } => {
                analytic::sphere_cap_far_field(a.ka, half_angle_rad, t).norm()
            }
        })
        .collect();
    let analytic_db = finite_db(analytic::gain_db_normalised(&analytic_mag));
    let mut out = serde_json::Map::new();
    out.insert("case".into(), name.into());
    out.insert("ka".into(), a.ka.into());
    out.insert(
        "param".into(),
        param
            .map(serde_json::Value::from)
            .unwrap_or(serde_json::Value::Null),
    );
    out.insert("polar_deg".into(), polar_deg.clone().into());
    out.insert("analytic_db".into(), analytic_db.clone().into());
    let mut fem_db = None;
    if !a.analytic_only {
        let settings = CaseSettings {
            ppw: a.ppw.unwrap_or(DEFAULT_PPW),
            // the default resolution also resolves the monopole's standoff; --ppw is pure
            resolve_standoff: a.ppw.is_none(),
            ..Default::default()
        };
        let quiet = a.json || a.quiet;
        let mut progress = |it: usize, r: f64| {
            if !quiet && it.is_multiple_of(10) {
                eprintln!("  iteration {it:4}  residual {r:.3e}");
            }
        };
        let res = run_case(case, a.ka, &polar_rad, &settings, &mut progress)
            .with_context(|| format!("FEM solve of {name} at ka = {}", a.ka))?;
        let mag: Vec<f64> = res.far_field.iter().map(|v| v.norm()).collect();
        let fdb = finite_db(analytic::gain_db_normalised(&mag));
        let rms = rms_db_error(&analytic_db, &fdb, -20.0);
        let ml =
            mainlobe_direction(&polar_deg, &fdb) - mainlobe_direction(&polar_deg, &analytic_db);
        out.insert("fem_db".into(), fdb.clone().into());
        out.insert("rms_db_error".into(), rms.into());
        out.insert("mainlobe_error_deg".into(), ml.abs().into());
        out.insert("unknowns".into(), res.info.unknowns.into());
        out.insert("iterations".into(), res.info.iterations.into());
        out.insert("seconds".into(), res.seconds.into());
        fem_db = Some((fdb, rms, ml, res));
    }
    if a.json {
        println!("{}", serde_json::Value::Object(out));
        return Ok(());
    }
    println!("{name}  ka = {}  param = {:?}", a.ka, param);
    match &fem_db {
        None => {
            println!("{:>8} {:>12}", "polar°", "analytic dB");
            for (d, g) in polar_deg.iter().zip(&analytic_db) {
                println!("{d:8.1} {g:12.3}");
            }
        }
        Some((fdb, rms, ml, res)) => {
            println!("{:>8} {:>12} {:>10}", "polar°", "analytic dB", "FEM dB");
            for ((d, g), f) in polar_deg.iter().zip(&analytic_db).zip(fdb) {
                println!("{d:8.1} {g:12.3} {f:10.3}");
            }
            println!(
                "RMS error (gain > −20 dB) {rms:.3} dB, mainlobe error {:.2}°, {} unknowns on {:?} cells, {} iterations, {:.1} s",
                ml.abs(),
                res.info.unknowns,
                res.cells,
                res.info.iterations,
                res.seconds
            );
        }
    }
    Ok(())
}
