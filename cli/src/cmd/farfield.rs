//! `pinna farfield`: re-evaluate a stored solution (`pinna beampattern --keep-farfield`)
//! on a new direction grid, without solving again; and the direction grids that
//! `pinna beampattern` and `pinna farfield` share.
//!
//! Glue only: the grid comes from `lobes` (HEALPix NESTED centres), a SOFA file's
//! positions (`acoustics::sofa::read_sofa_directions`) or the az/el steps of
//! `--dir-step`, and is handed to `acoustics` as a plain list of `[azimuth, elevation]`
//! in radians (acoustics does not depend on lobes). The stored far field is read with
//! `acoustics::solution::read_solution` (every size checked against the memory budget
//! first) and evaluated with `FarField::eval_many`; the output is written as
//! `pinna beampattern` writes it (SOFA if `--out` ends in `.sofa`, else plain HDF5).

use anyhow::{bail, Context, Result};
use std::path::PathBuf;

/// Largest `--healpix` nside: 12 × 1024² ≈ 12.6 M directions.
pub const MAX_NSIDE: usize = 1024;

/// The direction grid: one of `--dir-step`, `--healpix`, `--grid-from`.
#[derive(clap::Args, Clone, Debug, Default)]
#[group(id = "grid", multiple = false)]
pub struct GridArgs {
    /// Azimuth/elevation grid step, degrees (0 < D ≤ 90): azimuth −180° to 180° − D,
    /// elevation −90° to 90°, both in steps of D (`--dir-step 1`: 360 × 181 = 65 160
    /// directions). `pinna beampattern` uses 10 when no grid is given.
    #[arg(long)]
    pub dir_step: Option<f64>,
    /// HEALPix grid of this nside (a power of two, 1 to 1024): the 12·nside² pixel
    /// centres in NESTED order (equal solid angles; `pinna lobes` recognises the grid).
    #[arg(long, value_name = "NSIDE")]
    pub healpix: Option<usize>,
    /// The directions of a measured grid in a SOFA file: `SourcePosition` (a receiver
    /// measurement: loudspeakers around the ear), or `ReceiverPosition` for a
    /// FreeFieldDirectivityTF file (pinna's own output); spherical (degree, degree,
    /// metre) or cartesian (metre) per the variable's `Type`/`Units` attributes.
    #[arg(long, value_name = "FILE.sofa")]
    pub grid_from: Option<PathBuf>,
}

impl GridArgs {
    /// Whether a grid option was given.
    pub fn given(&self) -> bool {
        self.dir_step.is_some() || self.healpix.is_some() || self.grid_from.is_some()
    }

    /// Checks the options without building anything big (before a long solve).
    pub fn validate(&self) -> Result<()> {
        if let Some(step) = self.dir_step {
            if !(step > 0.0 && step <= 90.0) {
                bail!("--dir-step {step}: expected 0 < D ≤ 90 degrees");
            }
        }
        if let Some(n) = self.healpix {
            if n == 0 || !n.is_power_of_two() || n > MAX_NSIDE {
                bail!(
                    "--healpix {n}: expected an nside that is a power of two from 1 to {MAX_NSIDE}"
                );
            }
        }
        Ok(())
    }

    /// The directions, `[azimuth, elevation]` in radians, and a JSON description of the
    /// grid; `--dir-step default_step` when no option was given.
    pub fn directions(&self, default_step: f64) -> Result<(Vec<[f64; 2]>, serde_json::Value)> {
        self.validate()?;
        if let Some(n) = self.healpix {
            let g = lobes::healpix::HealpixGrid::new(n)
                .map_err(|e| anyhow::anyhow!("--healpix {n}: {e}"))?;
            let dirs: Vec<[f64; 2]> = (0..12 * n * n)
                .map(|i| {
                    let d = lobes::grid::SphericalGrid::centre(&g, i);
                    [d.az, d.el]
                })
                .collect();
            let n_dirs = dirs.len();
            return Ok((
                dirs,
                serde_json::json!({"kind": "healpix", "nside": n, "order": "nested", "directions": n_dirs}),
            ));
        }
        if let Some(path) = &self.grid_from {
            let budget = deform::limits::MemoryBudget::default().bytes;
            let g = acoustics::sofa::read_sofa_directions(path, budget)
                .with_context(|| format!("--grid-from {}", path.display()))?;
            let n_dirs = g.directions_rad.len();
            return Ok((
                g.directions_rad,
                serde_json::json!({"kind": "sofa", "file": path, "variable": g.variable,
                    "conventions": g.conventions, "directions": n_dirs}),
            ));
        }
        let step = self.dir_step.unwrap_or(default_step);
        let dirs = azel_directions(step);
        let n_dirs = dirs.len();
        Ok((
            dirs,
            serde_json::json!({"kind": "azel", "step_deg": step, "directions": n_dirs}),
        ))
    }
}

/// The `--dir-step` grid: elevation rows −90° … 90° (outer), azimuth −180° … 180° − D
/// (inner), radians.
pub fn azel_directions(step: f64) -> Vec<[f64; 2]> {
    let ne = (180.0 / step + 1e-9).floor() as usize;
    let na = (360.0 / step + 1e-9).floor() as usize;
    let mut dirs = Vec::with_capacity((ne + 1) * na);
    for ie in 0..=ne {
        let el = -90.0 + ie as f64 * step;
        for ia in 0..na {
            let az = -180.0 + ia as f64 * step;
            dirs.push([az.to_radians(), el.to_radians()]);
        }
    }
    dirs
}

/// Re-evaluate a stored solution's far field on a new direction grid (no solve).
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  pinna beampattern --shape frame012.h5 --source 0.001,0.002,-0.003 --keep-farfield --out frame012.h5\n  pinna farfield --solution frame012.h5 --dir-step 1 --out frame012-1deg.sofa\n  pinna farfield --solution frame012.h5 --healpix 64 --out frame012-hp64.h5\n  pinna farfield --solution frame012.h5 --grid-from measured.sofa --out frame012-measured.sofa"
)]
pub struct Args {
    /// A solution file of `pinna beampattern --keep-farfield` (plain HDF5 with the
    /// `/farfield` group).
    #[arg(long)]
    pub solution: PathBuf,
    #[command(flatten)]
    pub grid: GridArgs,
    /// Output file (`.sofa`: SOFA FreeFieldDirectivityTF; otherwise plain HDF5), the
    /// formats of `pinna beampattern`.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub quiet: crate::pipeline::progress::QuietArg,
    /// Print a JSON report (grid, frequencies, points, seconds) on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Runs the subcommand.
pub fn run(a: Args) -> Result<()> {
    let t0 = std::time::Instant::now();
    if !a.grid.given() {
        bail!("expected one of --dir-step, --healpix, --grid-from (the new direction grid)");
    }
    a.grid.validate()?;
    crate::output::check_writable_target("--out", &a.out)?;
    let report = a.quiet.progress();
    let (dirs, grid_json) = a.grid.directions(10.0)?;
    let budget = deform::limits::MemoryBudget::default().bytes;
    let t_read = std::time::Instant::now();
    let sol = acoustics::solution::read_solution(&a.solution, budget)
        .with_context(|| format!("--solution {} (no output written)", a.solution.display()))?;
    let read_seconds = t_read.elapsed().as_secs_f64();
    let points: Vec<usize> = sol.farfields.iter().map(|f| f.len()).collect();
    report.line(format!(
        "{}: {} frequencies, {} far-field points; evaluating {} directions",
        a.solution.display(),
        sol.farfields.len(),
        points.iter().sum::<usize>(),
        dirs.len()
    ));
    let t_eval = std::time::Instant::now();
    let bp = sol.evaluate(&dirs);
    let eval_seconds = t_eval.elapsed().as_secs_f64();
    let is_sofa = a
        .out
        .extension()
        .map(|e| e.eq_ignore_ascii_case("sofa"))
        .unwrap_or(false);
    if is_sofa {
        let mut meta = acoustics::sofa::SofaMetadata::default();
        if !sol.source_type.is_empty() {
            meta.source_type = sol.source_type.clone();
        }
        acoustics::sofa::write_sofa(&a.out, &bp, &meta)
            .with_context(|| format!("writing {}", a.out.display()))?;
    } else {
        acoustics::sofa::write_hdf5(&a.out, &bp)
            .with_context(|| format!("writing {}", a.out.display()))?;
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "solution": a.solution, "out": a.out, "grid": grid_json,
                "frequencies_hz": bp.frequencies_hz, "farfield_points": points,
                "read_seconds": read_seconds, "eval_seconds": eval_seconds,
                "total_seconds": t0.elapsed().as_secs_f64()}))?
        );
    } else {
        report.line(format!(
            "wrote {} ({} directions × {} frequencies; read {:.2} s, evaluated {:.2} s)",
            a.out.display(),
            dirs.len(),
            bp.frequencies_hz.len(),
            read_seconds,
            eval_seconds
        ));
    }
    Ok(())
}
