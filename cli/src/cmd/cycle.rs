//! `pinna cycle --config cycle.toml`: the whole pipeline on one recorded cycle, resumable.

use crate::pipeline::config::Job;
use crate::pipeline::lock::LockWait;
use crate::pipeline::progress::Progress;
use crate::pipeline::{collect, config, engine, estimate, inputs};
use anyhow::Result;
use std::path::PathBuf;

/// End-to-end cycle analysis of one recorded ear movement (see `pinna demo` for a
/// complete example config in DIR/cycle.toml).
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  pinna cycle --config cycle.toml --dry-run   # plan, estimated time and memory\n  pinna cycle --config cycle.toml            # run; rerun after a kill to resume\n\nThe config's keys, units and defaults: see README.md (\"pinna cycle\").\nExit codes: 0 done, 1 bad input or a failed step (nothing half-written is kept), 2 usage."
)]
pub struct Args {
    /// The cycle's TOML config (paths in it are relative to its folder).
    #[arg(long)]
    pub config: PathBuf,
    /// Print the plan (tasks, what is already done) and the estimated time and memory.
    #[arg(long)]
    pub dry_run: bool,
    /// Skip the figures and report.html.
    #[arg(long)]
    pub no_figures: bool,
    #[command(flatten)]
    pub run: super::FolderRunArgs,
    /// Print summary.json (or, with --dry-run, the estimate) on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Every check the run makes before its first computation, shared by `--dry-run` and
/// the run itself (and `pinna batch`, `pinna demo`): CT volume and dots, ear-canal
/// point, correspondence table, calibration, observations (pixels inside the images),
/// `[fit]` against the data (reference frame, antitragus height), the ground truth's
/// shape, and one solve's memory against the budget. A run that passes it fails only
/// on I/O or numerical grounds.
pub fn preflight(job: &Job) -> Result<()> {
    preflight_checks(job, true)
}

/// The fit's share of [`preflight`] (`pinna fit`: no ear-canal point, no solves).
pub fn preflight_fit(job: &Job) -> Result<()> {
    preflight_checks(job, false)
}

fn preflight_checks(job: &Job, acoustics: bool) -> Result<()> {
    for c in &job.cycles {
        // Volume and dots only: the mesh is built when a fit runs.
        let (volume, landmarks) = inputs::read_ct(&c.ct)?;
        if acoustics {
            inputs::check_ear_canal(&volume, c)?;
        }
        let correspondence = inputs::read_correspondence(&c.correspondence, landmarks.len())?;
        let rig = inputs::read_rig(c)?;
        let (frames, tracks) = inputs::check_observations(c, &rig)?;
        if tracks.format != deform::stereo::tracks::TrackFormat::Pinna || tracks.dropped_total() > 0
        {
            eprintln!("{}", inputs::tracks_summary(&c.observations, &tracks));
        }
        inputs::check_fit_against_data(&job.fit, c, &volume, &frames, &correspondence)?;
        if let Some(t) = &c.truth {
            inputs::check_truth(t, &frames, volume.solid_corner_count())?;
        }
        if acoustics {
            crate::pipeline::acoustic::check_solve_memory(&volume, c, &job.acoustics)?;
        }
    }
    Ok(())
}

/// Runs a single-cycle job to the end and collects it (shared with `pinna demo`).
pub fn run_job(
    job: &Job,
    lobes: &config::LobeSettings,
    title: Option<&str>,
    wait: LockWait,
    progress: &Progress,
) -> Result<collect::CycleResult> {
    let plan = engine::plan(job)?;
    let report = engine::run(job, &plan, engine::Shard::all(), wait, progress)?;
    progress.line(format!(
        "tasks: {} fits run, {} reused; {} solves run, {} reused",
        report.fits_run, report.fits_reused, report.solves_run, report.solves_reused
    ));
    progress.line("collecting: lobes, statistics, figures");
    collect::collect_cycle(job, &plan, 0, lobes, title)
}

/// Prints the per-instant table of a collected cycle.
fn print_table(result: &collect::CycleResult) {
    println!("  instant  θ          RMS mm  T_ML      T_SL      O_ML   O_SL   truth mm");
    for r in &result.summary.instants {
        println!(
            "  {:>7}  {:<9.3e}  {:>6.3}  {:<8.4}  {:<8.4}  {:.3}  {:.3}  {}",
            r.instant,
            r.theta,
            r.rms_landmarks_m * 1e3,
            r.mainlobe_sensitivity,
            r.sidelobe_sensitivity,
            r.mainlobe_overlap,
            r.sidelobe_overlap,
            r.truth_rms_m
                .map_or("-".to_string(), |t| format!("{:.3}", t * 1e3))
        );
    }
    for s in &result.summary.skipped_frames {
        println!("  frame {} skipped: {}", s.frame, s.reason);
    }
    if let Some(k) = &result.ks.result {
        println!(
            "  KS mainlobe vs sidelobe overlap: D = {:.3}, p = {:.3e}",
            k.statistic, k.pvalue
        );
    }
    println!("  {}", result.ks.describe());
}

pub fn run(args: Args) -> Result<()> {
    let (job, lobes) = config::load_cycle_with_lobes(&args.config)?;
    let progress = args.run.quiet.progress();
    preflight(&job)?;
    if args.dry_run {
        let plan = engine::plan(&job)?;
        let est = estimate::estimate(&job, &plan)?;
        if args.json {
            println!(
                "{}",
                serde_json::to_string_pretty(&serde_json::json!({"plan": plan, "estimate": est}))?
            );
        } else {
            println!(
                "plan: {} tasks ({} shapes × (1 fit + {} frequencies)) → {}",
                plan.tasks.len(),
                plan.shapes,
                job.acoustics.frequencies_hz.len(),
                job.out.display()
            );
            println!("{}", estimate::describe(&est));
        }
        return Ok(());
    }
    let title = format!("pinna cycle: {}", args.config.display());
    let result = run_job(
        &job,
        &lobes,
        (!args.no_figures).then_some(title.as_str()),
        args.run.wait_lock.get(),
        &progress,
    )?;
    print_result(
        &result,
        args.json,
        &format!("pinna cycle → {}", job.out.display()),
    )
}

/// Prints a collected cycle: its summary as JSON, or `heading` and the per-instant table.
pub fn print_result(result: &collect::CycleResult, json: bool, heading: &str) -> Result<()> {
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&result.summary.to_value())?
        );
    } else {
        println!("{heading}");
        print_table(result);
    }
    Ok(())
}
