//! `pinna batch plan|run|collect|slurm`: many cycles of many individuals, sharded.
//!
//! `batch_summary.json` (written by `collect`) holds, per individual and pooled over all
//! shapes: the number of shapes, the mean mainlobe overlap (all shapes) and sidelobe
//! overlap (shapes with a sidelobe), the shapes with strong sidelobes (mean sidelobe
//! sensitivity ≥ `lobes.strong_ratio` × the mainlobe's, in `lobes.directivity`), and the
//! two-sample KS test of mainlobe vs sidelobe mean overlaps over the shapes
//! `lobes.ks_sample` selects: by default, as the thesis (6.1–6.2), only the shapes with
//! strong sidelobes, both samples from the same shapes (`ks`: see
//! `pipeline::collect`; null statistic with a `reason` below 2 shapes). `lobes` records
//! the `[lobes]` settings used.

use crate::pipeline::collect;
use crate::pipeline::config::{self, Job};
use crate::pipeline::engine::{self, Plan, Shard};
use crate::pipeline::estimate;
use crate::pipeline::progress::Progress;
use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Batch statistics over individuals.
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  pinna batch plan --config batch.toml          # task list → DIR/plan.json, with estimates\n  pinna batch run --config batch.toml --shard 0/4\n  pinna batch collect --config batch.toml       # → DIR/batch_summary.json\n  pinna batch slurm --config batch.toml --shards 4 > batch.sbatch && sbatch batch.sbatch\n\nA killed shard, rerun, repeats no finished task. Exit codes: 0 done, 1 error, 2 usage."
)]
pub struct Args {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(clap::Subcommand)]
pub enum Command {
    /// Expand individuals × cycles × instants × frequencies into DIR/plan.json.
    Plan(Common),
    /// Run the tasks of one shard (default: all), skipping finished ones.
    Run {
        #[command(flatten)]
        common: Common,
        /// Shard I/N: the shapes with index ≡ I (mod N).
        #[arg(long, default_value = "0/1")]
        shard: Shard,
        /// Memory budget for concurrent solves, GB (overrides acoustics.memory_gb).
        #[arg(long)]
        memory_gb: Option<f64>,
        #[command(flatten)]
        wait_lock: crate::pipeline::lock::WaitLockArg,
    },
    /// Merge finished tasks: per-cycle results and statistics over all shapes.
    Collect {
        #[command(flatten)]
        common: Common,
        /// Also render each cycle's figures and report.html.
        #[arg(long)]
        figures: bool,
    },
    /// Write an sbatch script: a job array over shards, then collect.
    ///
    /// The script names the config and the logs relative to the batch folder (the
    /// config's folder) and finds `pinna` on PATH or in $PINNA, so it moves with the
    /// data: submit it from the batch folder (`cd BATCH && sbatch batch.sbatch`, or
    /// `sbatch --chdir BATCH`). Time and memory per array task come from the dry-run
    /// estimates unless given.
    Slurm {
        #[command(flatten)]
        common: Common,
        /// Number of shards (array tasks).
        #[arg(long)]
        shards: usize,
        /// Wall-time limit per array task, HH:MM:SS (default: 3 × the slowest shard's
        /// estimate + 10 min).
        #[arg(long)]
        time: Option<String>,
        /// CPUs per array task (the shard's threads).
        #[arg(long, default_value_t = 8)]
        cpus: usize,
        /// Memory per array task, GB (default: 1.5 × the estimated peak + 1 GB); 90 %
        /// of it is the shard's solve budget.
        #[arg(long)]
        mem_gb: Option<f64>,
        /// Slurm partition (#SBATCH --partition).
        #[arg(long)]
        partition: Option<String>,
        /// Slurm account (#SBATCH --account).
        #[arg(long)]
        account: Option<String>,
        /// Write the script here instead of stdout.
        #[arg(long)]
        output: Option<PathBuf>,
    },
}

#[derive(clap::Args)]
pub struct Common {
    /// The batch TOML config.
    #[arg(long)]
    pub config: PathBuf,
    /// No progress on stderr.
    #[arg(long)]
    pub quiet: bool,
    /// Machine-readable output on stdout.
    #[arg(long)]
    pub json: bool,
}

fn load(common: &Common) -> Result<(Job, Plan)> {
    let job = config::load_batch(&common.config)?;
    let plan = engine::plan(&job)?;
    Ok((job, plan))
}

fn load_with_lobes(common: &Common) -> Result<(Job, config::LobeSettings, Plan)> {
    let (job, lobes) = config::load_batch_with_lobes(&common.config)?;
    let plan = engine::plan(&job)?;
    Ok((job, lobes, plan))
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        Command::Plan(common) => plan(&common),
        Command::Run {
            common,
            shard,
            memory_gb,
            wait_lock,
        } => {
            let (mut job, plan) = load(&common)?;
            if let Some(g) = memory_gb {
                if !(g > 0.0 && g.is_finite()) {
                    bail!("--memory-gb {g}: expected a positive number of GB");
                }
                job.acoustics.memory_bytes = (g * 1e9) as u64;
            }
            super::cycle::preflight(&job)?;
            let progress = Progress::new(common.quiet);
            let report = engine::run(&job, &plan, shard, wait_lock.get(), &progress)?;
            if common.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!(
                    "shard {}/{}: {} fits run, {} reused; {} solves run, {} reused",
                    shard.index,
                    shard.count,
                    report.fits_run,
                    report.fits_reused,
                    report.solves_run,
                    report.solves_reused
                );
            }
            Ok(())
        }
        Command::Collect { common, figures } => collect_all(&common, figures),
        Command::Slurm {
            common,
            shards,
            time,
            cpus,
            mem_gb,
            partition,
            account,
            output,
        } => slurm(
            &common,
            &SlurmOptions {
                shards,
                time,
                cpus,
                mem_gb,
                partition,
                account,
            },
            output.as_deref(),
        ),
    }
}

fn plan(common: &Common) -> Result<()> {
    let (job, plan) = load(common)?;
    super::cycle::preflight(&job)?;
    std::fs::create_dir_all(&job.out)?;
    let path = job.out.join("plan.json");
    crate::output::write_json_atomic(&path, &plan)?;
    let est = estimate::estimate(&job, &plan)?;
    if common.json {
        println!(
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({"plan": path, "tasks": plan.tasks.len(), "estimate": est})
            )?
        );
    } else {
        println!(
            "{} cycles, {} shapes, {} tasks → {}",
            job.cycles.len(),
            plan.shapes,
            plan.tasks.len(),
            path.display()
        );
        println!("{}", estimate::describe(&est));
    }
    Ok(())
}

#[derive(serde::Serialize)]
struct GroupStats {
    shapes: usize,
    mean_mainlobe_overlap: f64,
    mean_sidelobe_overlap: f64,
    strong_sidelobe_shapes: Vec<String>,
    ks: serde_json::Value,
}

fn group_stats(
    rows: &[(String, &collect::InstantSummary)],
    settings: &config::LobeSettings,
) -> Result<GroupStats> {
    let ml: Vec<f64> = rows.iter().map(|(_, r)| r.mainlobe_overlap).collect();
    let sl: Vec<f64> = rows
        .iter()
        .map(|(_, r)| r.sidelobe_overlap)
        .filter(|v| v.is_finite())
        .collect();
    let shapes: Vec<lobes::sample::ShapeOverlaps> =
        rows.iter().map(|(_, r)| r.overlaps()).collect();
    let names: Vec<serde_json::Value> = rows.iter().map(|(n, _)| n.clone().into()).collect();
    let mean = collect::mean;
    Ok(GroupStats {
        shapes: rows.len(),
        mean_mainlobe_overlap: mean(&ml),
        mean_sidelobe_overlap: mean(&sl),
        strong_sidelobe_shapes: rows
            .iter()
            .filter(|(_, r)| r.strong_sidelobes)
            .map(|(n, _)| n.clone())
            .collect(),
        ks: collect::ks_report(&shapes, &names, settings)?.json(),
    })
}

fn collect_all(common: &Common, figures: bool) -> Result<()> {
    let (job, settings, plan) = load_with_lobes(common)?;
    let progress = Progress::new(common.quiet);
    let mut bar = progress.bar("collect", job.cycles.len());
    let mut results = Vec::new();
    for (ci, c) in job.cycles.iter().enumerate() {
        let title = format!("pinna batch: {} / {}", c.individual, c.name);
        let r = collect::collect_cycle(
            &job,
            &plan,
            ci,
            &settings,
            figures.then_some(title.as_str()),
        )
        .with_context(|| format!("cycle {}/{}", c.individual, c.name))?;
        bar.finish_item(format!(
            "{}/{}: {} instants",
            c.individual,
            c.name,
            r.rows.len()
        ));
        results.push(r);
    }
    drop(bar);
    let mut by_individual: BTreeMap<String, Vec<(String, &collect::InstantSummary)>> =
        BTreeMap::new();
    let mut pooled = Vec::new();
    for (c, r) in job.cycles.iter().zip(&results) {
        for row in &r.rows {
            let name = format!("{}/{}/{}", c.individual, c.name, row.instant);
            by_individual
                .entry(c.individual.clone())
                .or_default()
                .push((name.clone(), row));
            pooled.push((name, row));
        }
    }
    let mut individuals = BTreeMap::new();
    for (ind, rows) in &by_individual {
        individuals.insert(ind.clone(), group_stats(rows, &settings)?);
    }
    let pooled = group_stats(&pooled, &settings)?;
    let summary = serde_json::json!({
        "lobes": settings,
        "individuals": individuals,
        "pooled": pooled,
        "cycles": job.cycles.iter().zip(&results).map(|(c, r)| serde_json::json!({
            "individual": c.individual, "name": c.name, "summary": r.summary,
        })).collect::<Vec<_>>(),
    });
    let path = job.out.join("batch_summary.json");
    crate::output::write_json_atomic(&path, &summary)?;
    if common.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("batch → {}", path.display());
        let groups = individuals
            .iter()
            .map(|(ind, s)| (ind.as_str(), s))
            .chain([("pooled", &pooled)]);
        for (ind, s) in groups {
            println!(
                "  {ind}: {} shapes, mean overlap mainlobe {:.3}, sidelobe {:.3}, {} with strong sidelobes; {}",
                s.shapes,
                s.mean_mainlobe_overlap,
                s.mean_sidelobe_overlap,
                s.strong_sidelobe_shapes.len(),
                ks_line(&s.ks)
            );
        }
    }
    Ok(())
}

/// The KS result of a `batch_summary.json` group in a few words.
fn ks_line(ks: &serde_json::Value) -> String {
    match (ks["statistic"].as_f64(), ks["pvalue"].as_f64()) {
        (Some(d), Some(p)) => format!(
            "KS on {} {}: D = {d:.3}, p = {p:.3e}",
            ks["shapes_in_sample"],
            ks["sample"].as_str().unwrap_or("")
        ),
        _ => format!("no KS test: {}", ks["reason"].as_str().unwrap_or("")),
    }
}

/// What `pinna batch slurm` was asked for.
struct SlurmOptions {
    shards: usize,
    time: Option<String>,
    cpus: usize,
    mem_gb: Option<f64>,
    partition: Option<String>,
    account: Option<String>,
}

/// Seconds and bytes one array task asks for: from the dry-run estimate, the slowest
/// shard (each shard builds the landmark space of every cycle it fits a frame of) at
/// the reference rates scaled to `cpus` (measured on 2 cores), × 3 + 10 min; memory
/// the larger of the fit's peak and `min(cpus, …)` concurrent solves, × 1.5 + 1 GB.
fn shard_requests(
    est: &[estimate::CycleEstimate],
    plan: &Plan,
    shards: usize,
    cpus: usize,
) -> (u64, u64) {
    let slowdown = (2.0 / cpus.max(1) as f64).max(1.0);
    let mut worst = 0.0f64;
    for s in 0..shards {
        let mut t = 0.0;
        for (ci, e) in est.iter().enumerate() {
            let mine = |k: engine::TaskKind| {
                plan.tasks
                    .iter()
                    .filter(|t| t.cycle == ci && t.kind == k && t.shape % shards == s)
                    .count() as f64
            };
            let (fits, solves) = (
                mine(engine::TaskKind::Fit),
                mine(engine::TaskKind::Beampattern),
            );
            if fits > 0.0 {
                t += e.fit_build_seconds + fits * e.fit_frame_seconds;
            }
            t += solves * e.solve_seconds;
        }
        worst = worst.max(t * slowdown);
    }
    let bytes = est
        .iter()
        .map(|e| {
            let solves = e.solve_memory_bytes * cpus.max(1).min(e.solves.max(1)) as u64;
            e.fit_memory_bytes.max(solves)
        })
        .max()
        .unwrap_or(0);
    (
        (3.0 * worst + 600.0).ceil() as u64,
        (1.5 * bytes as f64 + 1e9) as u64,
    )
}

fn hms(seconds: u64) -> String {
    format!(
        "{:02}:{:02}:{:02}",
        seconds / 3600,
        seconds / 60 % 60,
        seconds % 60
    )
}

fn slurm(common: &Common, o: &SlurmOptions, output: Option<&Path>) -> Result<()> {
    let shards = o.shards;
    if shards == 0 {
        bail!("--shards: expected at least 1");
    }
    if o.cpus == 0 {
        bail!("--cpus: expected at least 1");
    }
    if let Some(t) = &o.time {
        let parts: Vec<&str> = t.split(':').collect();
        if parts.len() != 3 || parts.iter().any(|p| p.parse::<u32>().is_err()) {
            bail!("--time `{t}`: expected HH:MM:SS");
        }
    }
    if let Some(g) = o.mem_gb {
        if !(g > 0.0 && g.is_finite()) {
            bail!("--mem-gb {g}: expected a positive number of GB");
        }
    }
    for (flag, v) in [("--partition", &o.partition), ("--account", &o.account)] {
        if let Some(v) = v {
            if v.is_empty()
                || !v
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
            {
                bail!("{flag} `{v}`: expected a Slurm name (letters, digits, - _ .)");
            }
        }
    }
    let (job, plan) = load(common)?;
    let est = estimate::estimate(&job, &plan)?;
    let (est_s, est_bytes) = shard_requests(&est, &plan, shards, o.cpus);
    let time = o.time.clone().unwrap_or_else(|| hms(est_s));
    let mem_mb = match o.mem_gb {
        Some(g) => (g * 1e3).ceil() as u64,
        None => est_bytes.div_ceil(1_000_000),
    };
    let budget_gb = mem_mb as f64 * 0.9 / 1e3;
    let batch_dir = config::config_dir(&common.config);
    let config_name = common
        .config
        .file_name()
        .with_context(|| format!("--config {}: expected a file", common.config.display()))?
        .to_string_lossy()
        .into_owned();
    let quote = |s: &str| format!("'{}'", s.replace('\'', r"'\''"));
    let mut extra = String::new();
    if let Some(p) = &o.partition {
        extra.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    if let Some(a) = &o.account {
        extra.push_str(&format!("#SBATCH --account={a}\n"));
    }
    let cpus = o.cpus;
    let last = shards - 1;
    let config_q = quote(&config_name);
    let script = format!(
        r#"#!/bin/bash
# Written by `pinna batch slurm`: {shards} shards of {config_name}, then `batch collect`.
# Paths are relative to the batch folder (the config's folder): submit from there,
#   cd BATCH_FOLDER && sbatch THIS_FILE        (or: sbatch --chdir BATCH_FOLDER THIS_FILE)
# with `pinna` on PATH or PINNA=/path/to/pinna in the environment. The lowest array task
# queues the collect job (afterok on the array, cancelled if a shard fails); rerun a
# failed shard I alone with `sbatch --array=I THIS_FILE`: it queues collect again.
# Requests per task from the dry-run estimate: {est_time} and {est_mb} MB.
#SBATCH --job-name=pinna-batch
#SBATCH --array=0-{last}
#SBATCH --cpus-per-task={cpus}
#SBATCH --mem={mem_mb}M
#SBATCH --time={time}
#SBATCH --output=slurm-logs/shard-%a-job%A.out
{extra}set -euo pipefail
cd "${{PINNA_BATCH_DIR:-${{SLURM_SUBMIT_DIR:-.}}}}"
export RAYON_NUM_THREADS=${{SLURM_CPUS_PER_TASK:-{cpus}}}
PINNA=${{PINNA:-pinna}}
CONFIG={config_q}
if [ -n "${{PINNA_COLLECT:-}}" ]; then
  exec "$PINNA" batch collect --config "$CONFIG" --quiet
fi
if [ "${{SLURM_ARRAY_TASK_ID}}" = "${{SLURM_ARRAY_TASK_MIN:-0}}" ]; then
  mkdir -p slurm-logs
  sbatch --parsable --dependency=afterok:${{SLURM_ARRAY_JOB_ID}} --kill-on-invalid-dep=yes \
    --job-name=pinna-collect --array=0 --cpus-per-task=1 --output=slurm-logs/collect-job%A.out \
    --export=ALL,PINNA_COLLECT=1 "$0"
fi
exec "$PINNA" batch run --config "$CONFIG" --shard "${{SLURM_ARRAY_TASK_ID}}/{shards}" --memory-gb {budget_gb:.3} --quiet
"#,
        est_time = hms(est_s),
        est_mb = est_bytes.div_ceil(1_000_000),
    );
    std::fs::create_dir_all(batch_dir.join("slurm-logs"))
        .with_context(|| format!("{}: creating slurm-logs", batch_dir.display()))?;
    match output {
        Some(p) => crate::output::write_bytes_atomic(p, script.as_bytes())?,
        None => print!("{script}"),
    }
    Ok(())
}
