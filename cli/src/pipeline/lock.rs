//! One run per output folder, and a clear stop on Ctrl-C / SIGTERM.
//!
//! **Lock.** A run of `pinna cycle`, `pinna demo` or `pinna batch run --shard I/N` holds
//! an exclusive advisory lock (`flock`, via `File::try_lock`) on a file in the job's
//! output folder, `.pinna-run.lock` (a shard: `.pinna-shard-I-of-N.lock`, so shards of
//! one batch run side by side but the same shard runs once). The file holds the PID
//! and command line of the holder, for the refusal message of a second run. The kernel
//! drops the lock when its process dies however it dies, so the lock of a dead process
//! (the file is left behind) is simply taken over by the next run; the run notes the
//! dead PID it replaces.
//!
//! **Interrupt.** SIGINT and SIGTERM (the `ctrlc` crate) print which tasks are finished
//! in each output folder being worked on and the command that resumes, then exit with
//! 130. Every output is written atomically and a task's record last (`store`), so the
//! finished tasks are exactly those the resumed run skips.

use anyhow::{bail, Context, Result};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// An exclusive lock on an output folder, held until dropped (or the process ends).
#[derive(Debug)]
pub struct FolderLock {
    file: std::fs::File,
}

/// The lock file name of a shard (`None`: the whole job).
pub fn lock_name(shard: Option<(usize, usize)>) -> String {
    match shard {
        Some((i, n)) if n > 1 => format!(".pinna-shard-{i}-of-{n}.lock"),
        _ => ".pinna-run.lock".to_string(),
    }
}

impl FolderLock {
    /// Takes the lock `name` in `dir` (created if needed), or refuses naming the PID
    /// and command that hold it.
    pub fn acquire(dir: &Path, name: &str) -> Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join(name);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("{}: cannot open the run lock", path.display()))?;
        let mut previous = String::new();
        // Unreadable content only weakens the message.
        let _ = file.read_to_string(&mut previous);
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let holder = describe_holder(&previous);
                bail!(
                    "{}: another pinna run is using this output folder ({holder}; lock {}); wait for it to finish or stop it, then rerun — it resumes from the finished tasks",
                    dir.display(),
                    path.display()
                );
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("{}: cannot lock", path.display()));
            }
        }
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
        Ok(Self { file })
    }
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        // Closing the file releases the lock too; unlock explicitly for clarity.
        let _ = self.file.unlock();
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

    #[test]
    fn a_second_lock_is_refused_naming_the_holder_and_freed_on_drop() {
        let dir = std::env::temp_dir().join(format!("pinna-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let first = FolderLock::acquire(&dir, ".pinna-run.lock").unwrap();
        let e = format!(
            "{:#}",
            FolderLock::acquire(&dir, ".pinna-run.lock").unwrap_err()
        );
        assert!(
            e.contains(&format!("PID {}", std::process::id())) && e.contains("another pinna run"),
            "{e}"
        );
        // Another shard's lock is independent.
        let other = FolderLock::acquire(&dir, &lock_name(Some((1, 2)))).unwrap();
        drop(first);
        drop(other);
        FolderLock::acquire(&dir, ".pinna-run.lock").unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
