//! `pinna`: a thin binary over the `deform`, `acoustics` and `lobes` crates.
//!
//! Each subcommand lives in `cmd/<name>.rs` as an `Args` struct (clap) and a
//! `run(args) -> anyhow::Result<()>`: parse and validate first, then call the
//! libraries, then export. No numerics here.
//!
//! Exit codes: 0 success, 1 error (bad input, failed solve, I/O), 2 usage error (clap).

// `!(x > 0.0)` is the deliberate way to reject NaN together with out-of-range values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use clap::{Parser, Subcommand};

mod cmd;
mod figures;
mod output;
mod pipeline;

/// Bat-biosonar pinna analysis: elastic shape fitting, Helmholtz beampatterns, lobes.
#[derive(Parser)]
#[command(name = "pinna", version, about, long_about = None)]
#[command(
    after_help = "Examples:\n  pinna demo --out demo-out\n  pinna cycle --config demo-out/cycle.toml --dry-run\n  pinna phantom --out phantom --voxel-mm 0.25\n  pinna inspect phantom/ct.h5"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the whole pipeline on the built-in synthetic phantom.
    Demo(cmd::demo::Args),
    /// End-to-end analysis of one recorded cycle from a TOML config (resumable).
    Cycle(cmd::cycle::Args),
    /// Fit the CT ear to the stereo landmarks of every frame (θ rule, ground truth).
    Fit(cmd::fit::Args),
    /// Batch over individuals: plan, run shards, collect statistics, Slurm script.
    Batch(cmd::batch::Args),
    /// Generate the synthetic pinna phantom with its ground truth.
    Phantom(cmd::phantom::Args),
    /// Print what a volume, mesh or result file holds.
    Inspect(cmd::inspect::Args),
    /// Stereo triangulation of landmark pixels with covariances.
    Stereo(cmd::stereo::Args),
    /// Mainlobe, sidelobes, sensitivities and overlaps of beampatterns (thesis 6.1), and
    /// over several files the KS test of mainlobe vs sidelobe overlaps (6.2).
    Lobes(cmd::lobes::Args),
    /// Statistics over shapes or individuals (two-sample KS test, summaries).
    Stats(cmd::stats::Args),
    /// Fit each phantom instant from its true landmark displacements.
    FitTruth(cmd::fit_truth::Args),
    /// Validate the Helmholtz FEM against analytic cases.
    Validate(cmd::validate::Args),
    /// Receiver beampattern of a hex-mesh shape by Helmholtz FEM (or the far field of a
    /// rigid velocity patch on it).
    Beampattern(cmd::beampattern::Args),
    /// Re-evaluate a stored solution (`beampattern --keep-farfield`) on a new direction
    /// grid without solving again.
    Farfield(cmd::farfield::Args),
    /// Render one figure (PNG + SVG) or the report from a JSON data file.
    Figure(cmd::figure::Args),
    // New subcommands: one line here, one arm in `main`, one module in `cmd/`.
}

/// `pinna … | head` must end quietly, not panic in `println!`: restore the default
/// SIGPIPE action (Rust ignores the signal, so writes fail with EPIPE instead).
#[cfg(unix)]
fn default_sigpipe() {
    extern "C" {
        fn signal(signum: i32, handler: usize) -> usize;
    }
    const SIGPIPE: i32 = 13;
    const SIG_DFL: usize = 0;
    // SAFETY: called once at start-up, before any thread exists; SIG_DFL is valid.
    unsafe {
        signal(SIGPIPE, SIG_DFL);
    }
}

fn main() {
    #[cfg(unix)]
    default_sigpipe();
    let cli = Cli::parse();
    pipeline::lock::install_interrupt_handler();
    let result = match cli.command {
        Command::Demo(args) => cmd::demo::run(args),
        Command::Cycle(args) => cmd::cycle::run(args),
        Command::Fit(args) => cmd::fit::run(args),
        Command::Batch(args) => cmd::batch::run(args),
        Command::Phantom(args) => cmd::phantom::run(args),
        Command::FitTruth(args) => cmd::fit_truth::run(args),
        Command::Inspect(args) => cmd::inspect::run(args),
        Command::Lobes(args) => cmd::lobes::run(args),
        Command::Stats(args) => cmd::stats::run(args),
        Command::Stereo(args) => cmd::stereo::run(args),
        Command::Validate(args) => cmd::validate::run(args),
        Command::Beampattern(args) => cmd::beampattern::run(args),
        Command::Farfield(args) => cmd::farfield::run(args),
        Command::Figure(args) => cmd::figure::run(args),
    };
    if let Err(err) = result {
        eprintln!("error: {err:#}");
        std::process::exit(1);
    }
}
