//! Atomic output: write to a temporary file beside the target, then rename into place,
//! so that a crash never leaves a half-written result.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// The temporary path used while `target` is being written.
pub fn temp_path(target: &Path) -> PathBuf {
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "output".into());
    target.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Writes a file atomically: `write` fills the temporary path, which is then renamed
/// onto `target`. On error the temporary file is removed.
pub fn write_atomic<F>(target: &Path, write: F) -> Result<()>
where
    F: FnOnce(&Path) -> Result<()>,
{
    if let Some(dir) = target.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("creating output folder {}", dir.display()))?;
        }
    }
    let tmp = temp_path(target);
    match write(&tmp) {
        Ok(()) => std::fs::rename(&tmp, target)
            .with_context(|| format!("moving {} into place", target.display())),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// Writes a value as pretty JSON, atomically.
pub fn write_json_atomic(target: &Path, value: &impl serde::Serialize) -> Result<()> {
    write_bytes_atomic(target, serde_json::to_string_pretty(value)?.as_bytes())
}

/// Writes bytes atomically.
pub fn write_bytes_atomic(target: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic(target, |tmp| {
        std::fs::write(tmp, bytes).with_context(|| format!("writing {}", tmp.display()))
    })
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
