// The Python-peer guards of the integration tests of every crate (issue 18), one copy
// included by each crate's `tests/common/mod.rs` with `#[path]` (test crates cannot
// depend on one another's test helpers).

use std::process::Command;

/// Whether `python3` can import every module.
pub fn python_has(modules: &[&str]) -> bool {
    let code = modules
        .iter()
        .map(|m| format!("import {m}"))
        .collect::<Vec<_>>()
        .join("; ");
    Command::new("python3")
        .args(["-c", &code])
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Whether the tests run under CI (`CI=true`), where a missing peer fails instead of
/// skipping (issue 18): CI's `scripts/setup.sh` installs every peer.
pub fn ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
}

/// Whether `python3` can import every module for the peer check `what`. Where it
/// cannot: under `CI=true` panics, elsewhere prints a skip message and returns false.
pub fn require_python(modules: &[&str], what: &str) -> bool {
    if python_has(modules) {
        return true;
    }
    let msg = format!(
        "{what}: python3 with {} not available (scripts/setup.sh installs them)",
        modules.join(", ")
    );
    if ci() {
        panic!("CI=true but {msg}");
    }
    eprintln!("SKIPPED {msg}");
    false
}
