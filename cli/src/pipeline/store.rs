//! Finished work on disk, keyed by a content hash, so a rerun skips what is done.
//!
//! A task's **key** is the SHA-256 of everything its result depends on: the bytes of
//! its input files, its parameters (as JSON) and [`PIPELINE_VERSION`]. When a task
//! finishes, its output files are written first (each atomically: temp file + rename),
//! then its record `tasks/<id>.json` = `{"key": …, "record": …}` last. A task is done
//! iff its record exists with the current key, so a run killed at any point resumes
//! without repeating a finished task or trusting a half-written one; a changed input
//! or parameter changes the key and reruns exactly the tasks that depend on it.

use anyhow::{Context, Result};
use serde::{de::DeserializeOwned, Serialize};
use sha2::{Digest, Sha256};
use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Bump when a change of the code changes results, so old records are not reused.
/// (4: the Krylov tolerance 3·10⁻⁵, which moves every solve by its algebraic error.)
pub const PIPELINE_VERSION: &str = "pinna-pipeline-4";

/// Incremental SHA-256 over labelled parts.
pub struct KeyHasher(Sha256);

impl KeyHasher {
    /// A hasher for one kind of task.
    pub fn new(kind: &str) -> Self {
        let mut h = Sha256::new();
        h.update(PIPELINE_VERSION.as_bytes());
        h.update([0]);
        h.update(kind.as_bytes());
        Self(h)
    }

    /// Adds a labelled string.
    pub fn text(&mut self, label: &str, value: &str) -> &mut Self {
        for part in [label.as_bytes(), &[0], value.as_bytes(), &[0]] {
            self.0.update(part);
        }
        self
    }

    /// Adds a labelled value as JSON.
    pub fn json(&mut self, label: &str, value: &impl Serialize) -> &mut Self {
        let s = serde_json::to_string(value).expect("parameters serialise");
        self.text(label, &s)
    }

    /// The hex digest.
    pub fn finish(&self) -> String {
        hex(&self.0.clone().finalize())
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// SHA-256 of a file's bytes (a folder: of its files' names and bytes, sorted).
pub fn file_digest(path: &Path) -> Result<String> {
    let mut h = Sha256::new();
    let mut files = Vec::new();
    if path.is_dir() {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(path)
            .with_context(|| format!("reading {}", path.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file())
            .collect();
        entries.sort();
        files.extend(entries);
    } else {
        files.push(path.to_path_buf());
    }
    let mut buf = vec![0u8; 1 << 20];
    for f in files {
        h.update(f.file_name().map(|n| n.as_encoded_bytes()).unwrap_or(&[]));
        let mut file =
            std::fs::File::open(&f).with_context(|| format!("reading {}", f.display()))?;
        loop {
            let n = file
                .read(&mut buf)
                .with_context(|| format!("reading {}", f.display()))?;
            if n == 0 {
                break;
            }
            h.update(&buf[..n]);
        }
    }
    Ok(hex(&h.finalize()))
}

/// Digests of input files, each computed once per run.
#[derive(Default)]
pub struct Digests(HashMap<PathBuf, String>);

impl Digests {
    /// The digest of `path` (cached).
    pub fn of(&mut self, path: &Path) -> Result<String> {
        if let Some(d) = self.0.get(path) {
            return Ok(d.clone());
        }
        let d = file_digest(path)?;
        self.0.insert(path.to_path_buf(), d.clone());
        Ok(d)
    }
}

#[derive(Serialize, serde::Deserialize)]
struct Stored<T> {
    key: String,
    record: T,
}

/// The `tasks/` folder of one output folder.
#[derive(Clone, Debug)]
pub struct TaskStore {
    dir: PathBuf,
}

impl TaskStore {
    /// The store under `out/tasks` (created).
    /// The store of `out` for reading only (`--dry-run`): nothing is created.
    pub fn read_only(out: &Path) -> Self {
        Self {
            dir: out.join("tasks"),
        }
    }

    pub fn open(out: &Path) -> Result<Self> {
        let dir = out.join("tasks");
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        Ok(Self { dir })
    }

    fn path(&self, id: &str) -> PathBuf {
        self.dir.join(format!("{id}.json"))
    }

    /// The record of task `id` if it finished with this `key`.
    pub fn done<T: DeserializeOwned>(&self, id: &str, key: &str) -> Option<T> {
        let text = std::fs::read_to_string(self.path(id)).ok()?;
        let stored: Stored<T> = serde_json::from_str(&text).ok()?;
        (stored.key == key).then_some(stored.record)
    }

    /// Marks task `id` finished (call after its outputs are in place).
    pub fn finish<T: Serialize>(&self, id: &str, key: &str, record: &T) -> Result<()> {
        let text = serde_json::to_string_pretty(&Stored {
            key: key.to_string(),
            record,
        })?;
        crate::output::write_bytes_atomic(&self.path(id), text.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_change_with_every_part() {
        let a = KeyHasher::new("fit").text("x", "1").finish();
        assert_eq!(a, KeyHasher::new("fit").text("x", "1").finish());
        assert_ne!(a, KeyHasher::new("bp").text("x", "1").finish());
        assert_ne!(a, KeyHasher::new("fit").text("x", "2").finish());
        // Labels and values are separated: ("ab","c") ≠ ("a","bc").
        assert_ne!(
            KeyHasher::new("k").text("ab", "c").finish(),
            KeyHasher::new("k").text("a", "bc").finish()
        );
        // Known SHA-256 (of the empty string) for the digest helper.
        let dir_tmp = tempfile::Builder::new()
            .prefix("pinna-store-")
            .tempdir()
            .unwrap();
        let dir = dir_tmp.path().join("store");
        std::fs::create_dir_all(&dir).unwrap();
        let empty = dir.join("empty");
        std::fs::write(&empty, b"").unwrap();
        let mut h = Sha256::new();
        h.update(b"empty");
        assert_eq!(file_digest(&empty).unwrap(), hex(&h.finalize()));
        let store = TaskStore::open(&dir).unwrap();
        assert!(store.done::<u32>("t", "k1").is_none());
        store.finish("t", "k1", &7u32).unwrap();
        assert_eq!(store.done::<u32>("t", "k1"), Some(7));
        assert!(store.done::<u32>("t", "k2").is_none());
        std::fs::remove_dir_all(&dir).ok();
    }
}
