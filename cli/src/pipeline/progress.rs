//! Progress on stderr: an indicatif bar per long step on a terminal, one plain line per
//! finished item otherwise (log files, CI, batch jobs), nothing with `--quiet`.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::time::Instant;

/// The `--quiet` flag of the commands that report progress.
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct QuietArg {
    /// No progress on stderr.
    #[arg(long)]
    pub quiet: bool,
}

impl QuietArg {
    /// Progress for this process as the flag asks.
    pub fn progress(&self) -> Progress {
        Progress::new(self.quiet)
    }
}

/// Where progress goes.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    quiet: bool,
    terminal: bool,
}

impl Progress {
    /// Progress for this process (bars only when stderr is a terminal).
    pub fn new(quiet: bool) -> Self {
        Self {
            quiet,
            terminal: std::io::stderr().is_terminal(),
        }
    }

    /// Whether progress is off (`--quiet`).
    pub fn is_quiet(&self) -> bool {
        self.quiet
    }

    /// A line about a step (a heading).
    pub fn line(&self, msg: impl AsRef<str>) {
        if !self.quiet {
            eprintln!("{}", msg.as_ref());
        }
    }

    /// A bar over `len` items of a step called `label`.
    pub fn bar(&self, label: &str, len: usize) -> Bar {
        let bar = (!self.quiet && self.terminal && len > 0).then(|| {
            let pb = ProgressBar::new(len as u64);
            pb.set_style(
                ProgressStyle::with_template(
                    "{prefix:>12} [{bar:30}] {pos}/{len} {elapsed_precise} (eta {eta}) {msg}",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            pb.set_prefix(label.to_string());
            pb
        });
        Bar {
            bar,
            label: label.to_string(),
            len,
            done: 0,
            quiet: self.quiet,
            start: Instant::now(),
        }
    }
}

/// One step's bar (see [`Progress::bar`]).
pub struct Bar {
    bar: Option<ProgressBar>,
    label: String,
    len: usize,
    done: usize,
    quiet: bool,
    start: Instant,
}

impl Bar {
    /// What the current item is doing (a bar's message; silent in line mode).
    pub fn status(&self, msg: impl Into<String>) {
        if let Some(b) = &self.bar {
            b.set_message(msg.into());
        }
    }

    /// A line about the current item, printed above the bar (or as a line).
    pub fn line(&self, msg: impl AsRef<str>) {
        match &self.bar {
            Some(b) => b.println(format!("  {}", msg.as_ref())),
            None if !self.quiet => eprintln!("  {}", msg.as_ref()),
            None => {}
        }
    }

    /// One item finished, with a line saying what it gave.
    pub fn finish_item(&mut self, msg: impl AsRef<str>) {
        self.done += 1;
        let line = format!(
            "  {} {}/{} ({:.1} s): {}",
            self.label,
            self.done,
            self.len,
            self.start.elapsed().as_secs_f64(),
            msg.as_ref()
        );
        match &self.bar {
            Some(b) => {
                b.println(line);
                b.inc(1);
            }
            None if !self.quiet => eprintln!("{line}"),
            None => {}
        }
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
