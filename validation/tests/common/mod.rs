//! Helpers shared by the `validation` integration tests (each test file is its own crate and
//! uses only some of them).
#![allow(dead_code)]

use std::process::Command;

/// Whether the tests run under CI (`CI=true`), where a missing peer fails instead of
/// skipping (issue 18): CI's `scripts/setup.sh` installs every peer.
pub fn ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
}

/// Whether `python3` can import every module for the peer check `what`. Where it
/// cannot: under `CI=true` panics, elsewhere prints a skip message and returns false.
pub fn require_python(modules: &[&str], what: &str) -> bool {
    let code = modules
        .iter()
        .map(|m| format!("import {m}"))
        .collect::<Vec<_>>()
        .join("; ");
    let ok = Command::new("python3")
        .args(["-c", &code])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        let msg = format!(
            "{what}: python3 with {} not available (scripts/setup.sh installs them)",
            modules.join(", ")
        );
        if ci() {
            panic!("CI=true but {msg}");
        }
        eprintln!("SKIPPED {msg}");
    }
    ok
}
