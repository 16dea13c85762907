//! `--dry-run`: the plan with what is already done, and rough time and memory.
//!
//! The estimates are scalings of rates measured on the 2-core reference machine
//! (BENCHMARKS.md), not promises:
//! * fit: one landmark-space build per cycle, ≈ 80 s at 869 k dofs (0.1 mm phantom,
//!   incl. the projections) growing as dofs^1.5, then ≈ 0.5 s per frame (energy; the
//!   curvature measure ≈ 10 s per frame at 0.1 mm); memory ≈ 8.4 GB at 869 k dofs
//!   growing as dofs^(4/3) (nested-dissection Cholesky);
//! * beampattern, per solve, from the unknowns of each frequency's own grid: with the
//!   cut boundary ≈ 41 s at 1.49 M unknowns (calibrated at tolerance 10⁻⁵; the 0.3 mm
//!   phantom at 80 kHz, 21 nodes/λ,
//!   idle: 57 s measured before the coarse levels were made of the fine one's cut cells,
//!   times the 0.8 that change and the 0.9 the short-run stencil kernels saved, each
//!   beside the old code), with the staircase ≈ 8.7 s
//!   at 77 k (4 nodes/λ), both growing as unknowns^1.2 (unknowns × iterations); the
//!   mean over the frequencies is charged to every pending solve; memory from the
//!   solver's own per-node estimate (the largest grid).

use super::config::Job;
use super::engine::{CycleKeys, Plan, TaskKind};
use super::fitting::FitRecord;
use super::store::{Digests, TaskStore};
use anyhow::Result;
use serde::Serialize;

/// Estimate for one cycle.
#[derive(Serialize, Clone, Debug)]
pub struct CycleEstimate {
    pub individual: String,
    pub cycle: String,
    pub frames: usize,
    pub fits_pending: usize,
    pub solves: usize,
    pub solves_pending: usize,
    pub mesh_nodes: usize,
    pub solve_unknowns: u64,
    pub solve_memory_bytes: u64,
    pub fit_memory_bytes: u64,
    pub concurrent_solves: usize,
    pub seconds: f64,
    /// The parts of `seconds`: the landmark-space build (once per cycle and process that
    /// fits any frame), each frame's fit, each solve (2-core reference rates).
    pub fit_build_seconds: f64,
    pub fit_frame_seconds: f64,
    pub solve_seconds: f64,
}

/// Estimates every cycle of `plan` (reads each CT volume and builds its mesh).
pub fn estimate(job: &Job, plan: &Plan) -> Result<Vec<CycleEstimate>> {
    let mut out = Vec::new();
    let mut digests = Digests::default();
    for (ci, cycle) in job.cycles.iter().enumerate() {
        let keys = CycleKeys::new(job, cycle, &mut digests)?;
        // Read only: a dry run leaves no output folder behind.
        let store = TaskStore::read_only(&cycle.out);
        let tasks: Vec<_> = plan.tasks.iter().filter(|t| t.cycle == ci).collect();
        let fits = tasks.iter().filter(|t| t.kind == TaskKind::Fit).count();
        let fits_pending = tasks
            .iter()
            .filter(|t| {
                t.kind == TaskKind::Fit
                    && store.done::<FitRecord>(&t.id, &keys.fit(t.frame)).is_none()
            })
            .count();
        let solves = tasks.len() - fits;
        let solves_pending = tasks
            .iter()
            .filter(|t| {
                t.kind == TaskKind::Beampattern
                    && store
                        .done::<Option<super::acoustic::SolveRecord>>(
                            &t.id,
                            &keys.beampattern(job, t.frame, t.frequency_hz.unwrap_or(0.0)),
                        )
                        .is_none()
            })
            .count();
        let model = super::inputs::load_model(&cycle.ct)?;
        let per_frequency = super::acoustic::memory_estimates(
            &model.mesh.nodes,
            &model.mesh.elements,
            cycle.ear_canal_m,
            &job.acoustics,
        )?;
        let bytes = per_frequency.iter().copied().max().unwrap_or(0);
        let unknowns = bytes / acoustics::grid::BYTES_PER_NODE;
        let dofs = 3.0 * model.mesh.node_count() as f64;
        // Dot footprints fill the factor more: measured at 0.1 mm, 415 s and 15.0 GB
        // against 80 s and 8.4 GB (BENCHMARKS.md, "Landmark footprint").
        let (footprint_time, footprint_memory) = match job.fit.landmark_footprint {
            super::config::Footprint::Element => (1.0, 1.0),
            super::config::Footprint::Dot => (5.2, 1.8),
        };
        let build_s = footprint_time * 80.0 * (dofs / 869e3).powf(1.5);
        let per_frame_s = match job.fit.measure {
            super::config::Measure::Energy => 0.5,
            super::config::Measure::Curvature => 10.0 * (dofs / 869e3),
        };
        let fit_s = if fits_pending > 0 {
            build_s + fits_pending as f64 * per_frame_s
        } else {
            0.0
        };
        let fit_bytes = (footprint_memory * 8.4e9 * (dofs / 869e3).powf(4.0 / 3.0)) as u64;
        let (rate_s, rate_unknowns) = if job.acoustics.boundary == "cut" {
            (41.0, 1.49e6)
        } else {
            (8.7, 77e3)
        };
        let solve_s = per_frequency
            .iter()
            .map(|&b| {
                let n = (b / acoustics::grid::BYTES_PER_NODE) as f64;
                rate_s * (n / rate_unknowns).powf(1.2)
            })
            .sum::<f64>()
            / per_frequency.len().max(1) as f64;
        let concurrent = (rayon::current_num_threads() as u64)
            .min(job.acoustics.memory_bytes / bytes.max(1))
            .max(1) as usize;
        out.push(CycleEstimate {
            individual: cycle.individual.clone(),
            cycle: cycle.name.clone(),
            frames: fits,
            fits_pending,
            solves,
            solves_pending,
            mesh_nodes: model.mesh.node_count(),
            solve_unknowns: unknowns,
            solve_memory_bytes: bytes,
            fit_memory_bytes: fit_bytes,
            concurrent_solves: concurrent,
            seconds: fit_s + solves_pending as f64 * solve_s,
            fit_build_seconds: build_s,
            fit_frame_seconds: per_frame_s,
            solve_seconds: solve_s,
        });
    }
    Ok(out)
}

/// The estimate as lines for a terminal.
pub fn describe(e: &[CycleEstimate]) -> String {
    let mut s = String::new();
    for c in e {
        let name = if c.cycle.is_empty() {
            "cycle".to_string()
        } else {
            format!("{}/{}", c.individual, c.cycle)
        };
        s.push_str(&format!(
            "{name}: {} frames ({} to fit), {} solves ({} to run, {} at a time)\n  mesh {} nodes; fit ≈ {:.1} GB peak; largest solve ≈ {} unknowns, {:.2} GB\n  estimated time ≈ {:.0} s\n",
            c.frames,
            c.fits_pending,
            c.solves,
            c.solves_pending,
            c.concurrent_solves,
            c.mesh_nodes,
            c.fit_memory_bytes as f64 / 1e9,
            c.solve_unknowns,
            c.solve_memory_bytes as f64 / 1e9,
            c.seconds
        ));
    }
    let total: f64 = e.iter().map(|c| c.seconds).sum();
    s.push_str(&format!("total ≈ {total:.0} s on this machine's cores"));
    s
}
