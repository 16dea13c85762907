//! `pinna batch plan|run|collect|slurm`: many cycles of many individuals, sharded.
//!
//! `batch_summary.json` (written by `collect`) holds, per individual and pooled over all
//! shapes: the number of shapes, the mean mainlobe and sidelobe overlaps, the shapes
//! with strong sidelobes (mean sidelobe sensitivity ≥ the lobes crate's ratio × the
//! mainlobe's), and the two-sample KS test of mainlobe vs sidelobe mean overlaps over
//! the shapes that have a sidelobe (thesis 6.3).

use crate::pipeline::collect::{self, ks_json};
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
    Slurm {
        #[command(flatten)]
        common: Common,
        /// Number of shards (array tasks).
        #[arg(long)]
        shards: usize,
        /// Wall-time limit per array task, HH:MM:SS.
        #[arg(long, default_value = "04:00:00")]
        time: String,
        /// CPUs per array task.
        #[arg(long, default_value_t = 8)]
        cpus: usize,
        /// Memory per array task, GB (90 % of it is the shard's solve budget).
        #[arg(long, default_value_t = 32)]
        mem_gb: usize,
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

pub fn run(args: Args) -> Result<()> {
    match args.command {
        Command::Plan(common) => plan(&common),
        Command::Run {
            common,
            shard,
            memory_gb,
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
            let report = engine::run(&job, &plan, shard, &progress)?;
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
            output,
        } => slurm(&common, shards, &time, cpus, mem_gb, output.as_deref()),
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

fn group_stats(rows: &[(String, &collect::InstantSummary)]) -> Result<GroupStats> {
    let ml: Vec<f64> = rows.iter().map(|(_, r)| r.mainlobe_overlap).collect();
    let sl: Vec<f64> = rows
        .iter()
        .map(|(_, r)| r.sidelobe_overlap)
        .filter(|v| v.is_finite())
        .collect();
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
        ks: ks_json(collect::ks_of(&ml, &sl)?.as_ref()),
    })
}

fn collect_all(common: &Common, figures: bool) -> Result<()> {
    let (job, plan) = load(common)?;
    let progress = Progress::new(common.quiet);
    let mut bar = progress.bar("collect", job.cycles.len());
    let mut results = Vec::new();
    for (ci, c) in job.cycles.iter().enumerate() {
        let title = format!("pinna batch: {} / {}", c.individual, c.name);
        let r = collect::collect_cycle(&job, &plan, ci, figures.then_some(title.as_str()))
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
        individuals.insert(ind.clone(), group_stats(rows)?);
    }
    let summary = serde_json::json!({
        "individuals": individuals,
        "pooled": group_stats(&pooled)?,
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
        for (ind, s) in &individuals {
            println!(
                "  {ind}: {} shapes, mean overlap mainlobe {:.3}, sidelobe {:.3}, {} with strong sidelobes",
                s.shapes,
                s.mean_mainlobe_overlap,
                s.mean_sidelobe_overlap,
                s.strong_sidelobe_shapes.len()
            );
        }
    }
    Ok(())
}

fn slurm(
    common: &Common,
    shards: usize,
    time: &str,
    cpus: usize,
    mem_gb: usize,
    output: Option<&Path>,
) -> Result<()> {
    if shards == 0 {
        bail!("--shards: expected at least 1");
    }
    let parts: Vec<&str> = time.split(':').collect();
    if parts.len() != 3 || parts.iter().any(|p| p.parse::<u32>().is_err()) {
        bail!("--time `{time}`: expected HH:MM:SS");
    }
    let (job, _) = load(common)?;
    let config = std::fs::canonicalize(&common.config)
        .with_context(|| format!("{}", common.config.display()))?;
    let exe = std::env::current_exe().context("locating the pinna binary")?;
    let logs = job.out.join("slurm-logs");
    let script = format!(
        r#"#!/bin/bash
# Written by `pinna batch slurm`: {shards} shards of {config}, then collect.
# Submit with: sbatch THIS_FILE   (the collect job waits for every shard: afterok)
#SBATCH --job-name=pinna-batch
#SBATCH --array=0-{last}
#SBATCH --cpus-per-task={cpus}
#SBATCH --mem={mem_gb}G
#SBATCH --time={time}
#SBATCH --output={logs}/shard-%a.out
set -euo pipefail
export RAYON_NUM_THREADS=${{SLURM_CPUS_PER_TASK:-{cpus}}}
PINNA={exe}
CONFIG={config}
if [ -z "${{PINNA_COLLECT:-}}" ] && [ "${{SLURM_ARRAY_TASK_ID:-0}}" = "0" ] && [ -z "${{PINNA_COLLECT_SUBMITTED:-}}" ]; then
  # Queue the collect step once, after all array tasks succeed.
  PINNA_COLLECT_SUBMITTED=1 sbatch --dependency=afterok:${{SLURM_ARRAY_JOB_ID}} --job-name=pinna-collect \
    --output={logs}/collect.out --export=ALL,PINNA_COLLECT=1 --array=0 "$0" || true
fi
if [ -n "${{PINNA_COLLECT:-}}" ]; then
  exec "$PINNA" batch collect --config "$CONFIG" --quiet
fi
exec "$PINNA" batch run --config "$CONFIG" --shard "${{SLURM_ARRAY_TASK_ID}}/{shards}" --memory-gb {budget} --quiet
"#,
        last = shards - 1,
        budget = mem_gb as f64 * 0.9,
        logs = logs.display(),
        exe = exe.display(),
        config = config.display(),
    );
    std::fs::create_dir_all(&logs)?;
    match output {
        Some(p) => crate::output::write_bytes_atomic(p, script.as_bytes())?,
        None => print!("{script}"),
    }
    Ok(())
}
