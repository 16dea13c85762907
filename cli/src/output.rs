//! Atomic output for the commands: [`pinna_util::atomic`] (a temporary file beside the
//! target, renamed into place, so that a crash never leaves a half-written result), with
//! the output folder created first, and the up-front writability check.

use anyhow::{Context, Result};
use std::path::Path;

fn create_parent(target: &Path) -> Result<()> {
    if let Some(dir) = target.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("creating output folder {}", dir.display()))?;
        }
    }
    Ok(())
}

/// Writes a value as pretty JSON, atomically.
pub fn write_json_atomic(target: &Path, value: &impl serde::Serialize) -> Result<()> {
    write_bytes_atomic(target, serde_json::to_string_pretty(value)?.as_bytes())
}

/// Writes bytes atomically ([`pinna_util::write_bytes_atomic`]: a temporary file beside
/// `target`, renamed onto it; removed on error), creating the target's folder first.
pub fn write_bytes_atomic(target: &Path, bytes: &[u8]) -> Result<()> {
    create_parent(target)?;
    Ok(pinna_util::write_bytes_atomic(target, bytes)?)
}

/// Checks, before any long computation, that `path` can be written by `flag`: its
/// folder exists and is a folder, and `path` itself is not a folder.
pub fn check_writable_target(flag: &str, path: &Path) -> anyhow::Result<()> {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    match std::fs::metadata(parent) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => anyhow::bail!(
            "{flag} {}: {} is not a folder",
            path.display(),
            parent.display()
        ),
        Err(e) => anyhow::bail!(
            "{flag} {}: the folder {} cannot be used ({e}); create it first",
            path.display(),
            parent.display()
        ),
    }
    if path.is_dir() {
        anyhow::bail!(
            "{flag} {}: is a folder; expected a file name",
            path.display()
        );
    }
    Ok(())
}
