//! `pinna stats`: statistics over shapes or individuals.
//!
//! * `pinna stats ks A.csv B.csv [--method exact|asymp|auto] [--json]` — two-sided
//!   two-sample Kolmogorov–Smirnov test (`lobes::ks`, p-values as scipy 1.17
//!   `ks_2samp`); `--json` prints `{"statistic", "pvalue", "method"}` with the method
//!   actually used (`auto` resolved).
//! * `pinna stats summary A.csv [--json]` — n, mean, standard deviation, median, min, max.
//!
//! Input: one number a line, or comma-separated lines whose first column is the number;
//! blank lines and lines starting with `#` are skipped, and so is a first line whose
//! first field is not a number (a header). Any other unparsable value is an error naming
//! the file and line.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use lobes::ks::{ks_2samp, KsMethod};
use lobes::stats::summary;
use std::path::{Path, PathBuf};

/// Arguments of `pinna stats`.
#[derive(Parser)]
pub struct Args {
    #[command(subcommand)]
    command: StatsCommand,
}

#[derive(Subcommand)]
enum StatsCommand {
    /// Two-sample Kolmogorov–Smirnov test (two-sided).
    Ks(KsArgs),
    /// Summary statistics of one sample.
    Summary(SummaryArgs),
}

#[derive(Parser)]
struct KsArgs {
    /// First sample (CSV: one number a line, or the first column).
    a: PathBuf,
    /// Second sample.
    b: PathBuf,
    /// How the p-value is computed (auto: exact up to 10 000 values per sample, as scipy).
    #[arg(long, value_enum, default_value_t = Method::Auto)]
    method: Method,
    /// Print {"statistic", "pvalue", "method"} as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Parser)]
struct SummaryArgs {
    /// Sample (CSV: one number a line, or the first column).
    file: PathBuf,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum Method {
    Exact,
    Asymp,
    Auto,
}

/// Runs `pinna stats`.
pub fn run(args: Args) -> Result<()> {
    match args.command {
        StatsCommand::Ks(a) => run_ks(a),
        StatsCommand::Summary(a) => run_summary(a),
    }
}

fn run_ks(args: KsArgs) -> Result<()> {
    let a = read_sample(&args.a)?;
    let b = read_sample(&args.b)?;
    let method = match args.method {
        Method::Exact => KsMethod::Exact,
        Method::Asymp => KsMethod::Asymp,
        Method::Auto => KsMethod::Auto,
    };
    let r = ks_2samp(&a, &b, method).context("two-sample KS test")?;
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!("statistic {}", r.statistic);
        println!("pvalue {}", r.pvalue);
        println!("method {}", r.method.name());
        println!("n {} {}", a.len(), b.len());
    }
    Ok(())
}

fn run_summary(args: SummaryArgs) -> Result<()> {
    let v = read_sample(&args.file)?;
    let s = summary(&v, &args.file.display().to_string())?;
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
    } else {
        println!(
            "n {}\nmean {}\nstd_dev {}\nmedian {}\nmin {}\nmax {}",
            s.n, s.mean, s.std_dev, s.median, s.min, s.max
        );
    }
    Ok(())
}

/// Reads a sample (see the module doc for the format).
pub fn read_sample(path: &Path) -> Result<Vec<f64>> {
    let text =
        deform::limits::read_text(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    let records = pinna_util::csv::records(path, &text)?;
    for (k, (ln, fields)) in records.iter().enumerate() {
        let field = fields.first().map_or("", String::as_str);
        match field.parse::<f64>() {
            Ok(v) if v.is_finite() => out.push(v),
            Ok(v) => bail!(
                "{}: line {ln}: value {v} is not finite; expected a finite number",
                path.display()
            ),
            Err(_) if k == 0 => {} // header
            Err(_) => bail!(
                "{}: line {ln}: '{field}' is not a number; expected one number a line or a first column of numbers",
                path.display()
            ),
        }
    }
    if out.is_empty() {
        bail!(
            "{}: no values; expected at least one number",
            path.display()
        );
    }
    Ok(out)
}
