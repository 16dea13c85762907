//! `pinna batch plan|run|collect|slurm`: many cycles of many individuals, sharded.
//!
//! `batch_summary.json` (written by `collect`) holds, per individual and pooled over all
//! shapes: the number of shapes, the mean mainlobe overlap (all shapes) and sidelobe
//! overlap (shapes with a sidelobe), the shapes with strong sidelobes (mean sidelobe
//! sensitivity ≥ `lobes.strong_ratio` × the mainlobe's, in `lobes.directivity`), and the
//! two-sample KS test of mainlobe vs sidelobe mean overlaps over the shapes
//! `lobes.ks_sample` selects: by default, as the thesis (6.1–6.2), only the shapes with
//! strong sidelobes, both samples from the same shapes (`ks`: see
//! `pipeline::summary::KsSummary`; null statistic with a `reason` below 2 shapes);
//! `lobes` records the `[lobes]` settings used; `cycles` each cycle's `summary.json`.
//! `between_individuals` compares each individual with the rest
//! (`lobes::sample::against_rest`): on the shapes of the pooled KS sample, the
//! two-sample KS test of the individual's mainlobe mean overlaps against those of all
//! other individuals, and the same of the sidelobe overlaps (`{method, sample,
//! correction, individuals: {NAME: {shapes, rest_shapes, mainlobe: {statistic, pvalue,
//! method, pvalue_bonferroni}, sidelobe: {…}, reason}}}`; null with a `reason` where
//! either side has fewer than 2 shapes). `collect --figures` also writes
//! `batch_report.html` (self-contained, like a cycle's `report.html`) with its figures
//! in `batch_figures/`.

use crate::pipeline::collect;
use crate::pipeline::config::{self, Job};
use crate::pipeline::engine::{self, Plan, Shard};
use crate::pipeline::estimate;
use crate::pipeline::summary::{InstantSummary, KsSummary, ShapeName};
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
        /// Also render each cycle's figures and report.html, and the batch report:
        /// DIR/batch_report.html with its figures in DIR/batch_figures/.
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
        #[command(flatten)]
        options: SlurmOptions,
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
    #[command(flatten)]
    pub quiet: crate::pipeline::progress::QuietArg,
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
            let progress = common.quiet.progress();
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
            options,
            output,
        } => slurm(&common, &options, output.as_deref()),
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
    ks: KsSummary,
    /// The test itself, for the report and the between-individual comparison.
    #[serde(skip)]
    report: collect::KsReport,
}

fn group_stats(
    rows: &[(String, &InstantSummary)],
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
    let names: Vec<ShapeName> = rows
        .iter()
        .map(|(n, _)| ShapeName::Path(n.clone()))
        .collect();
    let mean = collect::mean;
    let report = collect::ks_report(&shapes, &names, settings)?;
    Ok(GroupStats {
        shapes: rows.len(),
        mean_mainlobe_overlap: mean(&ml),
        mean_sidelobe_overlap: mean(&sl),
        strong_sidelobe_shapes: rows
            .iter()
            .filter(|(_, r)| r.strong_sidelobes)
            .map(|(n, _)| n.clone())
            .collect(),
        ks: report.summary(),
        report,
    })
}

fn tested(o: &lobes::sample::KsOutcome) -> Option<&lobes::ks::KsResult> {
    match o {
        lobes::sample::KsOutcome::Tested(k) => Some(k),
        lobes::sample::KsOutcome::NotTested { .. } => None,
    }
}

/// A KS outcome as `{statistic, pvalue, method, pvalue_bonferroni}` (nulls when not
/// tested).
fn outcome_json(o: &lobes::sample::KsOutcome, adjusted: Option<f64>) -> serde_json::Value {
    let k = tested(o);
    serde_json::json!({
        "statistic": k.map(|k| k.statistic),
        "pvalue": k.map(|k| k.pvalue),
        "method": k.map(|k| k.method.name()),
        "pvalue_bonferroni": adjusted,
    })
}

fn figure_ks(k: Option<&lobes::ks::KsResult>) -> Option<crate::figures::Ks> {
    k.map(|k| crate::figures::Ks {
        statistic: k.statistic,
        pvalue: k.pvalue,
    })
}

/// Each individual against the pooled rest (`lobes::sample::against_rest`) on the
/// pooled KS sample: `batch_summary.json`'s `between_individuals`.
struct Between {
    names: Vec<String>,
    /// The individual (index into `names`) of each pooled shape.
    group_of: Vec<usize>,
    comparisons: Vec<lobes::sample::GroupVsRest>,
    method: String,
}

impl Between {
    fn new(
        individuals: &BTreeMap<String, GroupStats>,
        pooled_rows: &[(String, &InstantSummary)],
        pooled: &GroupStats,
    ) -> Result<Self> {
        let names: Vec<String> = individuals.keys().cloned().collect();
        // pooled rows are named individual/cycle/instant
        let group_of: Vec<usize> = pooled_rows
            .iter()
            .map(|(n, _)| {
                let ind = n.rsplitn(3, '/').nth(2).unwrap_or("");
                names.iter().position(|x| x == ind).unwrap_or(usize::MAX)
            })
            .collect();
        let comparisons =
            lobes::sample::against_rest(&pooled.report.samples, &group_of, names.len())?;
        let method = format!(
            "Each individual's mean overlaps (of the mainlobe, and of the dominant sidelobe) \
             against those of all other individuals, two-sample KS, on the shapes of the \
             pooled KS sample ({}); Bonferroni over the {} individuals tested.",
            pooled.report.criterion,
            comparisons
                .iter()
                .filter(|c| tested(&c.mainlobe).is_some())
                .count()
        );
        Ok(Between {
            names,
            group_of,
            comparisons,
            method,
        })
    }

    fn reason(c: &lobes::sample::GroupVsRest) -> Option<String> {
        match &c.mainlobe {
            lobes::sample::KsOutcome::NotTested { reason } => Some(reason.clone()),
            lobes::sample::KsOutcome::Tested(_) => None,
        }
    }

    fn json(&self, settings: &config::LobeSettings) -> serde_json::Value {
        let mut by = serde_json::Map::new();
        for (name, c) in self.names.iter().zip(&self.comparisons) {
            by.insert(
                name.clone(),
                serde_json::json!({
                    "shapes": c.shapes,
                    "rest_shapes": c.rest_shapes,
                    "mainlobe": outcome_json(&c.mainlobe, c.mainlobe_pvalue_bonferroni),
                    "sidelobe": outcome_json(&c.sidelobe, c.sidelobe_pvalue_bonferroni),
                    "reason": Self::reason(c),
                }),
            );
        }
        serde_json::json!({
            "method": self.method,
            "sample": settings.ks_sample.name(),
            "correction": "bonferroni",
            "individuals": by,
        })
    }
}

fn collect_all(common: &Common, figures: bool) -> Result<()> {
    let (job, settings, plan) = load_with_lobes(common)?;
    let progress = common.quiet.progress();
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
            r.summary.instants.len()
        ));
        results.push(r);
    }
    drop(bar);
    let mut by_individual: BTreeMap<String, Vec<(String, &InstantSummary)>> = BTreeMap::new();
    let mut pooled = Vec::new();
    for (c, r) in job.cycles.iter().zip(&results) {
        for row in &r.summary.instants {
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
    let pooled_rows = pooled;
    let pooled = group_stats(&pooled_rows, &settings)?;
    let between = Between::new(&individuals, &pooled_rows, &pooled)?;
    let summary = serde_json::json!({
        "lobes": settings,
        "individuals": individuals,
        "pooled": pooled,
        "between_individuals": between.json(&settings),
        "cycles": job.cycles.iter().zip(&results).map(|(c, r)| serde_json::json!({
            "individual": c.individual, "name": c.name, "summary": r.summary,
        })).collect::<Vec<_>>(),
    });
    let path = job.out.join("batch_summary.json");
    crate::output::write_json_atomic(&path, &summary)?;
    if figures {
        batch_report(&job, &individuals, &pooled, &between)?;
    }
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

/// `batch_report.html` and its figures in `batch_figures/` of the batch output folder
/// (`pinna batch collect --figures`): per individual and pooled the mainlobe vs sidelobe
/// overlaps of the KS sample (empirical CDFs, KS), each individual against the rest,
/// the pooled overlap histograms, and links to the cycles' reports.
fn batch_report(
    job: &Job,
    individuals: &BTreeMap<String, GroupStats>,
    pooled: &GroupStats,
    between: &Between,
) -> Result<()> {
    use crate::figures::{
        report::{BatchPage, BetweenRow, GroupRow},
        EcdfPanel, EcdfPanelsData, EcdfSeries, FigureRef, Ks, OverlapData,
    };
    let dir = job.out.join("batch_figures");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let groups: Vec<(&str, &GroupStats)> = individuals
        .iter()
        .map(|(n, g)| (n.as_str(), g))
        .chain([("pooled", pooled)])
        .collect();
    let selection = pooled.report.samples.selection;
    let mut figs = Vec::new();

    // 1. Mainlobe vs sidelobe per individual and pooled (thesis Fig. 6.7 as ECDFs).
    let panels = groups
        .iter()
        .map(|(name, g)| EcdfPanel {
            label: name.to_string(),
            first: EcdfSeries {
                label: "mainlobe".into(),
                values: g.report.samples.mainlobe.clone(),
            },
            second: EcdfSeries {
                label: "sidelobe".into(),
                values: g.report.samples.sidelobe.clone(),
            },
            ks: figure_ks(g.report.result.as_ref()),
        })
        .collect();
    let f = crate::figures::ecdf_panels(
        &EcdfPanelsData {
            panels,
            columns: None,
            x_label: None,
            title: Some(format!(
                "Mean overlap, mainlobe vs dominant sidelobe, {}",
                selection.describe()
            )),
        },
        &dir.join("overlap_ecdf"),
    )?;
    figs.push(FigureRef {
        path: f.png,
        caption: format!(
            "Empirical CDFs of the mean adjacent-frequency overlap of the mainlobe (blue) and \
             of the dominant sidelobe (red, dashed) of the {} (the KS sample), one panel per \
             individual and one pooled, with the two-sample KS test (the thesis's Fig. 6.7 \
             test, per individual). {}",
            selection.describe(),
            pooled.report.describe()
        ),
    });

    // 2. Each individual against the rest, per lobe.
    let samples = &pooled.report.samples;
    let mut panels = Vec::new();
    for (gi, (name, c)) in between.names.iter().zip(&between.comparisons).enumerate() {
        for (lobe, values, outcome) in [
            ("mainlobe", &samples.mainlobe, &c.mainlobe),
            ("sidelobe", &samples.sidelobe, &c.sidelobe),
        ] {
            let (mut mine, mut rest) = (Vec::new(), Vec::new());
            for (k, &i) in samples.shapes.iter().enumerate() {
                if between.group_of[i] == gi {
                    mine.push(values[k]);
                } else {
                    rest.push(values[k]);
                }
            }
            panels.push(EcdfPanel {
                label: format!("{name} vs the rest, {lobe}"),
                first: EcdfSeries {
                    label: name.clone(),
                    values: mine,
                },
                second: EcdfSeries {
                    label: "the others".into(),
                    values: rest,
                },
                ks: figure_ks(tested(outcome)),
            });
        }
    }
    if !panels.is_empty() {
        let f = crate::figures::ecdf_panels(
            &EcdfPanelsData {
                panels,
                columns: Some(2),
                x_label: None,
                title: Some("Each individual against the rest".into()),
            },
            &dir.join("between_individuals"),
        )?;
        figs.push(FigureRef {
            path: f.png,
            caption: format!(
                "Empirical CDFs of each individual's mean overlaps (blue) against those of all \
                 other individuals (red, dashed), mainlobe (left) and dominant sidelobe \
                 (right), with the two-sample KS test (p unadjusted; the table gives the \
                 Bonferroni-adjusted ones). {}",
                between.method
            ),
        });
    }

    // 3. The pooled histograms (the cycle report's Fig. 6.7 figure, over the batch).
    if let Some(k) = pooled.report.result {
        let f = crate::figures::overlap_histograms(
            &OverlapData {
                mainlobe: samples.mainlobe.clone(),
                sidelobe: samples.sidelobe.clone(),
                ks: Ks {
                    statistic: k.statistic,
                    pvalue: k.pvalue,
                },
                bins: None,
                title: Some(format!(
                    "Pooled mean beam overlap of {} {}",
                    samples.shapes.len(),
                    selection.describe()
                )),
            },
            &dir.join("overlaps_pooled"),
        )?;
        figs.push(FigureRef {
            path: f.png,
            caption: format!(
                "Histograms of the pooled mean overlaps of the mainlobe and the dominant \
                 sidelobe with the two-sample KS test (thesis Fig. 6.7). {}",
                pooled.report.describe()
            ),
        });
    }

    let finite = |v: f64| v.is_finite().then_some(v);
    let page = BatchPage {
        title: format!(
            "pinna batch: {} individuals, {} cycles, {} shapes",
            individuals.len(),
            job.cycles.len(),
            pooled.shapes
        ),
        notes: collect::resolution_notes(&job.acoustics),
        ks_sample: pooled.report.describe(),
        groups: groups
            .iter()
            .map(|(name, g)| GroupRow {
                group: name.to_string(),
                shapes: g.shapes,
                strong_sidelobe_shapes: g.strong_sidelobe_shapes.len(),
                ks_shapes: g.report.samples.shapes.len(),
                mean_mainlobe_overlap: finite(g.mean_mainlobe_overlap),
                mean_sidelobe_overlap: finite(g.mean_sidelobe_overlap),
                ks: figure_ks(g.report.result.as_ref()),
                reason: g.report.reason.clone(),
            })
            .collect(),
        between_method: between.method.clone(),
        between: between
            .names
            .iter()
            .zip(&between.comparisons)
            .map(|(name, c)| BetweenRow {
                individual: name.clone(),
                shapes: c.shapes,
                rest_shapes: c.rest_shapes,
                mainlobe: figure_ks(tested(&c.mainlobe)),
                mainlobe_pvalue_bonferroni: c.mainlobe_pvalue_bonferroni,
                sidelobe: figure_ks(tested(&c.sidelobe)),
                sidelobe_pvalue_bonferroni: c.sidelobe_pvalue_bonferroni,
                reason: Between::reason(c),
            })
            .collect(),
        cycle_reports: job
            .cycles
            .iter()
            .filter_map(|c| {
                let rel = c.out.strip_prefix(&job.out).ok()?.join("report.html");
                Some((
                    format!("{} / {}", c.individual, c.name),
                    rel.to_string_lossy().into_owned(),
                ))
            })
            .collect(),
    };
    crate::figures::report::write_batch_report(&page, &figs, &job.out.join("batch_report.html"))
}

/// The KS result of a `batch_summary.json` group in a few words.
fn ks_line(ks: &KsSummary) -> String {
    match (ks.statistic, ks.pvalue) {
        (Some(d), Some(p)) => format!(
            "KS on {} {}: D = {d:.3}, p = {p:.3e}",
            ks.shapes_in_sample,
            ks.sample.name()
        ),
        _ => format!("no KS test: {}", ks.reason.as_deref().unwrap_or("")),
    }
}

/// What `pinna batch slurm` was asked for.
#[derive(clap::Args)]
pub struct SlurmOptions {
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
