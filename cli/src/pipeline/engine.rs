//! Planning and running the tasks of a job: one fit task per (cycle, frame), one
//! beampattern task per (cycle, frame, frequency).
//!
//! **Resume.** Every task has a key (see [`super::store`]); a run skips the tasks whose
//! record holds the current key and runs the rest, fits before the beampatterns that
//! use them.
//!
//! **Shards.** A shape (cycle, frame) and all its frequencies belong to shard
//! `shape_index mod N`, so a shard never waits for another's fit; every task result is
//! a pure function of its inputs, so shards run anywhere in any order give the same
//! files as one unsharded run.
//!
//! **Memory.** Beampattern tasks run `c` at a time, `c = min(threads, budget / one
//! solve's estimate)` (at least 1; a single solve over the budget is an error before
//! anything is solved).

use super::acoustic::{self, SolveRecord};
use super::config::{Cycle, Job};
use super::fitting::{FitContext, FitRecord};
use super::inputs;
use super::progress::Progress;
use super::store::{Digests, KeyHasher, TaskStore};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// What a task computes.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum TaskKind {
    Fit,
    Beampattern,
}

/// One task of a plan.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Task {
    /// Unique within its cycle's output folder.
    pub id: String,
    pub kind: TaskKind,
    /// Index of the cycle in the job.
    pub cycle: usize,
    pub individual: String,
    pub cycle_name: String,
    pub frame: usize,
    /// Beampattern tasks only.
    pub frequency_hz: Option<f64>,
    /// Index of the shape (cycle, frame) in the job: the shard key.
    pub shape: usize,
}

/// The task list of a job.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Plan {
    pub shapes: usize,
    pub tasks: Vec<Task>,
    /// Output folder of each cycle, in job order.
    pub cycle_dirs: Vec<PathBuf>,
}

/// File names, shared by the engine and the collector.
pub fn fit_id(frame: usize) -> String {
    format!("fit_f{frame:03}")
}
pub fn bp_id(frame: usize, frequency_hz: f64) -> String {
    format!("bp_f{frame:03}_{:.0}Hz", frequency_hz)
}
pub fn shape_path(cycle: &Cycle, frame: usize) -> (PathBuf, PathBuf) {
    let d = cycle.out.join("shapes");
    (
        d.join(format!("frame_{frame:02}.h5")),
        d.join(format!("frame_{frame:02}.vtk")),
    )
}
pub fn bp_part_path(cycle: &Cycle, frame: usize, frequency_hz: f64) -> PathBuf {
    cycle
        .out
        .join("tasks")
        .join(format!("{}.h5", bp_id(frame, frequency_hz)))
}

/// Expands a job into its tasks (reads only the frame numbers of each observations file).
pub fn plan(job: &Job) -> Result<Plan> {
    let mut tasks = Vec::new();
    let mut shape = 0;
    for (ci, c) in job.cycles.iter().enumerate() {
        for frame in inputs::observed_frames(c)? {
            let base = Task {
                id: fit_id(frame),
                kind: TaskKind::Fit,
                cycle: ci,
                individual: c.individual.clone(),
                cycle_name: c.name.clone(),
                frame,
                frequency_hz: None,
                shape,
            };
            tasks.push(base.clone());
            for &f in &job.acoustics.frequencies_hz {
                tasks.push(Task {
                    id: bp_id(frame, f),
                    kind: TaskKind::Beampattern,
                    frequency_hz: Some(f),
                    ..base.clone()
                });
            }
            shape += 1;
        }
    }
    Ok(Plan {
        shapes: shape,
        tasks,
        cycle_dirs: job.cycles.iter().map(|c| c.out.clone()).collect(),
    })
}

/// A shard `I/N` (0 ≤ I < N).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let bad = || format!("`{s}`: expected I/N with 0 ≤ I < N, e.g. 0/4");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl Shard {
    pub fn all() -> Self {
        Shard { index: 0, count: 1 }
    }
    pub fn contains(&self, t: &Task) -> bool {
        t.shape % self.count == self.index
    }
}

/// The keys of one cycle's tasks.
pub struct CycleKeys {
    inputs: String,
}

impl CycleKeys {
    /// Digests of the cycle's input files and the fit settings.
    pub fn new(job: &Job, cycle: &Cycle, digests: &mut Digests) -> Result<Self> {
        let mut h = KeyHasher::new("cycle-inputs");
        h.text("ct", &digests.of(&cycle.ct)?)
            .text("calibration", &digests.of(&cycle.calibration)?)
            .text("observations", &digests.of(&cycle.observations)?)
            .text("correspondence", &digests.of(&cycle.correspondence)?)
            .json("ear_canal_m", &cycle.ear_canal_m)
            .json("fit", &job.fit);
        if let Some(t) = &cycle.truth {
            h.text("truth", &digests.of(t)?);
        }
        // Only when not metres, so that the keys of metre calibrations stay as they were.
        if cycle.calibration_unit_m != 1.0 {
            h.json("calibration_unit_m", &cycle.calibration_unit_m);
        }
        Ok(Self { inputs: h.finish() })
    }

    pub fn fit(&self, frame: usize) -> String {
        KeyHasher::new("fit")
            .text("inputs", &self.inputs)
            .json("frame", &frame)
            .finish()
    }

    pub fn beampattern(&self, job: &Job, frame: usize, frequency_hz: f64) -> String {
        KeyHasher::new("beampattern")
            .text("fit", &self.fit(frame))
            .json("acoustics", &job.acoustics)
            .json("frequency_hz", &frequency_hz)
            .finish()
    }
}

/// What a run did.
#[derive(Serialize, Clone, Debug, Default, PartialEq)]
pub struct RunReport {
    pub fits_run: usize,
    pub fits_reused: usize,
    pub solves_run: usize,
    pub solves_reused: usize,
}

/// Runs the tasks of `plan` in `shard`, skipping finished ones.
/// Holds the output folder's lock for the shard (`super::lock`): a second run of the
/// same cycle or shard refuses, naming the process that holds it, or waits as `wait`
/// says (`--wait-lock`).
pub fn run(
    job: &Job,
    plan: &Plan,
    shard: Shard,
    wait: super::lock::LockWait,
    progress: &Progress,
) -> Result<RunReport> {
    let _lock = super::lock::FolderLock::acquire_waiting(
        &job.out,
        &super::lock::lock_name(Some((shard.index, shard.count))),
        wait,
        progress,
    )?;
    let _active = super::lock::Active::new(job.cycles.iter().map(|c| c.out.clone()).collect());
    let mut report = RunReport::default();
    // only where this run solves: `pinna fit` plans fit tasks alone
    let solves = plan
        .tasks
        .iter()
        .any(|t| t.kind == TaskKind::Beampattern && shard.contains(t));
    if solves {
        let check = super::acoustic::job_resolution_check(&job.acoustics);
        eprintln!("{}", super::acoustic::resolution_warning(&check));
    }
    let mut digests = Digests::default();
    for (ci, cycle) in job.cycles.iter().enumerate() {
        let mine: Vec<&Task> = plan
            .tasks
            .iter()
            .filter(|t| t.cycle == ci && shard.contains(t))
            .collect();
        if mine.is_empty() {
            continue;
        }
        let keys = CycleKeys::new(job, cycle, &mut digests)?;
        let store = TaskStore::open(&cycle.out)?;
        let label = if cycle.name.is_empty() {
            String::new()
        } else {
            format!("{}/{}: ", cycle.individual, cycle.name)
        };
        let run = CycleRun {
            job,
            cycle,
            keys: &keys,
            store: &store,
            label: &label,
            progress,
        };
        run.fits(&mine, &mut report)?;
        run.solves(&mine, &mut report)?;
    }
    Ok(report)
}

/// One cycle's share of a run: what both task kinds need.
#[derive(Clone, Copy)]
struct CycleRun<'a> {
    job: &'a Job,
    cycle: &'a Cycle,
    keys: &'a CycleKeys,
    store: &'a TaskStore,
    /// Prefix of progress lines (`individual/cycle: `, empty for a single cycle).
    label: &'a str,
    progress: &'a Progress,
}

/// The tasks of one kind, in plan order.
fn of_kind<'t>(tasks: &[&'t Task], kind: TaskKind) -> Vec<&'t Task> {
    tasks.iter().copied().filter(|t| t.kind == kind).collect()
}

impl CycleRun<'_> {
    /// The pending fit tasks among `tasks`: fit, write the shape, then the record.
    fn fits(&self, tasks: &[&Task], report: &mut RunReport) -> Result<()> {
        let fits = of_kind(tasks, TaskKind::Fit);
        let pending: Vec<&Task> = fits
            .iter()
            .copied()
            .filter(|t| {
                self.store
                    .done::<FitRecord>(&t.id, &self.keys.fit(t.frame))
                    .is_none()
            })
            .collect();
        report.fits_reused += fits.len() - pending.len();
        if pending.is_empty() {
            return Ok(());
        }
        self.progress.line(format!(
            "{}fitting {} frames ({} already done)",
            self.label,
            pending.len(),
            fits.len() - pending.len()
        ));
        let model = inputs::load_model(&self.cycle.ct)?;
        let correspondence =
            inputs::read_correspondence(&self.cycle.correspondence, model.landmarks.len())?;
        let observations =
            inputs::triangulate_observations(self.cycle, self.job.fit.pixel_sigma_px)?;
        let ctx = FitContext::new(
            &model,
            self.cycle,
            &self.job.fit,
            &observations,
            &correspondence,
        )?;
        let mut bar = self.progress.bar("fit", pending.len());
        for t in pending {
            bar.status(format!("frame {}", t.frame));
            let (record, u) = ctx.fit_frame(t.frame)?;
            if record.skipped.is_none() {
                let (h5, vtk) = shape_path(self.cycle, t.frame);
                std::fs::create_dir_all(h5.parent().expect("shapes folder"))?;
                deform::mesh_io::write_deformed(&model.mesh, Some(&u), Some(&h5), Some(&vtk))?;
            }
            self.store.finish(&t.id, &self.keys.fit(t.frame), &record)?;
            report.fits_run += 1;
            bar.finish_item(match &record.skipped {
                Some(why) => format!("frame {} skipped: {why}", t.frame),
                None => format!(
                    "frame {}: {} landmarks, θ = {:.3e}, RMS {:.3} mm{}",
                    t.frame,
                    record.landmarks_seen,
                    record.theta,
                    record.rms_landmarks_m * 1e3,
                    record
                        .truth_rms_m
                        .map(|r| format!(", truth RMS {:.3} mm", r * 1e3))
                        .unwrap_or_default()
                ),
            });
        }
        Ok(())
    }

    /// The pending beampattern tasks among `tasks`, as many at a time as memory allows.
    fn solves(&self, tasks: &[&Task], report: &mut RunReport) -> Result<()> {
        let solves = of_kind(tasks, TaskKind::Beampattern);
        let mut pending = Vec::new();
        for t in &solves {
            let f = t.frequency_hz.expect("beampattern task has a frequency");
            let key = self.keys.beampattern(self.job, t.frame, f);
            if self
                .store
                .done::<Option<SolveRecord>>(&t.id, &key)
                .is_some()
            {
                report.solves_reused += 1;
                continue;
            }
            let fit: FitRecord = self
                .store
                .done(&fit_id(t.frame), &self.keys.fit(t.frame))
                .with_context(|| {
                    format!(
                        "frame {}: the fit task has not run (it is in the same shard; rerun)",
                        t.frame
                    )
                })?;
            if fit.skipped.is_some() {
                // No shape, no beampattern: recorded as done so collect knows.
                self.store.finish(&t.id, &key, &None::<SolveRecord>)?;
                continue;
            }
            pending.push((*t, f, key, fit.source_m));
        }
        if pending.is_empty() {
            return Ok(());
        }
        let (h5, _) = shape_path(self.cycle, pending[0].0.frame);
        let shape = deform::mesh_io::read_mesh_hdf5(&h5)?;
        let one = acoustic::memory_estimate(
            &shape.nodes,
            &shape.elements,
            pending[0].3,
            &self.job.acoustics,
        )?;
        if one > self.job.acoustics.memory_bytes {
            bail!(
            "acoustics.memory_gb: one solve needs ≈ {:.1} GB, the budget is {:.1} GB; raise memory_gb or coarsen the grid (max_grid_mm, nodes_per_wavelength or grid_mm; the default is the validated one)",
            one as f64 / 1e9,
            self.job.acoustics.memory_bytes as f64 / 1e9
        );
        }
        let concurrent = (rayon::current_num_threads() as u64)
            .min(self.job.acoustics.memory_bytes / one.max(1))
            .max(1) as usize;
        self.progress.line(format!(
            "{}{} beampattern solves ({} already done), {} at a time, ≈ {:.2} GB each",
            self.label,
            pending.len(),
            solves.len() - pending.len(),
            concurrent,
            one as f64 / 1e9
        ));
        let bar = std::sync::Mutex::new(self.progress.bar("beampattern", pending.len()));
        let surfaces = acoustic::SurfaceCache::new(concurrent + 1);
        let run = |(t, f, key, source): &(&Task, f64, String, [f64; 3])| -> Result<SolveRecord> {
            let (h5, _) = shape_path(self.cycle, t.frame);
            let target = bp_part_path(self.cycle, t.frame, *f);
            let rec = acoustic::solve_task(
                &h5,
                t.frame,
                *source,
                *f,
                &self.job.acoustics,
                &target,
                &surfaces,
                &mut |it, r| {
                    if it % 25 == 0 {
                        bar.lock().expect("bar").status(format!(
                            "frame {} {:.0} kHz: iteration {it}, residual {r:.1e}",
                            t.frame,
                            f / 1e3
                        ));
                    }
                },
            )?;
            self.store.finish(&t.id, key, &Some(rec.clone()))?;
            bar.lock().expect("bar").finish_item(format!(
                "frame {} at {:.1} kHz: {} unknowns, {} iterations, {:.1} s",
                t.frame,
                f / 1e3,
                rec.unknowns,
                rec.iterations,
                rec.seconds
            ));
            Ok(rec)
        };
        // `concurrent` workers in the one thread pool, each taking the next pending task
        // as soon as its last one is done (no pair waits for its slower half); the pool's
        // threads serve whichever solve has parallel work. At most `concurrent` solves
        // are in memory. Each task's result is a pure function of its inputs, so the
        // order in which they finish changes nothing but the progress lines.
        let next = std::sync::atomic::AtomicUsize::new(0);
        let failed = std::sync::atomic::AtomicBool::new(false);
        let done: std::sync::Mutex<Vec<(usize, Result<SolveRecord>)>> =
            std::sync::Mutex::new(Vec::new());
        rayon::scope(|s| {
            for _ in 0..concurrent {
                s.spawn(|_| loop {
                    use std::sync::atomic::Ordering::Relaxed;
                    if failed.load(Relaxed) {
                        break;
                    }
                    let i = next.fetch_add(1, Relaxed);
                    let Some(task) = pending.get(i) else { break };
                    let r = run(task);
                    if r.is_err() {
                        failed.store(true, Relaxed);
                    }
                    done.lock().expect("results lock").push((i, r));
                });
            }
        });
        let mut done = done.into_inner().expect("results lock");
        done.sort_by_key(|(i, _)| *i);
        for (_, r) in done {
            r?;
            report.solves_run += 1;
        }
        Ok(())
    }
}
