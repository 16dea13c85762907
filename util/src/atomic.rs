//! Atomic file output: the file is written under a temporary name in the target's own
//! folder (so that the final rename cannot cross file systems), then renamed onto the
//! target. A crash or an error never leaves a half-written target; on error the
//! temporary file is removed (it is a [`tempfile::NamedTempFile`], deleted when dropped).
//!
//! The temporary file is `.<name>.<random>.tmp` beside the target, created with the
//! permissions an ordinary `File::create` would give (0666 less the umask, on Unix), so
//! the renamed result is readable as before. No fsync is done: the writers this replaces
//! did none.

use std::io::Write;
use std::path::{Path, PathBuf};

/// A failure around the writer: making the temporary file beside `path`, writing bytes
/// into it, or renaming it onto `path`.
#[derive(Debug, thiserror::Error)]
#[error("{}: {action}: {source}", path.display())]
pub struct AtomicWriteError {
    /// The target file.
    pub path: PathBuf,
    /// What was being done ("creating a temporary file beside it", "moving it into place", …).
    pub action: &'static str,
    /// The file system's error.
    #[source]
    pub source: std::io::Error,
}

fn temp_beside(target: &Path) -> Result<tempfile::NamedTempFile, AtomicWriteError> {
    let dir = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "output".into());
    let prefix = format!(".{name}.");
    let mut b = tempfile::Builder::new();
    b.prefix(&prefix).suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        // open(2) applies the umask to this mode, as it does for File::create.
        b.permissions(std::fs::Permissions::from_mode(0o666));
    }
    b.tempfile_in(dir).map_err(|source| AtomicWriteError {
        path: target.to_path_buf(),
        action: "creating a temporary file beside it",
        source,
    })
}

fn persist(tmp: tempfile::NamedTempFile, target: &Path) -> Result<(), AtomicWriteError> {
    tmp.persist(target).map_err(|e| AtomicWriteError {
        path: target.to_path_buf(),
        action: "moving it into place",
        source: e.error,
    })?;
    Ok(())
}

/// Writes `target` atomically: `write` is given the path of a fresh, empty temporary
/// file beside `target` and fills it (it may truncate or recreate it, as HDF5's create
/// does); on success that file is renamed onto `target`, on error it is removed and the
/// writer's error returned. The folder of `target` must exist.
pub fn write_atomic<E>(target: &Path, write: impl FnOnce(&Path) -> Result<(), E>) -> Result<(), E>
where
    E: From<AtomicWriteError>,
{
    let tmp = temp_beside(target)?;
    write(tmp.path())?;
    persist(tmp, target)?;
    Ok(())
}

/// Writes `bytes` to `target` atomically (see [`write_atomic`]).
pub fn write_bytes_atomic(target: &Path, bytes: &[u8]) -> Result<(), AtomicWriteError> {
    let mut tmp = temp_beside(target)?;
    tmp.as_file_mut()
        .write_all(bytes)
        .map_err(|source| AtomicWriteError {
            path: target.to_path_buf(),
            action: "writing",
            source,
        })?;
    persist(tmp, target)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn writes_replace_the_target_and_leave_no_temporary_file() {
        let d = tempfile::tempdir().unwrap();
        let t = d.path().join("out.txt");
        write_bytes_atomic(&t, b"one").unwrap();
        write_bytes_atomic(&t, b"two").unwrap();
        assert_eq!(std::fs::read(&t).unwrap(), b"two");
        write_atomic(&t, |tmp| {
            assert_eq!(tmp.parent(), Some(d.path()));
            let n = tmp.file_name().unwrap().to_string_lossy().into_owned();
            assert!(n.starts_with(".out.txt.") && n.ends_with(".tmp"), "{n}");
            std::fs::write(tmp, "three").map_err(|source| AtomicWriteError {
                path: tmp.to_path_buf(),
                action: "writing",
                source,
            })
        })
        .unwrap();
        assert_eq!(std::fs::read(&t).unwrap(), b"three");
        assert_eq!(names(d.path()), ["out.txt"]);
    }

    #[cfg(unix)]
    #[test]
    fn the_result_has_the_permissions_of_an_ordinary_file() {
        use std::os::unix::fs::PermissionsExt;
        let d = tempfile::tempdir().unwrap();
        let plain = d.path().join("plain");
        std::fs::write(&plain, b"x").unwrap();
        let t = d.path().join("atomic");
        write_bytes_atomic(&t, b"x").unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&t), mode(&plain));
    }

    #[test]
    fn a_failing_writer_leaves_the_old_target_and_no_temporary_file() {
        let d = tempfile::tempdir().unwrap();
        let t = d.path().join("keep.h5");
        std::fs::write(&t, "old").unwrap();
        let r: Result<(), AtomicWriteError> = write_atomic(&t, |tmp| {
            std::fs::write(tmp, "half").unwrap();
            Err(AtomicWriteError {
                path: tmp.to_path_buf(),
                action: "writing",
                source: std::io::Error::other("disk full"),
            })
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read(&t).unwrap(), b"old");
        assert_eq!(names(d.path()), ["keep.h5"]);
    }

    #[test]
    fn a_missing_folder_is_an_error_naming_the_target() {
        let d = tempfile::tempdir().unwrap();
        let t = d.path().join("no/such/folder/out.json");
        let e = write_bytes_atomic(&t, b"{}").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("out.json") && msg.contains("temporary"),
            "{msg}"
        );
    }
}
