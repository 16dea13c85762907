//! One run per output folder, and a clear stop on Ctrl-C / SIGTERM.
//!
//! **Lock.** A run of `pinna cycle`, `fit`, `demo` or `batch run --shard I/N` holds
//! an exclusive advisory lock (`flock`, via `File::try_lock`) on a file in the job's
//! output folder, `.pinna-run.lock` (a shard: `.pinna-shard-I-of-N.lock`, so shards of
//! one batch run side by side but the same shard runs once). The file holds the PID
//! and command line of the holder, for the refusal message of a second run; with
//! `--wait-lock [SECONDS]` the second run waits instead (polling, a line on stderr
//! naming the holder) and then resumes from what the first finished. The kernel
//! drops the lock when its process dies however it dies, so the lock of a dead process
//! (the file is left behind) is simply taken over by the next run; the run notes the
//! dead PID it replaces.
//!
//! **Interrupt.** SIGINT and SIGTERM (the `ctrlc` crate) print which tasks are finished
//! in each output folder being worked on and the command that resumes, then exit with
//! 130. Every output is written atomically and a task's record last (`store`), so the
//! finished tasks are exactly those the resumed run skips.

use super::progress::Progress;
use anyhow::{bail, Context, Result};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// An exclusive lock on an output folder, held until dropped (or the process ends).
/// Taking a lock this process already holds gives a guard that holds nothing more (so
/// `pinna demo` can lock its folder before writing the phantom, and the run inside it
/// takes the same lock again).
#[derive(Debug)]
pub struct FolderLock {
    /// The locked file and its canonical path; `None` for a re-entrant guard.
    held: Option<(std::fs::File, PathBuf)>,
}

/// The lock files this process holds (canonical paths).
static HELD: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// The lock file name of a shard (`None`: the whole job).
pub fn lock_name(shard: Option<(usize, usize)>) -> String {
    match shard {
        Some((i, n)) if n > 1 => format!(".pinna-shard-{i}-of-{n}.lock"),
        _ => ".pinna-run.lock".to_string(),
    }
}

/// What a run does when another run holds its output folder's lock (`--wait-lock`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum LockWait {
    /// Refuse at once, naming the holder (no `--wait-lock`).
    #[default]
    Refuse,
    /// Wait up to this long for the holder to finish (`--wait-lock SECONDS`).
    For(Duration),
    /// Wait as long as it takes (`--wait-lock` without a number).
    Forever,
}

impl std::str::FromStr for LockWait {
    type Err = String;

    /// `SECONDS` (≥ 0, finite), or `forever` (what `--wait-lock` alone means).
    fn from_str(text: &str) -> std::result::Result<Self, String> {
        if text == "forever" {
            return Ok(LockWait::Forever);
        }
        match text.trim().parse::<f64>() {
            Ok(s) if s.is_finite() && s >= 0.0 => Ok(LockWait::For(Duration::from_secs_f64(s))),
            _ => Err(format!(
                "expected a number of seconds ≥ 0 (or no value: wait as long as it takes), got `{text}`"
            )),
        }
    }
}

/// `--wait-lock [SECONDS]`, shared by the commands that lock an output folder.
#[derive(clap::Args, Clone, Copy, Debug, Default)]
pub struct WaitLockArg {
    /// If another pinna run holds the output folder, wait for it to finish (up to
    /// SECONDS; without a number, as long as it takes) instead of exiting 1; the wait is
    /// reported on stderr, and a run still locked out at the end exits 1 naming the
    /// holder. The waiting run then resumes from the tasks the other one finished.
    #[arg(
        long,
        value_name = "SECONDS",
        num_args = 0..=1,
        default_missing_value = "forever"
    )]
    pub wait_lock: Option<LockWait>,
}

impl WaitLockArg {
    pub fn get(&self) -> LockWait {
        self.wait_lock.unwrap_or_default()
    }
}

/// How often a waiting run tries the lock again, and repeats its progress line.
const POLL: Duration = Duration::from_millis(200);
const REPORT_EVERY: Duration = Duration::from_secs(30);

impl FolderLock {
    /// Takes the lock `name` in `dir` (created if needed). While another process holds
    /// it: with [`LockWait::Refuse`] an error names the PID and command that hold it;
    /// otherwise a line on stderr names the holder when the wait begins (always) and
    /// every 30 s (unless `progress` is quiet), and at the time limit an error names the
    /// folder, the lock file and the holder.
    pub fn acquire_waiting(
        dir: &Path,
        name: &str,
        wait: LockWait,
        progress: &Progress,
    ) -> Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join(name);
        let canonical = std::fs::canonicalize(dir)
            .with_context(|| format!("{}: cannot resolve the folder", dir.display()))?
            .join(name);
        if HELD.lock().is_ok_and(|h| h.contains(&canonical)) {
            return Ok(Self { held: None });
        }
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("{}: cannot open the run lock", path.display()))?;
        let start = Instant::now();
        let mut reported: Option<(Instant, String)> = None;
        let previous = loop {
            let mut previous = String::new();
            // Unreadable content only weakens the message.
            let _ = file
                .rewind()
                .and_then(|_| file.read_to_string(&mut previous));
            match file.try_lock() {
                Ok(()) => break previous,
                Err(std::fs::TryLockError::WouldBlock) => {}
                Err(std::fs::TryLockError::Error(e)) => {
                    return Err(e).with_context(|| format!("{}: cannot lock", path.display()));
                }
            }
            let holder = describe_holder(&previous);
            let waited = start.elapsed();
            let limit = match wait {
                LockWait::Refuse => bail!(
                    "{}: another pinna run is using this output folder ({holder}; lock {}); wait for it to finish (or rerun with --wait-lock [SECONDS]) or stop it, then rerun — it resumes from the finished tasks",
                    dir.display(),
                    path.display()
                ),
                LockWait::For(d) => Some(d),
                LockWait::Forever => None,
            };
            if limit.is_some_and(|d| waited >= d) {
                bail!(
                    "{}: still locked by another pinna run after waiting {:.1} s (--wait-lock): {holder}; lock {}; wait longer (--wait-lock without a number waits as long as it takes) or stop that run, then rerun — it resumes from the finished tasks",
                    dir.display(),
                    waited.as_secs_f64(),
                    path.display()
                );
            }
            let due = match &reported {
                None => true,
                Some((at, who)) => {
                    *who != holder || (!progress.is_quiet() && at.elapsed() >= REPORT_EVERY)
                }
            };
            if due {
                let up_to = limit.map_or("as long as it takes".to_string(), |d| {
                    format!("up to {} s", d.as_secs_f64())
                });
                let verb = if reported.is_none() {
                    "waiting"
                } else {
                    "still waiting"
                };
                let who = match holder_pid(&previous) {
                    Some(pid) => format!("PID {pid}"),
                    None => "a pinna run".to_string(),
                };
                let cmd = previous.lines().nth(1).unwrap_or("").trim();
                let cmd = if cmd.is_empty() {
                    String::new()
                } else {
                    format!(": {cmd}")
                };
                let so_far = if reported.is_none() {
                    String::new()
                } else {
                    format!("{:.0} s so far, ", waited.as_secs_f64())
                };
                eprintln!(
                    "{verb} for {who} holding {} ({so_far}{up_to}; --wait-lock){cmd}",
                    path.display(),
                );
                reported = Some((Instant::now(), holder));
            }
            let nap = limit.map_or(POLL, |d| POLL.min(d.saturating_sub(waited)));
            std::thread::sleep(nap.max(Duration::from_millis(1)));
        };
        if let Some(pid) = holder_pid(&previous) {
            if pid != std::process::id() {
                eprintln!(
                    "note: {}: taking over the lock file left by PID {pid} (that run has ended)",
                    dir.display()
                );
            }
        }
        let me = format!(
            "{}\n{}\n",
            std::process::id(),
            std::env::args().collect::<Vec<_>>().join(" ")
        );
        file.set_len(0)
            .and_then(|_| file.rewind())
            .and_then(|_| file.write_all(me.as_bytes()))
            .and_then(|_| file.flush())
            .with_context(|| format!("{}: cannot write the run lock", path.display()))?;
        if let Ok(mut h) = HELD.lock() {
            h.push(canonical.clone());
        }
        Ok(Self {
            held: Some((file, canonical)),
        })
    }
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        if let Some((file, canonical)) = &self.held {
            if let Ok(mut h) = HELD.lock() {
                h.retain(|p| p != canonical);
            }
            // Closing the file releases the lock too; unlock explicitly for clarity.
            let _ = file.unlock();
        }
    }
}

fn holder_pid(text: &str) -> Option<u32> {
    text.lines().next()?.trim().parse().ok()
}

fn describe_holder(text: &str) -> String {
    match holder_pid(text) {
        Some(pid) => {
            let cmd = text.lines().nth(1).unwrap_or("").trim();
            if cmd.is_empty() {
                format!("PID {pid}")
            } else {
                format!("PID {pid}: {cmd}")
            }
        }
        None => "a process that has not written its PID yet".to_string(),
    }
}

/// What an interrupt reports: the output folders being worked on.
static ACTIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Installs the SIGINT/SIGTERM handler (once, at start-up).
pub fn install_interrupt_handler() {
    let result = ctrlc::set_handler(|| {
        let folders = ACTIVE.lock().map(|v| v.clone()).unwrap_or_default();
        let mut msg = String::from("\ninterrupted");
        if folders.is_empty() {
            msg.push_str(": no task had started; nothing to resume\n");
        } else {
            msg.push_str(" — finished tasks are kept:\n");
            for dir in &folders {
                let (fits, solves) = finished_tasks(&dir.join("tasks"));
                msg.push_str(&format!(
                    "  {}: {fits} fits and {solves} beampattern solves finished\n",
                    dir.display()
                ));
            }
            msg.push_str(&format!(
                "resume with the same command: {}\n",
                std::env::args().collect::<Vec<_>>().join(" ")
            ));
        }
        eprint!("{msg}");
        std::process::exit(130);
    });
    if let Err(e) = result {
        eprintln!("warning: no Ctrl-C handler ({e}); an interrupt stops without a summary");
    }
}

/// Registers output folders for the interrupt summary until the guard is dropped.
pub struct Active(Vec<PathBuf>);

impl Active {
    pub fn new(folders: Vec<PathBuf>) -> Self {
        if let Ok(mut v) = ACTIVE.lock() {
            v.extend(folders.iter().cloned());
        }
        Active(folders)
    }
}

impl Drop for Active {
    fn drop(&mut self) {
        if let Ok(mut v) = ACTIVE.lock() {
            v.retain(|p| !self.0.contains(p));
        }
    }
}

/// Finished fit and beampattern records in a `tasks/` folder.
fn finished_tasks(tasks: &Path) -> (usize, usize) {
    let mut fits = 0;
    let mut solves = 0;
    if let Ok(entries) = std::fs::read_dir(tasks) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if !name.ends_with(".json") {
                continue;
            }
            if name.starts_with("fit_") {
                fits += 1;
            } else if name.starts_with("bp_") {
                solves += 1;
            }
        }
    }
    (fits, solves)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn acquire(dir: &Path, name: &str, wait: LockWait) -> Result<FolderLock> {
        FolderLock::acquire_waiting(dir, name, wait, &Progress::new(true))
    }

    /// Holds `dir/name` as another run would (its own open file, this PID written).
    fn hold(dir: &Path, name: &str) -> std::fs::File {
        std::fs::create_dir_all(dir).unwrap();
        let mut f = std::fs::File::create(dir.join(name)).unwrap();
        f.try_lock().unwrap();
        writeln!(f, "{}\npinna (the test)", std::process::id()).unwrap();
        f
    }

    #[test]
    fn a_second_lock_is_refused_naming_the_holder_and_freed_on_drop() {
        let dir_tmp = tempfile::Builder::new()
            .prefix("pinna-lock-")
            .tempdir()
            .unwrap();
        let dir = dir_tmp.path().join("lock");
        let first = hold(&dir, ".pinna-run.lock");
        let e = format!(
            "{:#}",
            acquire(&dir, ".pinna-run.lock", LockWait::Refuse).unwrap_err()
        );
        assert!(
            e.contains(&format!("PID {}", std::process::id())) && e.contains("another pinna run"),
            "{e}"
        );
        // Another shard's lock is independent.
        let other = acquire(&dir, &lock_name(Some((1, 2))), LockWait::Refuse).unwrap();
        drop(first);
        drop(other);
        acquire(&dir, ".pinna-run.lock", LockWait::Refuse).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_lock_this_process_holds_is_taken_again_and_kept_until_the_first_guard_drops() {
        let dir_tmp = tempfile::Builder::new()
            .prefix("pinna-lock-again-")
            .tempdir()
            .unwrap();
        let dir = dir_tmp.path().join("lock-again");
        let first = acquire(&dir, ".pinna-run.lock", LockWait::Refuse).unwrap();
        // Through another spelling of the same folder.
        let again = acquire(&dir.join("."), ".pinna-run.lock", LockWait::Refuse).unwrap();
        drop(again);
        let probe = std::fs::File::open(dir.join(".pinna-run.lock")).unwrap();
        assert!(
            probe.try_lock().is_err(),
            "dropping the inner guard freed the lock"
        );
        drop(first);
        probe.try_lock().unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_waiting_lock_is_taken_when_freed_or_refused_at_the_time_limit() {
        let dir_tmp = tempfile::Builder::new()
            .prefix("pinna-lock-wait-")
            .tempdir()
            .unwrap();
        let dir = dir_tmp.path().join("lock-wait");
        let first = hold(&dir, ".pinna-run.lock");
        let t = Instant::now();
        let e = format!(
            "{:#}",
            acquire(
                &dir,
                ".pinna-run.lock",
                LockWait::For(Duration::from_millis(300))
            )
            .unwrap_err()
        );
        assert!(t.elapsed() >= Duration::from_millis(300), "{e}");
        assert!(
            e.contains("still locked")
                && e.contains(&dir.display().to_string())
                && e.contains(&format!("PID {}", std::process::id())),
            "{e}"
        );
        let release = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(300));
            drop(first);
        });
        let t = Instant::now();
        acquire(&dir, ".pinna-run.lock", LockWait::Forever).unwrap();
        assert!(t.elapsed() >= Duration::from_millis(250));
        release.join().unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn wait_lock_values_parse() {
        assert_eq!("forever".parse::<LockWait>(), Ok(LockWait::Forever));
        assert_eq!(
            "2.5".parse::<LockWait>(),
            Ok(LockWait::For(Duration::from_millis(2500)))
        );
        for bad in ["-1", "nan", "inf", "soon"] {
            let e = bad.parse::<LockWait>().unwrap_err();
            assert!(e.contains("seconds"), "{bad}: {e}");
        }
    }
}
