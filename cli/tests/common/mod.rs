//! Helpers shared by the CLI integration tests (each test file is its own crate and
//! uses only some of them).
#![allow(dead_code)]

use std::process::Command;

/// The built `pinna` binary.
pub fn pinna() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pinna"))
}

/// Whether `python3` can import every module (the peer checks skip otherwise).
pub fn python_has(modules: &[&str]) -> bool {
    let code = modules
        .iter()
        .map(|m| format!("import {m}"))
        .collect::<Vec<_>>()
        .join("; ");
    Command::new("python3")
        .args(["-c", &code])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}
